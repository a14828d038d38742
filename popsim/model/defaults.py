"""The defaults and choices that the library and the command line share, in a module that
imports nothing, so that the command line's options and help need no numba."""

# the valve model a run uses unless told (popsim.model.valve_models lists them)
DEFAULT_VALVE = "M3"
# the main job: members per grade, and the grade
COHORT_SIZE = 10_000
DEFAULT_GRADE = "severe"
# the paper's solver settings (popsim simulate's protocol)
PAPER_RTOL = 1e-4
PAPER_ATOL = 1e-6
# a cohort's: beat summaries' own noise <0.01%; at the paper's 1e-4 up to 0.5%
COHORT_RTOL = 1e-5
COHORT_ATOL = 1e-7
STEADY_TOL = 1e-3
MAX_BEATS = 30
MIN_BEATS = 2
# popsim simulate --steady: beats at most (one patient is cheap: room for the paper's start
# to settle)
STEADY_MAX_BEATS = 100
# the integration methods (kernels/tableaus.py METHODS has their tableaux, in this order)
METHOD_NAMES = ("tsit5", "rk4")
START_STRATEGIES = ("fitted", "limit-cycle", "paper")
DEFAULT_START = START_STRATEGIES[0]
CHUNK_SIZE = 250
CUDA_CHUNK_SIZE = 100_000  # a GPU keeps tens of thousands of members in flight at once
# where a cohort runs: this process, or the partitions on a Dask cluster (popsim.cluster)
SCHEDULERS = ("local", "dask")
# the figures popsim plot draws (popsim.api.analysis.plot)
PLOT_KINDS = ("gradient-area", "distributions", "waveforms", "sobol", "trial", "before-after")
# calibrate definition stops where an iteration's cohort needs weights of an effective size
# of at least this share of its members
ACCEPT_SHARE = 0.8
# calibrate definition: fits at most, and the seed of iteration 0's cohort
DEFINITION_ITERATIONS = 3
DEFINITION_SEED = 1
# calibrate patient: emcee's walkers and steps, and the posterior draws written as members
POSTERIOR_WALKERS = 32
POSTERIOR_STEPS = 400
POSTERIOR_MEMBERS = 500
