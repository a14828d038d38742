"""``popsim bench``: popsim's kernel against the solvers a Python user would otherwise pick
(comparison.py), through adapters of the same model to scipy (scipy_solver.py) and numbalsoda
(numbalsoda_solver.py). Loaded only by ``popsim bench``; none of it is in the kernels' cache key.
"""

BEATS = 10  # beats per member in every method's run
