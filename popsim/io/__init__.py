"""Files: the columns and their units (columns.py), atomic writes and provenance (files.py),
reading popsim files (read.py), and the guard on where popsim writes (guard.py)."""
