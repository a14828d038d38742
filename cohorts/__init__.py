"""Cohort definitions and samplers; the model core needs none of them."""
