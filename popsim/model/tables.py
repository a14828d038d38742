"""The model's named quantities as data: states, right-hand-side outputs, beat summaries,
counters and member statuses, each declared once as a table of rows (name, unit, meaning).

Everything else derives from these rows: the kernels' index constants (kernels/layout.py: the
row of ``name`` is ``PREFIX + NAME``), the Parquet columns and their units
(popsim.virtual_cohort.rows), ``popsim parameters``, the waveform columns and the column
dictionary (popsim.io.columns, docs/columns.md). Parameters have their own table with values,
ranges and sources (popsim.model.parameters). This module is the base layer: plain Python, no
numba, numpy or pandas.
"""

from __future__ import annotations

from dataclasses import dataclass

VALVES = ("ao", "mi", "po", "ti")
VALVE_TITLES = {"ao": "aortic", "mi": "mitral", "po": "pulmonary", "ti": "tricuspid"}


@dataclass(frozen=True)
class Quantity:
    name: str
    unit: str
    meaning: str


def _per_valve(prefix: str, unit: str, meaning: str) -> list[Quantity]:
    return [Quantity(f"{prefix}_{v}", unit, f"{meaning}, {VALVE_TITLES[v]} valve") for v in VALVES]


def _names(rows) -> tuple[str, ...]:
    names = tuple(row.name for row in rows)
    assert len(set(names)) == len(names), "a name declared twice"
    return names


# ---------------------------------------------------------------- states
# The leaflet angle and angular velocity of each valve come last: a model without leaflets
# integrates only the circulation states before them.
CIRCULATION_STATES: tuple[Quantity, ...] = (
    Quantity("v_la", "mL", "left atrial volume"),
    Quantity("v_lv", "mL", "left ventricular volume"),
    Quantity("v_ra", "mL", "right atrial volume"),
    Quantity("v_rv", "mL", "right ventricular volume"),
    Quantity("p_as", "mmHg", "aortic sinus pressure"),
    Quantity("q_as", "mL/s", "aortic sinus flow"),
    Quantity("p_sat", "mmHg", "systemic arterial pressure"),
    Quantity("q_sat", "mL/s", "systemic arterial flow"),
    Quantity("p_svn", "mmHg", "systemic venous pressure"),
    Quantity("p_ps", "mmHg", "pulmonary sinus pressure"),
    Quantity("q_ps", "mL/s", "pulmonary sinus flow"),
    Quantity("p_pat", "mmHg", "pulmonary arterial pressure"),
    Quantity("q_pat", "mL/s", "pulmonary arterial flow"),
    Quantity("p_pvn", "mmHg", "pulmonary venous pressure"),
)
LEAFLET_STATES: tuple[Quantity, ...] = tuple(
    row for v in VALVES for row in (
        Quantity(f"theta_{v}", "rad", f"leaflet opening angle, {VALVE_TITLES[v]} valve"),
        Quantity(f"omega_{v}", "rad/s", f"leaflet angular velocity, {VALVE_TITLES[v]} valve")))
STATES: tuple[Quantity, ...] = CIRCULATION_STATES + LEAFLET_STATES
STATE_NAMES = _names(STATES)

# ---------------------------------------------------------------- right-hand-side outputs
# Algebraic quantities the right-hand side computes on the way. The first QUADRATURES of them
# are continuous in time and integrated over each accepted step with the method's weights
# (kernels/stepper.py, step_quadratures).
QUADRATURE_OUTPUTS: tuple[Quantity, ...] = (
    *_per_valve("q", "mL/s", "valve flow"),
    Quantity("forward_dp_ao", "mmHg", "aortic gradient while the flow is forward, else 0 (in "
             "every valve model Q_AO > 0 exactly when dP_AO > 0)"),
    Quantity("forward_q_ao", "mL/s", "forward aortic flow max(Q_AO, 0)"),
    Quantity("forward_v2_ao", "m^2/s^2", "square of the forward jet velocity, 0 without forward "
             "flow (the Doppler mean gradient)"),
)
RHS_OUTPUTS: tuple[Quantity, ...] = QUADRATURE_OUTPUTS + (
    *_per_valve("dp", "mmHg", "pressure difference P_in - P_out"),
    *_per_valve("ar", "1", "area ratio A_r"),
    *_per_valve("re", "1", "vena-contracta Reynolds number (nozzle law only, else NaN)"),
    *_per_valve("kt", "1", "total loss coefficient K_t (nozzle law only, else NaN)"),
    Quantity("p_la", "mmHg", "left atrial pressure"),
    Quantity("p_lv", "mmHg", "left ventricular pressure"),
    Quantity("p_ra", "mmHg", "right atrial pressure"),
    Quantity("p_rv", "mmHg", "right ventricular pressure"),
)
RHS_OUTPUT_NAMES = _names(RHS_OUTPUTS)
QUADRATURES = len(QUADRATURE_OUTPUTS)

