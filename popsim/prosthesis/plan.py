"""A trial's plan: every member sized for each prosthesis its annulus fits, an effective
orifice area drawn from the size's distribution, the pairs that cannot run given their status,
and the post-implant members (their valves opened to the drawn areas), family by family."""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
import pandas as pd

from popsim.cohorts.timing import truncated_normals
from popsim.errors import InputError
from popsim.io.columns import NOT_RUN, NOT_SIZED, initial_state_column
from popsim.model.body import BODY_SIZE_NAMES
from popsim.model.cases import base_area_cm2
from popsim.model.parameters import PARAMETER_INDEX, PARAMETER_NAMES, check_vector
from popsim.model.tables import STATES
from popsim.prosthesis.catalogue import Prosthesis
from popsim.prosthesis.model import open_to_prosthesis
from popsim.prosthesis.request import TrialRequest
from popsim.prosthesis.sizing import (
    NO_SIZE, annulus_measure, chosen_sizes, not_sized_reason, ppm_grade,
)
from popsim.virtual_cohort.sampling import Members
from popsim.virtual_cohort.starts import conform_starts

EOA_SPREAD_LIMIT = 3.0  # an effective area is drawn within 3 SDs of its size's mean


def eoa_normal_scores(name: str, seed: int, n: int) -> np.ndarray:
    """n standard normals truncated to +-EOA_SPREAD_LIMIT, one per member in the table's order,
    from a stream of the seed and the family's name (so a family's draws do not depend on
    which others the trial has, nor on which members a size fits)."""
    return truncated_normals(n, np.random.default_rng([seed, zlib.crc32(name.encode())]),
                             EOA_SPREAD_LIMIT)


@dataclass
class TrialPlan:
    """Every (prosthesis, member) pair of a trial, prosthesis by prosthesis: the post-implant
    members (struct of arrays, as a cohort's), which of them run, and the trial's columns."""
    members: Members
    runs: np.ndarray           # bool per pair: sized, and its pre-implant member ran
    status: np.ndarray         # the trial status of a pair that does not run, else ""
    detail: np.ndarray
    columns: dict[str, np.ndarray]   # the trial's own columns (trial_columns)
    keep_parts: bool = False   # an interrupted trial's OUT.parts/ is resumed (prepare_trial)


def source_arrays(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cohort's parameters [parameter, member], starts and which members ran ok (whose
    parameters are checked as a cohort checks its members)."""
    params = frame[list(PARAMETER_NAMES)].to_numpy(float).T
    starts = frame[[initial_state_column(s.name, s.unit) for s in STATES]].to_numpy(float)
    pre_ok = frame["status"].astype(str).to_numpy() == "ok"
    for row in np.flatnonzero(pre_ok):
        try:
            check_vector(params[:, row])
        except InputError as err:
            raise InputError("cohort", f"rows a cohort could have made (row {row}: {err})"
                             ) from None
    return params, starts, pre_ok


def pair_statuses(prosthesis: Prosthesis, chosen: np.ndarray, eoa: np.ndarray,
                  d_base: np.ndarray, pre_status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(status, detail) of each member with this family: not_sized (no size's range holds
    its annulus), not_run (the drawn area does not fit inside the model's annulus, whose
    valve cannot open past its base, or the cohort's member did not end ok), else empty (it
    runs)."""
    status = np.full(chosen.size, "", dtype=object)
    detail = np.full(chosen.size, "", dtype=object)
    for row in np.flatnonzero(chosen == NO_SIZE):
        status[row] = NOT_SIZED
        detail[row] = not_sized_reason(prosthesis, float(d_base[row]))
    for row in np.flatnonzero((chosen != NO_SIZE) & ~(eoa < base_area_cm2(d_base))):
        status[row] = NOT_RUN
        detail[row] = (f"effective area {eoa[row]:.2f} cm2 of the "
                       f"{prosthesis.sizes[chosen[row]].name} size at least the annulus's "
                       f"{base_area_cm2(d_base[row]):.2f} cm2 (the model's valve cannot open "
                       "past its base)")
    for row in np.flatnonzero((pre_status != "ok") & (status == "")):
        status[row] = NOT_RUN
        detail[row] = f"the pre-implant member's status is {pre_status[row]}"
    return status, detail


