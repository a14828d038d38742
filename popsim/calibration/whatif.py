"""What if: the members of a table (a patient's posterior, or any cohort) re-simulated with a
new aortic valve area (a prosthesis' effective area), heart rate or contractility; the
predicted observables with credible intervals over the members (popsim whatif)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from popsim.cohorts.spec import parse_spec
from popsim.calibration.observables import OBSERVABLE_INDEX, model_frame
from popsim.solver import run_cohort
from popsim.errors import InputError
from popsim.kernels import layout
from popsim.model.cases import check_opening_area, open_to_area
from popsim.model.matrix import INSIDE_THE_BEAT, apply_timing_law
from popsim.model.parameters import PARAMETER_INDEX, PARAMETER_NAMES, check_vector
from popsim.virtual_cohort.rows import default_timing
from popsim.analysis.statistics import member_weights, weighted_quantiles
from popsim.model.tables import STATES
from popsim.io.columns import EJECTION_SHARE_COLUMN, initial_state_column
from popsim.model.valve_models import valve_model_code
from popsim.model.defaults import MAX_BEATS, MIN_BEATS, STEADY_TOL
from popsim.virtual_cohort.request import cohort_settings
from popsim.virtual_cohort.starts import conform_starts

PREDICTED = ("mean_gradient_mmhg", "peak_velocity_m_s", "stroke_volume_ml",
             "systolic_pressure_mmhg", "cardiac_output_l_min")
LV_SYSTOLIC = "lv_systolic_pressure_mmhg"
INTERVAL = (0.05, 0.95)   # the 90% credible interval
HEART_RATE_RANGE = (30.0, 180.0)
CONTRACTILITY_RANGE = (0.2, 5.0)


@dataclass(frozen=True)
class Scenario:
    """One change to every member: the aortic opening area [cm2], the heart rate [1/min] or a
    factor on the LV end-systolic elastance (contractility); None leaves it."""
    area_cm2: float | None = None
    heart_rate_bpm: float | None = None
    contractility: float | None = None

    @property
    def label(self) -> str:
        parts = [f"area {self.area_cm2:g} cm2" if self.area_cm2 is not None else "",
                 f"heart rate {self.heart_rate_bpm:g}/min" if self.heart_rate_bpm else "",
                 f"contractility x{self.contractility:g}" if self.contractility else ""]
        return ", ".join(p for p in parts if p) or "as calibrated"

    def check(self) -> None:
        if self.area_cm2 is not None:
            check_opening_area(self.area_cm2, "areas")
        if self.heart_rate_bpm is not None and not (
                HEART_RATE_RANGE[0] <= self.heart_rate_bpm <= HEART_RATE_RANGE[1]):
            raise InputError("heart_rate", "in [%g, %g] /min" % HEART_RATE_RANGE,
                             self.heart_rate_bpm)
        if self.contractility is not None and not (
                CONTRACTILITY_RANGE[0] <= self.contractility <= CONTRACTILITY_RANGE[1]):
            raise InputError("contractility", "a factor in [%g, %g]" % CONTRACTILITY_RANGE,
                             self.contractility)

    def apply(self, params: np.ndarray) -> np.ndarray:
        """The members' parameters with this change (a copy)."""
        params = params.copy()
        if self.area_cm2 is not None:
            open_to_area(params, self.area_cm2, "areas")
        if self.heart_rate_bpm is not None:
            old = params[PARAMETER_INDEX["heart_period"]].copy()
            params[PARAMETER_INDEX["heart_period"]] = 60.0 / self.heart_rate_bpm
            # the atrial delay keeps its share of the beat
            params[PARAMETER_INDEX["atrial_delay"]] *= params[PARAMETER_INDEX["heart_period"]] / old
        if self.contractility is not None:
            params[PARAMETER_INDEX["lv_es"]] *= self.contractility
        return params


