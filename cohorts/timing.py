"""Ventricular activation timing of cohort members from their heart rate (a cohort definition's
``[timing]`` tables).

The paper's activation rises to its peak at T1 = 0.3 T and ends at T2 = 0.45 T; scaled with the
period, systole shortens in proportion to it, where in people the ejection time shortens by
about 1.7 ms per beat per minute. Under a ``[timing]`` law a member's T1 is the duration that
gives it the published ejection time for its heart rate and sex:

    LVET(HR, sex) = intercept - slope HR (+ a per-member spread)     [ms]
    T1 = LVET / share(HR),  share(HR) = share_at_60 + share_slope (HR - 60)
    T2 = T1 + relaxation_fraction T

share(HR) is the model's own ejection time as a share of its rise of activation, calibrated on
the paper's patient (research/activation_timing.py); relaxation keeps the paper's 0.15 T. A
definition may instead draw each member's share at 60 beats/min (``[timing.ejection_share]``
with a distribution, as a parameter's: the member's ``ejection_share``), which calibrate
definition fits to published ejection times like any parameter; the law's central share is
then that distribution's mean.
Without a ``[timing]`` table the fractions t1_fraction and t2_fraction are the parameters'
(fixed, or drawn as any parameter). docs/activation_timing.md shows what follows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from popsim.cohorts.sexes import by_sex
from popsim.errors import InputError
from popsim.model.parameters import Parameter

SECTIONS = ("ejection_time_ms", "ejection_share", "relaxation_fraction")
SPREAD_SDS = 2.5  # the per-member spread is a normal truncated at this many sd
SHARE_NAME = "ejection_share"
# the quantity a [timing.ejection_share] distribution draws, as a parameter table's row
EJECTION_SHARE = Parameter(SHARE_NAME, float("nan"), "1", "the cohort definition's timing law",
                           "the model's ejection time as a share of its rise of activation "
                           "at 60 beats/min, LVET / T1", 0.1, 1.0, True)
SHARE_KEYS = ("at_60_bpm", "slope_per_bpm", "source")


@dataclass(frozen=True)
class ActivationTiming:
    """The timing law of a cohort definition (values by sex are (female, male) pairs)."""
    intercept_ms: tuple[float, float]
    slope_ms_per_bpm: tuple[float, float]
    sd_ms: tuple[float, float]
    share_at_60_bpm: float
    share_slope_per_bpm: float
    relaxation_fraction: float
    # each member's share at 60 beats/min drawn from this (a cohorts.spec.ParameterDistribution
    # named ejection_share); None: share_at_60_bpm for every member
    share_distribution: object | None = None

    def ejection_time_s(self, heart_period_s, male) -> np.ndarray:
        """The regression's ejection time [s] for heart periods [s] and sex (True: male; a
        number in [0, 1] weighs the two sexes' relations)."""
        weight = np.asarray(male, dtype=float)
        intercept = self.intercept_ms[0] + weight * (self.intercept_ms[1] - self.intercept_ms[0])
        slope = self.slope_ms_per_bpm[0] + weight * (self.slope_ms_per_bpm[1]
                                                     - self.slope_ms_per_bpm[0])
        return 1e-3 * (intercept - slope * 60.0 / np.asarray(heart_period_s, dtype=float))

    def fractions(self, heart_period_s, male, spread=0.0,
                  share_at_60_bpm=None) -> tuple[np.ndarray, np.ndarray]:
        """(t1_fraction, t2_fraction) of members with these heart periods [s] and sex, each
        member's ejection time moved by ``spread`` sd of the regression's scatter; each
        member's share at 60 beats/min ``share_at_60_bpm`` (the law's own where None)."""
        period = np.asarray(heart_period_s, dtype=float)
        weight = np.asarray(male, dtype=float)
        sd = 1e-3 * (self.sd_ms[0] + weight * (self.sd_ms[1] - self.sd_ms[0]))
        ejection = self.ejection_time_s(period, male) + sd * np.asarray(spread, dtype=float)
        at_60 = self.share_at_60_bpm if share_at_60_bpm is None else np.asarray(
            share_at_60_bpm, dtype=float)
        share = at_60 + self.share_slope_per_bpm * (60.0 / period - 60.0)
        t1 = ejection / share
        return t1 / period, t1 / period + self.relaxation_fraction


def _pair(value, where: str) -> tuple[float, float]:
    pair = by_sex(value, where)
    if not all(map(math.isfinite, pair)):
        raise InputError(where, "a finite number", value)
    return pair


