"""popsim from Python: every command of the command line as a function returning DataFrames
(or a small result holding them), writing files only when asked (``out=``).

    import popsim
    severe = popsim.cohort(n=500, grade="severe")           # one row per virtual patient
    sweep = popsim.sweep(areas=[0.6, 0.8, 1.0], n=100)      # the same patients at each area
    summary = popsim.analyze(severe)                        # medians, IQRs, shares per grade
    again = popsim.read("severe.parquet")                   # categories and units restored
"""

from popsim.api.runs import cohort, implant, sweep
from popsim.io.read import read
from popsim.api.schedule import CohortRun

__all__ = ["CohortRun", "cohort", "implant", "read", "sweep"]
