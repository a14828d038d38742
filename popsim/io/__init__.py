"""Files: the columns and their units (columns.py), atomic writes, provenance and the metadata
encoder (files.py), a run's finished chunks on disk (chunks.py), reading popsim files
(read.py), and the guard on where popsim writes (guard.py). Nothing here knows a cohort."""