def family_plan(request: TrialRequest, prosthesis: Prosthesis, params: np.ndarray,
                starts: np.ndarray) -> dict:
    """One family's pairs: sizes, drawn areas, statuses, post-implant parameters and starts
    (the pre-implant ones conformed to the new valve), and the trial's columns."""
    frame = request.source.frame
    d_base = params[PARAMETER_INDEX["d_base_ao"]]
    bsa, bmi = frame["bsa_m2"].to_numpy(float), frame["bmi_kg_m2"].to_numpy(float)
    chosen = chosen_sizes(prosthesis, d_base)
    sized = chosen != NO_SIZE
    index = np.where(sized, chosen, 0)
    mean = np.where(sized, np.array([s.eoa_mean_cm2 for s in prosthesis.sizes])[index], np.nan)
    sd = np.array([s.eoa_sd_cm2 for s in prosthesis.sizes])[index]
    eoa = mean + sd * eoa_normal_scores(prosthesis.name, request.seed, request.n)
    status, detail = pair_statuses(prosthesis, chosen, eoa, d_base,
                                   frame["status"].astype(str).to_numpy())
    runs = status == ""
    post, begin = params.copy(), starts.copy()
    opened = post[:, runs]
    open_to_prosthesis(opened, eoa[runs])
    post[:, runs] = opened
    if runs.any() and np.isfinite(starts[runs]).all():
        begin[runs] = conform_starts(starts[runs], post[:, runs])
    labels = np.array([s.label for s in prosthesis.sizes])[index]
    columns = {
        "prosthesis": np.full(request.n, prosthesis.name, dtype=object),
        "prosthesis_kind": np.full(request.n, prosthesis.kind, dtype=object),
        "size_mm": np.where(sized, labels, np.nan),
        "sizing_annulus": annulus_measure(d_base, prosthesis.sizing),
        "sizing_measure": np.full(request.n, f"{prosthesis.sizing} ({prosthesis.sizing_unit})",
                                  dtype=object),
        "eoa_cm2": eoa, "eoa_reference_cm2": mean,
        "eoa_index_cm2_m2": eoa / bsa, "eoa_index_predicted_cm2_m2": mean / bsa,
        "ppm": ppm_grade(eoa / bsa, bmi), "ppm_predicted": ppm_grade(mean / bsa, bmi),
    }
    return dict(params=post, starts=begin, runs=runs, status=status, detail=detail,
                columns=columns)


def plan_trial(request: TrialRequest) -> TrialPlan:
    """Size every member for every prosthesis and draw its effective area; the post-implant
    members of every pair, family by family. Raises InputError (a member a cohort could not
    have made)."""
    frame = request.source.frame
    params, starts, _ = source_arrays(frame)
    parts = [family_plan(request, p, params, starts) for p in request.prostheses]
    k = len(parts)
    members = Members(
        np.concatenate([p["params"] for p in parts], axis=1),
        np.concatenate([p["starts"] for p in parts]),
        np.tile(frame["grade"].astype(str).to_numpy(), k),
        np.tile((frame["sex"].astype(str) == "male").to_numpy(), k),
        np.tile(frame["member_id"].to_numpy(np.int64), k),
        {name: np.tile(frame[name].to_numpy(float), k) for name in BODY_SIZE_NAMES},
        np.tile(frame["ejection_share"].to_numpy(float), k) if "ejection_share" in frame
        else None)
    columns = {key: np.concatenate([p["columns"][key] for p in parts])
               for key in parts[0]["columns"]}
    return TrialPlan(members, *(np.concatenate([p[key] for p in parts])
                                for key in ("runs", "status", "detail")), columns)