def table_members(table: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray, np.ndarray, str]:
    """The ok members of a cohort table: their rows, parameters [parameter, member], start
    states and the valve model."""
    missing = [n for n in PARAMETER_NAMES if n not in table]
    if missing or "status" not in table:
        raise InputError("posterior", f"a popsim cohort table (column "
                         f"{(missing or ['status'])[0]} is missing)")
    ok = table[table["status"].astype(str) == "ok"]
    if ok.empty:
        raise InputError("posterior", "a table with members of status ok")
    models = set(ok["valve_model"].astype(str))
    if len(models) != 1:
        raise InputError("posterior", "a table of one valve model", sorted(models))
    params = ok[list(PARAMETER_NAMES)].to_numpy(float).T.copy()
    for row, vector in zip(ok.index, params.T):  # as simulate --member checks its row
        try:
            check_vector(vector)
        except InputError as err:
            raise InputError("posterior", f"rows a cohort could have made (row {row}: {err})"
                             ) from None
    starts = ok[[initial_state_column(s.name, s.unit) for s in STATES]].to_numpy(float)
    return ok, params, starts, models.pop()


def member_shares(table: pd.DataFrame, ok: pd.DataFrame) -> np.ndarray:
    """Each member's ejection share at 60 beats/min (cohorts/timing.py): its column where the
    table has it, else (a table made before the column, a member without a timing law) the
    share of the table's own definition's law, else the default's."""
    share = ok[EJECTION_SHARE_COLUMN].to_numpy(float).copy() if EJECTION_SHARE_COLUMN in ok \
        else np.full(len(ok), np.nan)
    missing = ~np.isfinite(share)
    if missing.any():
        text = table.attrs.get("popsim", {}).get("cohort_definition")
        try:
            timing = parse_spec(text).timing if isinstance(text, str) else None
        except InputError:
            timing = None
        share[missing] = (timing or default_timing()).share_at_60_bpm
    return share


def predict(table: pd.DataFrame, scenarios: list[Scenario]) -> pd.DataFrame:
    """Per scenario and predicted quantity: the median and 90% interval over the members
    (weighted by a calibrated table's weight), and how many members ran to steady state."""
    for scenario in scenarios:
        scenario.check()
    ok, params, starts, valve = table_members(table)
    weights = member_weights(ok["weight"]) if "weight" in ok else np.ones(len(ok))
    code = valve_model_code(valve)
    rows = []
    male = (ok["sex"].astype(str) == "male").to_numpy() if "sex" in ok else \
        np.zeros(len(ok), dtype=bool)
    share = member_shares(table, ok)
    for scenario in scenarios:
        changed = scenario.apply(params)
        if scenario.heart_rate_bpm is not None:  # the timing law follows the heart rate
            law = apply_timing_law(changed, default_timing(), male, share=share)
            if law.outside.any():
                raise InputError("heart_rate", "a rate at which the timing law puts the "
                                 f"contraction inside the beat {INSIDE_THE_BEAT}; "
                                 f"{law.failure(changed[PARAMETER_INDEX['heart_period']])[1]}",
                                 scenario.heart_rate_bpm)
        begin = conform_starts(starts, changed) if np.isfinite(starts).all() else None
        out = run_cohort(changed, code, cohort_settings(), MIN_BEATS, MAX_BEATS, STEADY_TOL,
                         begin)
        body = [ok[name].to_numpy(float) if name in ok else np.nan
                for name in ("height_cm", "weight_kg")]
        frame = model_frame(out["summaries"], changed, *body)
        good = out["status"] == layout.STATUS_OK
        quantities = {name: OBSERVABLE_INDEX[name].values(frame) for name in PREDICTED}
        quantities[LV_SYSTOLIC] = frame[LV_SYSTOLIC].to_numpy(float)
        for name, values in quantities.items():
            use = good & np.isfinite(values)
            q = weighted_quantiles(values[use], weights[use], [0.5, *INTERVAL]) if use.any() \
                else [np.nan] * 3
            rows.append({"scenario": scenario.label, "quantity": name, "median": q[0],
                         "low_90": q[1], "high_90": q[2], "members": int(use.sum()),
                         "of": len(values)})
    return pd.DataFrame(rows)


def format_predictions(frame: pd.DataFrame) -> str:
    lines = [f"{'scenario':<34} {'quantity':<28} {'median':>9} {'90% interval':>21} members"]
    for r in frame.itertuples():
        lines.append(f"{r.scenario:<34} {r.quantity:<28} {r.median:>9.3g} "
                     f"[{r.low_90:>8.3g}, {r.high_90:>8.3g}] {r.members:>4}/{r.of}")
    return "\n".join(lines)
