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

# Every function of the API, by the module that defines it: loaded when first used.
_LAZY = {
    "simulate": "popsim.patient.simulate", "SimulationResult": "popsim.patient.simulate",
    "cohort": "popsim.api.runs", "sweep": "popsim.api.runs", "implant": "popsim.api.runs",
    "CohortRun": "popsim.api.schedule", "read": "popsim.io.read",
    "analyze": "popsim.api.analysis", "sensitivity": "popsim.api.analysis",
    "export": "popsim.api.analysis", "parameters": "popsim.api.analysis",
    "plot": "popsim.api.analysis", "bench": "popsim.api.analysis",
    "calibrate_population": "popsim.api.calibration",
    "calibrate_definition": "popsim.api.calibration",
    "calibrate_patient": "popsim.api.calibration", "whatif": "popsim.api.calibration",
}
__all__ = ["InputError", "__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(_importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'popsim' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_LAZY})
