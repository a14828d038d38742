"""popsim: population simulator of aortic stenosis (Laubscher, Liebenberg & Herbst 2022).

    popsim.simulate(valve="M3", case=4)          # one patient, its last beat
    popsim.cohort(n=500, grade="severe")         # a cohort as a DataFrame, one row per member
    popsim.sweep(areas=[0.6, 0.8, 1.0], n=100)   # the same patients at several valve areas
    popsim.read("severe.parquet")                # a popsim file with categories and units
    popsim.implant("severe.parquet", ["sapien3"])  # a valve-replacement trial of a cohort

``import popsim`` is light: the Numba kernels, pandas and the library load when first used.
"""

from popsim._version import __version__  # noqa: E402,F401

import importlib as _importlib  # noqa: E402
import importlib.util as _util  # noqa: E402
import pathlib as _pathlib  # noqa: E402

from popsim.errors import InputError  # noqa: E402

# A source checkout keeps kernels/, cohorts/ and cli.py beside popsim/ (pyproject.toml maps them
# into the package): importing it from there needs an editable install.
if not (_pathlib.Path(__file__).parent / "kernels").is_dir() and \
        _util.find_spec("popsim.kernels") is None:
    raise ImportError("popsim is imported from its source tree, which needs an editable "
                      "install: pip install -e .  (or run from another folder)")

# Every function of the _API (popsim.api, which loads them when first used).
_API = ("CohortRun", "Executor", "SimulationResult", "TrialRun", "analyze", "bench",
       "calibrate_definition", "calibrate_patient", "calibrate_population", "cohort", "export",
       "implant", "parameters", "plot", "read", "sensitivity", "simulate", "sweep", "whatif")
__all__ = ["InputError", "__version__", *_API]


def __getattr__(name):
    if name in _API:
        return getattr(_importlib.import_module("popsim.api"), name)
    raise AttributeError(f"module 'popsim' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_API})
