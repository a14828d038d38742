"""One patient: a simulation of the paper's patient or of one parameter vector (simulate.py)
and the clinical measures an echo reads from its beat (echo.py)."""
