"""Analysis of cohort tables: weighted statistics (statistics.py), summaries by group and the
gradient-area relation (summaries.py), and Sobol indices (sobol.py)."""
