"""popsim from Python: every command of the command line as a function returning DataFrames
(or a small result holding them), writing files only when asked (``out=``).

    import popsim
    severe = popsim.cohort(n=500, grade="severe")           # one row per virtual patient
    sweep = popsim.sweep(areas=[0.6, 0.8, 1.0], n=100)      # the same patients at each area
    summary = popsim.analyze(severe)                        # medians, IQRs, shares per grade
    again = popsim.read("severe.parquet")                   # categories and units restored

``popsim`` itself loads these on first use (popsim/__init__.py); importing popsim.api loads
them all.
"""

from popsim import _API
# ruff: noqa: F401 (the names __all__ lists, from the one list in popsim/__init__.py)
from popsim.api.analysis import analyze, bench, export, parameters, plot, sensitivity
from popsim.api.calibration import (
    calibrate_definition, calibrate_patient, calibrate_population, whatif,
)
from popsim.api.runs import TrialRun, cohort, implant, sweep
from popsim.api.schedule import CohortRun, Executor
from popsim.io.read import read
from popsim.patient.simulate import SimulationResult, simulate

__all__ = list(_API)  # declared once, where ``import popsim`` finds the names
