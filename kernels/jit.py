"""The ways popsim compiles a kernel.

``hot_kernel``: Numba nopython, cached on disk, for functions that allocate nothing, compiled
without reference counting. Inlining a function that takes arrays
makes Numba emit an atomic incref/decref pair for every array alias it creates; in the step
loop these cost several times the arithmetic (docs/performance.md). ``hot_part``: a
hot_kernel that Numba inlines into its caller, for the parts of the step loop (stop handling,
observers, stage input, error norm): compiled apart, called with 15-30 arguments each step,
they cost the loop 6-8% (docs/performance.md, "The main job across commits").
"""

from numba import njit

# Division by zero gives inf or NaN, as IEEE arithmetic does, instead of raising: a member
# whose parameters divide by zero somewhere (an extreme but allowed value) then fails with a
# non-finite status, flagged in its row, where a raised ZeroDivisionError would end the
# whole cohort's call.
ERROR_MODEL = "numpy"

hot_kernel = njit(cache=True, _nrt=False, error_model=ERROR_MODEL)
hot_part = njit(cache=True, _nrt=False, inline="always", error_model=ERROR_MODEL)
