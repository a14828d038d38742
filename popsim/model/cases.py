"""The paper's stenosis cases and the relation between aortic opening area and stop angle.

Base layer: plain Python and numpy, no kernels."""

from __future__ import annotations

import math

import numpy as np

from popsim.errors import InputError
from popsim.model.parameters import (
    PARAMETER_INDEX, PARAMETERS, check_vector, default_vector, unknown_parameter,
)
from popsim.model.valve_models import VALVE_MODEL_TABLE, valve_model_code  # noqa: F401

# The kernels' code of each valve model, by name.
VALVE_MODELS = {model.name: code for code, model in enumerate(VALVE_MODEL_TABLE)}
# The aortic opening, which a cohort's grade, case or area sets (set_aortic_opening): a cohort
# refuses them as --set or as a definition's parameters rather than drop them.
OPENING_PARAMETERS = ("ar_max_ao", "theta_max_ao")

# Table cases of the paper: description, valve area [cm^2], Ar_max,AO (M1), theta_max,AO [deg].
CASES = {
    1: ("none", 4.81, 1.0, 74.9),
    2: ("moderate", 1.63, 0.333, 55.1),
    3: ("severe", 1.06, 0.222, 49.4),
    4: ("very severe", 0.64, 0.1333, 43.2),
    5: ("critical", 0.43, 0.0899, 38.8),
}


def check_case(case: int) -> int:
    if case not in CASES:
        raise InputError("case", "one of 1, 2, 3, 4, 5", case)
    return case


# Opening areas a sweep, a sensitivity analysis or a what-if scenario may ask for [cm^2]: (0, 5].
AREA_LIMIT_CM2 = 5.0


def check_opening_area(area: float, field: str, what: str = "opening areas") -> float:
    """An aortic opening area in (0, AREA_LIMIT_CM2] cm^2, else InputError naming ``field``
    (the allowed range said as ``what`` in ...)."""
    if not 0 < area <= AREA_LIMIT_CM2:
        raise InputError(field, f"{what} in (0, {AREA_LIMIT_CM2:g}] cm2".strip(), area)
    return area


def area_ratio_of_angle(theta_deg, theta_reference_deg=75.0):
    """A_r(theta) = (1 - cos theta)^2 / (1 - cos theta_ref)^2, eq. ar_theta [-]."""
    return ((1 - np.cos(np.radians(theta_deg)))
            / (1 - np.cos(np.radians(theta_reference_deg)))) ** 2


def angle_of_area_ratio(area_ratio, theta_reference_deg=75.0):
    """The stop angle theta_max [deg] that opens a valve to area ratio A_r (inverse of
    eq. ar_theta); numbers or arrays."""
    one_minus_cos = np.sqrt(area_ratio) * (1 - np.cos(np.radians(theta_reference_deg)))
    return np.degrees(np.arccos(1 - one_minus_cos))


def base_area_cm2(d_base_mm):
    """A_base = pi d_base^2 / 4 [cm^2] of a base diameter d_base [mm] (or the area of any
    circular section of that diameter)."""
    return math.pi * (0.1 * d_base_mm) ** 2 / 4


def diameter_of_area_mm(area_cm2):
    """The diameter [mm] of a circle of ``area_cm2`` (the inverse of base_area_cm2)."""
    return 10 * np.sqrt(4 * area_cm2 / math.pi)


def set_opening_ratio(params: np.ndarray, ratio) -> None:
    """Open the aortic valve of ``params`` (one vector, or [parameter, member]) to area ratio
    A_r = area / A_base: Ar_max,AO for a model without leaflets and theta_max,AO, with each
    member's theta_reference, for one with leaflets (MODEL.md, Area ratio and stenosis)."""
    theta_reference = params[PARAMETER_INDEX["theta_reference"], ...]
    params[PARAMETER_INDEX["ar_max_ao"], ...] = ratio
    params[PARAMETER_INDEX["theta_max_ao"], ...] = angle_of_area_ratio(ratio, theta_reference)


def set_case_opening(params: np.ndarray, case: int) -> None:
    """Open the aortic valve of ``params`` (one vector, or [parameter, member]) as the paper's
    stenosis case ``case`` (Table cases): its Ar_max,AO and theta_max,AO."""
    _, _, ar_max, theta_max = CASES[check_case(case)]
    params[PARAMETER_INDEX["ar_max_ao"], ...] = ar_max
    params[PARAMETER_INDEX["theta_max_ao"], ...] = theta_max


def open_to_area(params: np.ndarray, area_cm2: float, field: str) -> None:
    """Open every member of params[parameter, member] to ``area_cm2``: an area above a
    member's A_base is refused as the option ``field``."""
    d_base = params[PARAMETER_INDEX["d_base_ao"]]
    a_base = base_area_cm2(d_base)
    if np.any(area_cm2 > a_base):
        raise InputError(field, f"at most every member's A_base (the smallest annulus, "
                         f"{d_base.min():.1f} mm, opens to {a_base.min():.2f} cm2)", area_cm2)
    set_opening_ratio(params, np.full(params.shape[1], area_cm2) / a_base)


def bound_text(value: float, up: bool, digits: int = 4) -> str:
    """A range's bound in ``digits`` significant figures, rounded inward (a lower bound up,
    an upper one down), so that every number the message allows is allowed."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    scale = 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1)
    rounded = (math.ceil if up else math.floor)(value / scale) * scale
    return f"{rounded:.{digits}g}"


def set_aortic_opening(vector: np.ndarray, area_cm2: float) -> None:
    """Make the aortic valve of one parameter vector open to area_cm2 = A_base A_r: above
    the area of its closed stop, at most A_base (set_opening_ratio)."""
    d_base = float(vector[PARAMETER_INDEX["d_base_ao"]])
    a_base = base_area_cm2(d_base)
    theta_ref = float(vector[PARAMETER_INDEX["theta_reference"]])
    theta_min = float(vector[PARAMETER_INDEX["theta_min_ao"]])
    a_closed = a_base * area_ratio_of_angle(theta_min, theta_ref)
    if not (a_closed < area_cm2 <= a_base * (1 + 1e-12)):
        raise InputError("area", f"in ({bound_text(a_closed, up=True)}, "
                         f"{bound_text(a_base, up=False)}] cm2 (above the area of "
                         f"the closed stop theta_min_ao = {theta_min:g} deg, at most A_base of "
                         f"a {d_base:g} mm valve)", area_cm2)
    set_opening_ratio(vector, min(area_cm2 / a_base, 1.0))


def patient_vector(case: int = 1, area_cm2: float | None = None,
                   parameter_set: str = "default",
                   sets: dict[str, float] | None = None) -> np.ndarray:
    """Parameter vector of the paper's patient under stenosis case ``case`` (Table cases), or
    with the aortic valve opened to ``area_cm2`` instead; ``sets`` fix single parameters."""
    vector = default_vector(parameter_set)
    set_case_opening(vector, case)
    for name, value in (sets or {}).items():
        if name not in PARAMETERS:
            raise unknown_parameter(name)
        if name in OPENING_PARAMETERS:
            raise InputError("sets", "a parameter other than " + " and ".join(
                OPENING_PARAMETERS) + ": the aortic opening comes from --case or --area", name)
        vector[PARAMETER_INDEX[name]] = float(value)
    if area_cm2 is not None:
        set_aortic_opening(vector, float(area_cm2))
    check_vector(vector)
    return vector
