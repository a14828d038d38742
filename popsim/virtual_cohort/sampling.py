"""A cohort's members (Members, struct of arrays) sampled from its definition: parameters,
sex, body size, activation timing and aortic opening, all up front from the request's seed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from popsim.cohorts.grades import GRADES
from popsim.cohorts.sampler import correlated_uniforms, sample, sample_body, sample_ejection_share
from popsim.cohorts.timing import ActivationTiming, draw_spread
from popsim.errors import InputError
from popsim.model.body import BODY_SIZE_NAMES
from popsim.model.cases import (
    base_area_cm2, diameter_of_area_mm, open_to_area, set_case_opening, set_opening_ratio,
)
from popsim.model.matrix import INSIDE_THE_BEAT, apply_timing_law, check_members, parameter_matrix
from popsim.model.parameters import PARAMETER_INDEX, default_vector
from popsim.solver import paper_starts
from popsim.virtual_cohort.request import CohortRequest


@dataclass
class Members:
    """The sampled cohort, struct of arrays: params[parameter, member]."""
    params: np.ndarray
    starts: np.ndarray            # [member, state]
    group: np.ndarray             # grade name, "case N" or a sweep's "area A" per member
    male: np.ndarray
    member_id: np.ndarray
    body: dict[str, np.ndarray]   # popsim.model.body.BODY_SIZE_NAMES -> one value per member
    # each member's ejection share at 60 beats/min under the timing law (cohorts/timing.py;
    # NaN without a law); None: NaN for every member
    ejection_share: np.ndarray | None = None

    def ejection_shares(self, lo: int, hi: int) -> np.ndarray:
        return np.full(hi - lo, np.nan) if self.ejection_share is None else \
            self.ejection_share[lo:hi]


def set_opening(params: np.ndarray, group: str, rng: np.random.Generator | None,
                field: str = "areas") -> None:
    """Aortic opening of the members of params[parameter, member] (a group's columns): the
    paper's case, the sweep's area (an area above a member's A_base is refused as the option
    ``field``: the sweep's areas, or the sensitivity analysis' area), or an area drawn in the
    grade's band for each member's own annulus."""
    if group.startswith("case "):
        set_case_opening(params, int(group.split()[1]))
        return
    if group.startswith("area "):
        open_to_area(params, float(group.split()[1]), field)
        return
    band = GRADES[group]
    if band is None:
        set_opening_ratio(params, np.ones(params.shape[1]))
        return
    area = rng.uniform(band[0], band[1], params.shape[1])
    a_base = base_area_cm2(params[PARAMETER_INDEX["d_base_ao"]])
    if np.any(area > a_base):
        raise InputError("d_base_ao", f"large enough for the {group} band (an annulus "
                         f"below {diameter_of_area_mm(band[1]):.1f} mm cannot open "
                         f"to {band[1]} cm2)")
    set_opening_ratio(params, area / a_base)


def set_activation_timing(params: np.ndarray, timing: ActivationTiming, male,
                          spread, sets: dict[str, float], share=None) -> None:
    """t1_fraction and t2_fraction of the members of params[parameter, member] by the
    definition's timing law (popsim.model.matrix.apply_timing_law; ``share``: each member's
    drawn ejection share, None: the law's), unless --set fixes them; a member whose
    contraction the law puts outside the beat is refused."""
    law = apply_timing_law(params, timing, male, spread, sets, share)
    if not law.outside.any():
        return
    period = params[PARAMETER_INDEX["heart_period"]]
    worst, at = law.failure(period)
    if "heart_period" in sets:
        raise InputError("heart_period", "a period at which the cohort definition's timing "
                         f"law puts the contraction inside the beat {INSIDE_THE_BEAT}; "
                         f"{at}; set t1_fraction and t2_fraction as well to fix the "
                         "timing by hand", float(period[worst]))
    raise InputError("timing", "a law that puts the contraction inside the beat "
                     f"{INSIDE_THE_BEAT} for every member; {at}")


def sample_members(request: CohortRequest) -> Members:
    """All members' parameters, sex and body size, sampled up front from one generator seeded
    with the request's seed (so the rows do not depend on chunking or threads), and checked:
    an InputError here comes before anything is written. Body size, the timing spread and the
    copula of a definition's [[correlations]] come from further streams of the same seed, so
    that they leave the model parameters' draws as they are. The starts are left NaN
    (start_members sets them)."""
    rng = np.random.default_rng(request.seed)
    # a fourth stream draws a drawn ejection share: spawn's first three children are the
    # same whatever the count, so a definition without one draws as before
    body_rng, timing_rng, copula_rng, share_rng = (
        np.random.default_rng(child) for child in np.random.SeedSequence(request.seed).spawn(4))
    timing = request.spec.timing
    nominal = default_vector()
    groups = request.groups
    total = request.size
    params = np.empty((len(nominal), total))
    male = np.zeros(total, dtype=bool)
    group = np.empty(total, dtype=object)
    body = {name: np.empty(total) for name in BODY_SIZE_NAMES}
    shares = np.full(total, np.nan)
    for g, name in enumerate(groups):
        columns = slice(g * request.n, (g + 1) * request.n)
        if request.areas is None or g == 0:  # a sweep: the same patients at every area
            uniforms = correlated_uniforms(request.spec, request.n, copula_rng)
            sex, values = sample(request.spec, request.n, rng, nominal, uniforms)
            sizes = sample_body(request.spec, sex, body_rng, uniforms)
            spread = None if timing is None else draw_spread(request.n, timing_rng)
            share = sample_ejection_share(request.spec, sex, share_rng, uniforms)
        male[columns] = sex
        for quantity, column in sizes.items():
            body[quantity][columns] = column
        own = parameter_matrix(request.n, values, request.sets)
        if timing is not None:
            set_activation_timing(own, timing, sex, spread, request.sets, share)
            shares[columns] = timing.share_at_60_bpm if share is None else share
        set_opening(own, name, rng)
        params[:, columns] = own
        group[columns] = name
    check_members(params)
    return Members(params, paper_starts(total), group.astype(str), male,
                   np.arange(total, dtype=np.int64), body, shares)