# ---------------------------------------------------------------- beat summaries
SUMMARIES: tuple[Quantity, ...] = (
    Quantity("stroke_volume_ml", "mL",
             "net aortic flow integrated over the beat, regurgitation included"),
    Quantity("cardiac_output_l_min", "L/min", "stroke volume times heart rate"),
    Quantity("lv_systolic_pressure_mmhg", "mmHg", "maximum LV pressure over the beat"),
    Quantity("lv_diastolic_pressure_mmhg", "mmHg", "minimum LV pressure over the beat"),
    Quantity("lv_end_systolic_volume_ml", "mL", "minimum LV volume over the beat"),
    Quantity("lv_end_diastolic_volume_ml", "mL", "maximum LV volume over the beat"),
    Quantity("rv_systolic_pressure_mmhg", "mmHg", "maximum RV pressure over the beat"),
    Quantity("rv_diastolic_pressure_mmhg", "mmHg", "minimum RV pressure over the beat"),
    Quantity("rv_end_systolic_volume_ml", "mL", "minimum RV volume over the beat"),
    Quantity("rv_end_diastolic_volume_ml", "mL", "maximum RV volume over the beat"),
    Quantity("systemic_arterial_systolic_mmhg", "mmHg",
             "maximum systemic arterial pressure P_SAT"),
    Quantity("systemic_arterial_diastolic_mmhg", "mmHg",
             "minimum systemic arterial pressure P_SAT"),
    Quantity("pulmonary_arterial_systolic_mmhg", "mmHg",
             "maximum pulmonary arterial pressure P_PAT"),
    Quantity("pulmonary_arterial_diastolic_mmhg", "mmHg",
             "minimum pulmonary arterial pressure P_PAT"),
    Quantity("ao_peak_gradient_mmhg", "mmHg", "maximum of P_LV - P_AS over the beat"),
    Quantity("ao_mean_gradient_mmhg", "mmHg",
             "mean of P_LV - P_AS over the time with forward aortic flow"),
    Quantity("mi_peak_gradient_mmhg", "mmHg", "maximum of P_LA - P_LV over the beat"),
    Quantity("po_peak_gradient_mmhg", "mmHg", "maximum of P_RV - P_PS over the beat"),
    Quantity("ti_peak_gradient_mmhg", "mmHg", "maximum of P_RA - P_RV over the beat"),
    Quantity("ao_peak_velocity_m_s", "m/s",
             "peak jet velocity as continuous-wave Doppler reads it: maximum of "
             "Q_AO / (A_base A_r) over the forward flow from one opening-surge period "
             "(ao_surge_window_s) after the valve opens (ao_opening_time_s)"),
    Quantity("ao_peak_velocity_instantaneous_m_s", "m/s",
             "raw maximum of Q_AO / (A_base A_r) over all forward flow, the opening surge "
             "included"),
    Quantity("doppler_mean_gradient_mmhg", "mmHg",
             "mean of 4 v(t)^2 over the forward-flow time, v the Doppler envelope: the jet "
             "velocity past the opening-surge window, a straight line from 0 at opening "
             "across it"),
    Quantity("ao_opening_time_s", "s",
             "time in the beat at which the aortic valve opens: with forward flow, its area "
             "first reaches half its fully open area"),
    Quantity("ao_surge_window_s", "s",
             "opening-surge window: the period 2 pi sqrt(L_AS C) of the ringing of the sinus "
             "inertance between ventricle and arteries, C the series compliance at opening"),
    Quantity("ao_peak_reynolds", "1",
             "maximum vena-contracta Reynolds number over the forward flow (valve models with "
             "the nozzle law only, else NaN)"),
    Quantity("ao_open_area_cm2", "cm2",
             "maximum aortic opening area A_base A_r over the beat (the geometric opening, "
             "which the paper treats as the vena contracta)"),
    Quantity("ao_forward_time_s", "s", "time with forward aortic flow (Q_AO > 0) in the beat"),
    Quantity("mi_net_volume_ml", "mL", "net mitral flow integrated over the beat"),
    Quantity("po_net_volume_ml", "mL", "net pulmonary-valve flow integrated over the beat"),
    Quantity("ti_net_volume_ml", "mL", "net tricuspid flow integrated over the beat"),
    Quantity("ao_forward_volume_ml", "mL",
             "forward aortic flow max(Q_AO, 0) integrated over the beat"),
    Quantity("ao_peak_flow_ml_s", "mL/s", "maximum aortic flow over the beat (at the step ends)"),
)
SUMMARY_NAMES = _names(SUMMARIES)
SUMMARY_UNITS = {row.name: row.unit for row in SUMMARIES}