def _number(table: dict, key: str, where: str, low: float, high: float) -> float:
    value = _pair(table.get(key), f"{where}.{key}")
    if value[0] != value[1] or not low <= value[0] <= high:
        raise InputError(f"{where}.{key}", f"one number in [{low:g}, {high:g}]", table.get(key))
    return value[0]


def parse_timing(data: dict | None, share_distribution=None) -> ActivationTiming | None:
    """The [timing] tables of a definition, validated (None: no timing law).
    ``share_distribution(entry)`` reads a [timing.ejection_share] table that draws the share
    (one with a ``distribution``: cohorts.spec passes its parameter reader)."""
    if data is None:
        return None
    if not isinstance(data, dict) or set(data) != set(SECTIONS):
        raise InputError("timing", "the tables [timing." + "], [timing.".join(SECTIONS) + "]",
                         sorted(data) if isinstance(data, dict) else data)
    for name, table in data.items():
        if not isinstance(table, dict):
            raise InputError(f"timing.{name}", "a table", table)
    ejection, share, relax = (data[name] for name in SECTIONS)
    intercept, slope, sd = _ejection_time_law(ejection)
    at_60, drawn = _share_at_60_bpm(share, share_distribution)
    share_slope = _number(share, "slope_per_bpm", "timing.ejection_share", -0.01, 0.01)
    relaxation = _number(relax, "value", "timing.relaxation_fraction", 0.01, 0.5)
    return ActivationTiming(intercept, slope, sd, at_60, share_slope, relaxation, drawn)


def _ejection_time_law(ejection: dict):
    """[timing.ejection_time_ms]: intercept, slope and sd by sex, in their ranges."""
    where = "timing.ejection_time_ms"
    known = {"intercept", "slope", "sd", "source"}
    for key in ejection:
        if key not in known:
            raise InputError(f"{where}.{key}", "one of " + ", ".join(sorted(known)), key)
    intercept = _pair(ejection.get("intercept"), f"{where}.intercept")
    slope = _pair(ejection.get("slope"), f"{where}.slope")
    sd = _pair(ejection.get("sd", 0.0), f"{where}.sd")
    if not all(100.0 <= x <= 1000.0 for x in intercept):
        raise InputError(f"{where}.intercept", "in [100, 1000] ms", ejection.get("intercept"))
    if not all(0.0 <= x <= 5.0 for x in slope):
        raise InputError(f"{where}.slope", "in [0, 5] ms per beat/min", ejection.get("slope"))
    if not all(0.0 <= x <= 100.0 for x in sd):
        raise InputError(f"{where}.sd", "in [0, 100] ms", ejection.get("sd"))
    return intercept, slope, sd


def _share_at_60_bpm(share: dict, share_distribution):
    """[timing.ejection_share]: the share at 60 beats/min, and its distribution where the
    table draws it (one value for both sexes), else None."""
    if "distribution" not in share or share_distribution is None:
        for key in share:
            if key not in SHARE_KEYS:
                raise InputError(f"timing.ejection_share.{key}", "one of " + ", ".join(
                    SHARE_KEYS) + " (or a distribution of at_60_bpm: distribution, mean, sd, "
                    "low, high)", key)
        return _number(share, "at_60_bpm", "timing.ejection_share", EJECTION_SHARE.low,
                       EJECTION_SHARE.high), None
    drawn = share_distribution({k: v for k, v in share.items() if k != "slope_per_bpm"})
    if drawn.relative_to is not None:
        raise InputError("timing.ejection_share.relative_to", "left out (the share is "
                         "drawn in its own units)", drawn.relative_to)
    for key in ("mean", "sd", "low", "high"):
        pair = getattr(drawn, key)
        if pair[0] != pair[1] and not all(map(math.isnan, pair)):
            raise InputError(f"timing.ejection_share.{key}", "one value for both sexes "
                             "(the law's share is the same for women and men)", share.get(key))
    at_60 = drawn.mean[0] if drawn.distribution != "uniform" else 0.5 * (
        drawn.low[0] + drawn.high[0])
    return at_60, drawn


def draw_spread(n: int, rng: np.random.Generator) -> np.ndarray:
    """Standard normal draws truncated at SPREAD_SDS (by redrawing)."""
    return truncated_normals(n, rng, SPREAD_SDS)


def truncated_normals(n: int, rng: np.random.Generator, limit: float) -> np.ndarray:
    """n standard normals truncated to [-limit, limit], by redrawing those outside."""
    z = rng.standard_normal(n)
    while True:
        outside = np.flatnonzero(np.abs(z) > limit)
        if outside.size == 0:
            return z
        z[outside] = rng.standard_normal(outside.size)
