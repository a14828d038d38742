"""The two ways popsim compiles a kernel.

``kernel``: Numba nopython, cached on disk. ``hot_kernel``: the same for functions that
allocate nothing, compiled without reference counting. Inlining a function that takes arrays
makes Numba emit an atomic incref/decref pair for every array alias it creates; in the step
loop these cost several times the arithmetic (docs/performance.md).
"""

from numba import njit

kernel = njit(cache=True)
hot_kernel = njit(cache=True, _nrt=False)