# ---------------------------------------------------------------- a recorded beat
# The columns of a recorded beat (popsim.simulate(..., waveform=True)), in its order: the time,
# the states, the right-hand-side outputs but the integrator's forward_* quadratures, per valve
# what the observers compute at each point (kernels/waveform_observables.py, in its order) and
# the hold flag of its leaflets. Angles in degrees (as the parameters give them), not the
# integrator's radians.
RADIANS, DEGREES = "rad", "deg"
OBSERVED_PER_VALVE: tuple[Quantity, ...] = (
    Quantity("k_contraction", "1", "contraction loss coefficient K_c (nozzle law only, else "
             "NaN)"),
    Quantity("k_friction", "1", "friction loss coefficient K_f (nozzle law only, else NaN)"),
    Quantity("k_expansion", "1", "sudden-expansion loss coefficient K_se (nozzle law only, "
             "else NaN)"),
    Quantity("friction_factor", "1", "friction factor f (nozzle law only, else NaN)"),
    Quantity("velocity", "m/s", "vena-contracta velocity Q / (A_base A_r) (NaN where A_r is 0)"),
)
WAVEFORM: tuple[Quantity, ...] = (
    Quantity("time_s", "s", "time in the beat"),
    *(Quantity(row.name, DEGREES, row.meaning) if row.unit == RADIANS else row
      for row in STATES),
    *(row for row in RHS_OUTPUTS if not row.name.startswith("forward_")),
    *(Quantity(f"{row.name}_{v}", row.unit, f"{row.meaning}, {VALVE_TITLES[v]} valve")
      for v in VALVES for row in OBSERVED_PER_VALVE),
    *(Quantity(f"held_{v}", "1 open, -1 closed, 0 free", "leaflets held at a stop, "
               f"{VALVE_TITLES[v]} valve") for v in VALVES),
)
WAVEFORM_NAMES = _names(WAVEFORM)
WAVEFORM_UNITS = {row.name: row.unit for row in WAVEFORM}

# ---------------------------------------------------------------- counters
COUNTERS: tuple[Quantity, ...] = (
    Quantity("steps", "1", "accepted integration steps over all beats run (event landings "
             "included)"),
    Quantity("rejected_steps", "1", "steps rejected by the error control over all beats run"),
    Quantity("rhs_evaluations", "1", "right-hand-side evaluations over all beats run"),
    Quantity("events", "1", "leaflet landings on and releases from the stops over all beats run"),
)
COUNTER_NAMES = _names(COUNTERS)
COUNTER_DEFINITIONS = {row.name: row.meaning for row in COUNTERS}


# ---------------------------------------------------------------- member statuses
@dataclass(frozen=True)
class Status:
    name: str       # the kernel's code is STATUS_ + NAME
    outcome: str    # the row's status column: ok, not_converged or failed
    reason: str     # the row's status_detail column


STATUSES: tuple[Status, ...] = (
    Status("ok", "ok", ""),
    Status("not_converged", "not_converged",
           "beat-to-beat change above tolerance after the maximum number of beats"),
    Status("step_underflow", "failed", "step size underflow"),
    Status("too_many_steps", "failed", "too many steps in one beat"),
    Status("nonfinite", "failed", "non-finite state"),
    Status("negative_volume", "failed",
           "negative chamber volume (a state no circulation can be in)"),
)
