"""The parameter matrix params[parameter, member] of every run of many members, assembled in
one place: the nominal values, then the drawn or given columns, then --set, then the activation
timing law, then the aortic opening (popsim.model.cases), then the checks.

Cohorts (popsim.virtual_cohort.sampling), the Sobol analysis, the patient posterior and what-if
all build their members here. Base layer: numpy only; the timing law is any object with
ActivationTiming's ``fractions`` (popsim.cohorts.timing)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from popsim.errors import InputError
from popsim.model.parameters import (
    PARAMETER_INDEX, PARAMETER_TABLE, RELATIONS, default_vector,
)

TIMING_NAMES = ("t1_fraction", "t2_fraction")
INSIDE_THE_BEAT = "(0 < T1 < T2 < T)"   # where a timing law must put the contraction


def parameter_matrix(n: int, values: Mapping[str, np.ndarray | float] | None = None,
                     sets: Mapping[str, float] | None = None) -> np.ndarray:
    """params[parameter, member] of n members: the nominal patient's values, then ``values``
    (a column or a number per parameter name: draws, Saltelli points), then ``sets`` (--set
    NAME=VALUE, which win over a definition's draws)."""
    params = np.tile(default_vector()[:, None], (1, n))
    for source in (values or {}, sets or {}):
        for name, value in source.items():
            params[PARAMETER_INDEX[name]] = value
    return params


@dataclass(frozen=True)
class TimingLaw:
    """What a timing law gave the members: its fractions and where they put the contraction
    outside the beat (T1 <= 0 or T2 >= T) for a fraction that --set leaves to it. The
    fractions are in the matrix already: a caller that refuses the members drops it."""
    t1: np.ndarray
    t2: np.ndarray
    outside: np.ndarray

    def failure(self, period: np.ndarray) -> tuple[int, str]:
        """The failing member with the shortest heart period, and what the law gives it."""
        worst = int(np.flatnonzero(self.outside)[np.argmin(period[self.outside])])
        return worst, (f"at {60.0 / period[worst]:.0f} beats/min (heart_period "
                       f"{period[worst]:g} s) it gives T1 = {self.t1[worst]:.2f} T and "
                       f"T2 = {self.t2[worst]:.2f} T")


def apply_timing_law(params: np.ndarray, timing, male, spread=0.0,
                     sets: Mapping[str, float] | None = None, share=None) -> TimingLaw:
    """t1_fraction and t2_fraction of every member from its heart period and sex by a cohort
    definition's timing law (cohorts/timing.py), unless ``sets`` fixes them, in place;
    ``male`` may be a share in [0, 1], which weighs the sexes' relations; ``share`` is each
    member's ejection share at 60 beats/min where the definition draws it (None: the law's).
    Where the law fails is in the returned TimingLaw: to refuse or to leave out is the
    caller's."""
    sets = sets or {}
    t1, t2 = timing.fractions(params[PARAMETER_INDEX["heart_period"]], male, spread, share)
    outside = ((t1 <= 0.0) & ("t1_fraction" not in sets)) | ((t2 >= 1.0)
                                                              & ("t2_fraction" not in sets))
    for name, fraction in zip(TIMING_NAMES, (t1, t2)):
        if name not in sets:
            params[PARAMETER_INDEX[name]] = fraction
    return TimingLaw(t1, t2, outside)


def valid_members(params: np.ndarray) -> np.ndarray:
    """Which members have every parameter in its range and every relation between parameters
    (popsim.model.parameters.RELATIONS) true."""
    valid = np.ones(params.shape[1], dtype=bool)
    for param, row in zip(PARAMETER_TABLE, params):
        valid &= param.allows(row)
    for relation in RELATIONS:
        valid &= relation.holds(params[PARAMETER_INDEX[relation.name]],
                                params[PARAMETER_INDEX[relation.other]])
    return valid


def check_members(params: np.ndarray) -> None:
    """Every member's parameters in range and their relations true (check_vector for many
    members): one line names the first parameter out of range and how many members it
    affects."""
    for param, row in zip(PARAMETER_TABLE, params):
        ok = param.allows(row)
        if not ok.all():
            raise InputError(param.name, f"in {param.range_text} for every member "
                             f"({(~ok).sum()} outside)", float(row[~ok][0]))
    theta_min, theta_max = (params[PARAMETER_INDEX[name]] for name in ("theta_min_ao",
                                                                         "theta_max_ao"))
    closed = theta_min >= theta_max
    if closed.any():  # the opening a grade or area asks for, named as such
        raise InputError("theta_min_ao", "below the stop angle of the requested aortic opening "
                         f"for every member ({closed.sum()} members open to theta_max_ao "
                         f"{theta_max[closed].min():.1f} deg or less, at or below their closed "
                         "stop)", float(theta_min[closed][0]))
    for relation in RELATIONS:
        fails = ~relation.holds(params[PARAMETER_INDEX[relation.name]],
                                params[PARAMETER_INDEX[relation.other]])
        if fails.any():
            raise InputError(relation.name, f"{relation.text} for every member "
                             f"({fails.sum()} not)",
                             float(params[PARAMETER_INDEX[relation.name]][fails][0]))
