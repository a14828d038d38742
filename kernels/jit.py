"""The ways popsim compiles a kernel.

``kernel``: Numba nopython, cached on disk. ``hot_kernel``: the same for functions that
allocate nothing, compiled without reference counting. Inlining a function that takes arrays
makes Numba emit an atomic incref/decref pair for every array alias it creates; in the step
loop these cost several times the arithmetic (docs/performance.md). ``hot_part``: a
hot_kernel that Numba inlines into its caller, for the parts of the step loop (stop handling,
observers, stage input, error norm): compiled apart, called with 15-30 arguments each step,
they cost the loop 6-8% (docs/performance.md, "The main job across commits").
"""

from numba import njit

kernel = njit(cache=True)
hot_kernel = njit(cache=True, _nrt=False)
hot_part = njit(cache=True, _nrt=False, inline="always")
