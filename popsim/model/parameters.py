"""The paper's parameters as data: value, unit, source and allowed range of every model input.

The kernels' parameter rows follow this table (kernels/layout.py derives the index ``NAME`` of
each parameter ``name`` from it); one member's parameters are one column of
``params[parameter, member]``. To add a parameter, add its row here. Base layer: no numba.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from popsim.errors import InputError, did_you_mean
from popsim.model.tables import VALVES

PAPER = "Laubscher, Liebenberg & Herbst 2022, Med. Eng. Phys. 106:103838"
HEART = f"{PAPER}, Table heart_table_a (Bozkurt 2019; Korakianitis & Shi 2006)"
VESSELS = f"{PAPER}, Table sys_pul_net_pars"
VALVE_DATA = f"{PAPER}, Table valve_data"
ATRIA = ("Korakianitis & Shi 2006; MODEL.md: the paper's Table heart_table_a prints "
         "Emax = Emin, which would leave the atria passive")
START = f"{PAPER}, section Numerics"
INF = math.inf


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    unit: str
    source: str
    description: str
    low: float = 0.0          # allowed range, exclusive of low unless low_inclusive
    high: float = INF         # inclusive
    low_inclusive: bool = False

    @property
    def range_text(self) -> str:
        """The allowed range as an interval, e.g. "(0, 90] deg" or "(0, inf) mmHg/mL"."""
        low = "(-inf" if self.low == -INF else ("[" if self.low_inclusive else "(") + \
            f"{self.low:g}"
        high = "inf)" if self.high == INF else f"{self.high:g}]"
        return f"{low}, {high} {self.unit}"

    def allows(self, value) -> np.ndarray:
        """Which of ``value`` (a number or an array) lie in the allowed range."""
        value = np.asarray(value, dtype=float)
        return np.isfinite(value) & (value <= self.high) & (
            (value >= self.low) if self.low_inclusive else (value > self.low))

    def check(self, value: float) -> None:
        if not self.allows(value):
            raise InputError(self.name, f"in {self.range_text}", value)


def _p(name, value, unit, source, description, low=0.0, high=INF, low_inclusive=False):
    return Parameter(name, float(value), unit, source, description, low, high, low_inclusive)


def _valves(prefix, values, unit, source, description, low=0.0, high=INF):
    return [_p(f"{prefix}_{v}", x, unit, source, f"{description}, {v.upper()}", low, high)
            for v, x in zip(VALVES, values)]


PARAMETER_TABLE: tuple[Parameter, ...] = tuple([
    _p("heart_period", 1.0, "s", HEART, "heart period T (60/heart rate)", 0.2, 3.0),
    _p("t1_fraction", 0.3, "1", HEART, "end of ventricular contraction T1 / T", 0.0, 1.0),
    _p("t2_fraction", 0.45, "1", HEART, "end of ventricular relaxation T2 / T", 0.0, 1.0),
    _p("ta_fraction", 0.8, "1", HEART, "onset of atrial contraction Ta / T", 0.0, 1.0),
    _p("atrial_delay", 0.04, "s", HEART, "atrial activation delay D", 0.0, 1.0, True),
    _p("lv_es", 2.5, "mmHg/mL", HEART, "LV end-systolic elastance Es"),
    _p("lv_ed", 0.1, "mmHg/mL", HEART, "LV end-diastolic elastance Ed"),
    _p("lv_v0", 5.0, "mL", HEART, "LV unstressed volume", 0.0, INF, True),
    _p("lv_p0", 1.0, "mmHg", HEART, "LV unstressed pressure", -INF, INF),
    _p("rv_es", 1.15, "mmHg/mL", HEART, "RV end-systolic elastance Es"),
    _p("rv_ed", 0.1, "mmHg/mL", HEART, "RV end-diastolic elastance Ed"),
    _p("rv_v0", 10.0, "mL", HEART, "RV unstressed volume", 0.0, INF, True),
    _p("rv_p0", 1.0, "mmHg", HEART, "RV unstressed pressure", -INF, INF),
    _p("la_emax", 0.25, "mmHg/mL", ATRIA, "LA maximum elastance"),
    _p("la_emin", 0.15, "mmHg/mL", ATRIA, "LA minimum elastance"),
    _p("la_v0", 4.0, "mL", HEART, "LA unstressed volume", 0.0, INF, True),
    _p("la_p0", 1.0, "mmHg", HEART, "LA unstressed pressure", -INF, INF),
    _p("ra_emax", 0.25, "mmHg/mL", ATRIA, "RA maximum elastance"),
    _p("ra_emin", 0.15, "mmHg/mL", ATRIA, "RA minimum elastance"),
    _p("ra_v0", 4.0, "mL", HEART, "RA unstressed volume", 0.0, INF, True),
    _p("ra_p0", 1.0, "mmHg", HEART, "RA unstressed pressure", -INF, INF),
    _p("r_as", 0.003, "mmHg s/mL", VESSELS, "aortic sinus resistance"),
    _p("l_as", 6.2e-5, "mmHg s^2/mL", VESSELS, "aortic sinus inertance"),
    _p("c_as", 0.08, "mL/mmHg", VESSELS, "aortic sinus compliance"),
    _p("r_sat", 0.05, "mmHg s/mL", VESSELS, "systemic arteries resistance"),
    _p("l_sat", 0.0017, "mmHg s^2/mL", VESSELS, "systemic arteries inertance"),
    _p("c_sat", 1.6, "mL/mmHg", VESSELS, "systemic arteries compliance"),
    _p("r_sar", 0.5, "mmHg s/mL", VESSELS, "systemic arterioles resistance"),
    _p("r_scp", 0.52, "mmHg s/mL", VESSELS, "systemic capillaries resistance"),
    _p("r_svn", 0.075, "mmHg s/mL", VESSELS, "systemic veins resistance"),
    _p("c_svn", 22.0, "mL/mmHg", VESSELS, "systemic veins compliance"),
    _p("r_ps", 0.002, "mmHg s/mL", VESSELS, "pulmonary sinus resistance"),
    _p("l_ps", 5.2e-5, "mmHg s^2/mL", VESSELS, "pulmonary sinus inertance"),
    _p("c_ps", 0.18, "mL/mmHg", VESSELS, "pulmonary sinus compliance"),
    _p("r_pat", 0.01, "mmHg s/mL", VESSELS, "pulmonary arteries resistance"),
    _p("l_pat", 0.0017, "mmHg s^2/mL", VESSELS, "pulmonary arteries inertance"),
    _p("c_pat", 5.0, "mL/mmHg", VESSELS, "pulmonary arteries compliance"),
    _p("r_par", 0.05, "mmHg s/mL", VESSELS, "pulmonary arterioles resistance"),
    _p("r_pcp", 0.05, "mmHg s/mL", VESSELS, "pulmonary capillaries resistance"),
    _p("r_pvn", 0.006, "mmHg s/mL", VESSELS, "pulmonary veins resistance"),
    _p("c_pvn", 30.0, "mL/mmHg", VESSELS, "pulmonary veins compliance"),
    *_valves("cq", (350.0, 400.0, 350.0, 400.0), "mL/(s mmHg^0.5)",
             f"{PAPER}, text of eq. korak_q (Korakianitis & Shi 2006)",
             "valve-1/2 flow coefficient CQ"),
    *_valves("kp", (5500.0,) * 4, "rad/(s^2 mmHg)", f"{PAPER}, text of eq. korak_force",
             "valve-2 force coefficient Kp"),
    *_valves("ar_max", (1.0,) * 4, "1", f"{PAPER}, Table cases",
             "valve-1 open area ratio Ar_max", 0.0, 1.0),
    *_valves("d_base", (24.7, 27.0, 25.0, 28.0), "mm", VALVE_DATA, "valve base diameter"),
    *_valves("h_cusp", (17.5, 19.17, 17.6, 19.9), "mm", VALVE_DATA, "cusp height"),
    *_valves("t_cusp", (0.61, 1.3, 0.4, 0.9), "mm", VALVE_DATA, "cusp thickness"),
    *_valves("theta_max", (75.0,) * 4, "deg", VALVE_DATA, "maximum opening angle", 0.0, 90.0),
    *_valves("theta_min", (5.0,) * 4, "deg", VALVE_DATA, "minimum opening angle", 0.0, 90.0),
    _p("d_sinus_ao", 30.4, "mm", VALVE_DATA, "aortic sinus diameter at the nozzle exit"),
    _p("d_sinus_po", 30.6, "mm", VALVE_DATA, "pulmonary sinus diameter at the nozzle exit"),
    _p("theta_reference", 75.0, "deg", "MODEL.md, Area ratio and stenosis",
       "healthy opening angle in the area-ratio denominator", 0.0, 90.0),
    _p("blood_viscosity", 0.0035, "Pa s", f"{PAPER} (Yan 2021)", "blood dynamic viscosity mu"),
    _p("blood_density", 995.0, "kg/m^3", f"{PAPER} (Vitello 2015)", "blood density rho"),
    _p("cusp_density", 1060.0, "kg/m^3", f"{PAPER} (Yan 2021)", "cusp tissue density"),
    _p("v_la_start", 2.5, "mL", START, "initial LA volume"),
    _p("v_lv_start", 800.0, "mL", START, "initial LV volume"),
    _p("v_ra_start", 2.5, "mL", START, "initial RA volume"),
    _p("v_rv_start", 500.0, "mL", START, "initial RV volume"),
    _p("p_start", 1.0, "mmHg", START, "initial pressure of every vessel", -INF, INF),
])

PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in PARAMETER_TABLE)
PARAMETER_INDEX: dict[str, int] = {name: i for i, name in enumerate(PARAMETER_NAMES)}
PARAMETERS: dict[str, Parameter] = {p.name: p for p in PARAMETER_TABLE}


def unknown_parameter(name: str, field: str = "sets") -> InputError:
    """The refusal of a --set NAME that is no parameter, with the nearest one and its unit."""
    hint = did_you_mean(name, PARAMETERS, lambda near: f" (in {PARAMETERS[near].unit})"
                        if PARAMETERS[near].unit not in ("", "-") else "")
    return InputError(field, "NAME=VALUE with NAME a parameter (popsim parameters lists "
                      f"them{hint})", name)

# Named parameter sets: overrides of the defaults above.
PARAMETER_SETS: dict[str, dict[str, float]] = {
    "default": {},
    # Table heart_table_a exactly as printed (Emax = Emin: passive atria).
    "as_printed": {"la_emax": 0.25, "la_emin": 0.25, "ra_emax": 0.15, "ra_emin": 0.15},
}


@dataclass(frozen=True)
class Relation:
    """A relation between two parameters that every member must keep: ``name`` below (or
    above) ``other``, with why."""
    name: str
    below: bool
    other: str
    why: str = ""

    @property
    def text(self) -> str:
        why = f" ({self.why})" if self.why else ""
        return f"{'below' if self.below else 'above'} {self.other}{why}"

    def holds(self, value, other) -> np.ndarray:
        return np.asarray(value < other if self.below else value > other)


RELATIONS: tuple[Relation, ...] = (
    Relation("t1_fraction", True, "t2_fraction"),
    *(Relation(f"theta_min_{v}", True, f"theta_max_{v}") for v in VALVES),
    *(Relation(f"d_sinus_{v}", False, f"d_base_{v}", "the nozzle exit widens")
      for v in ("ao", "po")),
)


def default_vector(parameter_set: str = "default") -> np.ndarray:
    """The parameter vector of the nominal patient, optionally under a named set."""
    if parameter_set not in PARAMETER_SETS:
        raise InputError("parameter_set", " | ".join(PARAMETER_SETS), parameter_set)
    vector = np.array([p.value for p in PARAMETER_TABLE])
    for name, value in PARAMETER_SETS[parameter_set].items():
        vector[PARAMETER_INDEX[name]] = value
    return vector


def parameter_vector(values, field: str = "parameters") -> np.ndarray:
    """``values`` as a checked parameter vector (check_vector): the one check of a vector
    given whole, by the API (popsim.simulate(parameters=...)) as by --member's row."""
    try:
        vector = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(field, f"a vector of the {len(PARAMETER_TABLE)} model parameters in "
                         "PARAMETER_TABLE's order", type(values).__name__) from None
    if vector.shape != (len(PARAMETER_TABLE),):
        raise InputError(field, f"a vector of the {len(PARAMETER_TABLE)} model parameters in "
                         "PARAMETER_TABLE's order", f"shape {vector.shape}")
    check_vector(vector)
    return vector


def check_vector(vector: np.ndarray) -> None:
    """Raise InputError naming the first parameter outside its allowed range (NaN is in none),
    or a violated relation between parameters."""
    for param, value in zip(PARAMETER_TABLE, vector):
        param.check(float(value))
    for relation in RELATIONS:
        value = float(vector[PARAMETER_INDEX[relation.name]])
        if not relation.holds(value, float(vector[PARAMETER_INDEX[relation.other]])):
            raise InputError(relation.name, relation.text, value)
