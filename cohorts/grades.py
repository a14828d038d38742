"""Stenosis grades by aortic valve opening area A_base * Ar_max [cm^2]."""

from __future__ import annotations

from popsim.errors import InputError

# name -> [low, high) opening area in cm^2; None: a healthy valve, Ar_max = 1
GRADES: dict[str, tuple[float, float] | None] = {
    "none": None,
    "mild": (1.5, 2.0),
    "moderate": (1.0, 1.5),
    "severe": (0.6, 1.0),
    "critical": (0.3, 0.6),
}
GRADE_SOURCE = ("area bands of the EACVI/ASE 2017 and ACC/AHA 2020 grading (mild > 1.5, "
                "moderate 1.0-1.5, severe < 1.0 cm2); mild capped at 2.0 and 'critical' "
                "(0.3-0.6 cm2), which no current guideline defines, as the project sets them")


def check_grade(grade: str) -> list[str]:
    """The grades a --grade value stands for."""
    if grade == "all":
        return list(GRADES)
    if grade not in GRADES:
        raise InputError("grade", "one of " + ", ".join([*GRADES, "all"]), grade)
    return [grade]


def band_midpoint(grade: str) -> float | None:
    band = GRADES[grade]
    return None if band is None else 0.5 * (band[0] + band[1])


def grade_of_area(area):
    """The grade band each opening area [cm2] falls in (numpy array of names): at or above
    every band "none" (no stenosis), below every band the narrowest band's grade."""
    import numpy as np
    area = np.asarray(area, dtype=float)
    names = np.full(area.shape, "none", dtype=object)
    bands = {name: band for name, band in GRADES.items() if band}
    for name, band in bands.items():
        names[(area >= band[0]) & (area < band[1])] = name
    narrowest = min(bands, key=lambda name: bands[name][0])
    names[area < bands[narrowest][0]] = narrowest
    return names.astype(str)
