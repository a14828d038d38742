"""Cohort definitions and samplers (filled by the cohort work; the model core needs none)."""
