"""Index layout shared by every kernel, derived from the tables of the base layer.

Kernels address a member's numbers by integer constants that Numba folds into the compiled
code. Each is derived here from one table row, never declared twice:

- parameter ``name`` of popsim.model.parameters.PARAMETER_TABLE is row ``NAME`` of ``params``
  (e.g. ``L.CQ_AO``);
- state ``name`` of popsim.model.tables.STATES is slot ``NAME`` (``L.V_LV``);
- right-hand-side output ``name`` of popsim.model.tables.RHS_OUTPUTS is column ``AUX_NAME``;
- summary ``name`` of popsim.model.tables.SUMMARIES is slot ``S_NAME`` (``L.S_STROKE_VOLUME_ML``);
- counter ``name`` of popsim.model.tables.COUNTERS is slot ``C_NAME``;
- status ``name`` of popsim.model.tables.STATUSES is code ``STATUS_NAME``;
- valve model ``name`` of popsim.model.valve_models.VALVE_MODEL_TABLE is code ``NAME`` (``L.M3``),
  and ``HAS_LEAFLETS[code]``, ``NOZZLE_LAW[code]``, ``GEOMETRIC_LEAFLET_GAIN[code]`` are what
  it can do.

Per-valve quantities come in blocks of four in valve order AO, MI, PO, TI, so that
``CQ_AO + valve`` addresses valve ``valve``. The per-member constants and the per-valve cache
are the kernels' own workspace and are declared here.
"""

from popsim.model.parameters import PARAMETER_TABLE
from popsim.model.tables import (COUNTERS, QUADRATURES, RHS_OUTPUTS, STATES, STATUSES, SUMMARIES,
                           VALVES, CIRCULATION_STATES)
from popsim.model.valve_models import VALVE_MODEL_TABLE


def _indices(prefix: str, rows) -> dict[str, int]:
    return {prefix + row.name.upper(): i for i, row in enumerate(rows)}


DERIVED: dict[str, int] = {
    **_indices("", PARAMETER_TABLE),
    **_indices("", STATES),
    **_indices("AUX_", RHS_OUTPUTS),
    **_indices("S_", SUMMARIES),
    **_indices("C_", COUNTERS),
    **_indices("STATUS_", STATUSES),
    **_indices("", VALVE_MODEL_TABLE),
    **{valve.upper(): i for i, valve in enumerate(VALVES)},  # AO, MI, PO, TI
}
globals().update(DERIVED)

N_VALVES = len(VALVES)
VALVE_NAMES = VALVES
N_PARAMS = len(PARAMETER_TABLE)
N_STATES = len(STATES)
N_CIRCULATION_STATES = len(CIRCULATION_STATES)  # the states before the leaflet angles
STATE_NAMES = tuple(row.name for row in STATES)
N_AUX = len(RHS_OUTPUTS)
N_QUADRATURES = QUADRATURES
N_SUMMARIES = len(SUMMARIES)
N_COUNTERS = len(COUNTERS)
STATUS_REASONS = tuple(row.reason for row in STATUSES)
# The first valve of each per-valve block of right-hand-side outputs.
AUX_Q, AUX_DP, AUX_AR, AUX_RE, AUX_KT = (DERIVED[f"AUX_{x}_AO"] for x in ("Q", "DP", "AR", "RE",
                                                                         "KT"))

# Capabilities of each valve model, indexed by its code.
HAS_LEAFLETS = tuple(model.has_leaflets for model in VALVE_MODEL_TABLE)
NOZZLE_LAW = tuple(model.flow_law == "nozzle" for model in VALVE_MODEL_TABLE)
GEOMETRIC_LEAFLET_GAIN = tuple(model.leaflet_gain == "geometry" for model in VALVE_MODEL_TABLE)

# ---------------------------------------------------------------- per-member constants
# Computed once per member (kernels/constants.py) from the parameters and the valve model.
(
    AREA_BASE_AO, AREA_BASE_MI, AREA_BASE_PO, AREA_BASE_TI,      # m^2
    DIAM_BASE_AO, DIAM_BASE_MI, DIAM_BASE_PO, DIAM_BASE_TI,      # m
    CUSP_HEIGHT_AO, CUSP_HEIGHT_MI, CUSP_HEIGHT_PO, CUSP_HEIGHT_TI,  # m
    SINUS_DIAM_AO, SINUS_DIAM_MI, SINUS_DIAM_PO, SINUS_DIAM_TI,  # m (0 for AV valves)
    LEAFLET_GAIN_AO, LEAFLET_GAIN_MI, LEAFLET_GAIN_PO, LEAFLET_GAIN_TI,  # rad/(s^2 mmHg)
    STOP_OPEN_AO, STOP_OPEN_MI, STOP_OPEN_PO, STOP_OPEN_TI,      # rad
    STOP_CLOSED_AO, STOP_CLOSED_MI, STOP_CLOSED_PO, STOP_CLOSED_TI,  # rad
    AREA_RATIO_NORM,    # 1 / (1 - cos theta_reference)^2
    REYNOLDS_TARGET_COEFF,  # 2 rho / mu^2 * Pa-per-mmHg: K_t Re^2 = coeff * |dP| * d_vc^2
    FLOW_PER_REYNOLDS,  # mu pi / (4 rho) * 1e6: Q [mL/s] = coeff * Re * d_vc [m]
    REYNOLDS_PER_VELOCITY,  # rho / mu: Re = coeff * v * d_vc
    T1, T2, TA,          # s, activation times scaled with the period
) = range(35)
N_CONSTANTS = 35

# ---------------------------------------------------------------- per-valve cache
# Geometry of the current leaflet angle and the Colebrook warm start, per valve.
(
    CACHE_THETA, CACHE_AREA_RATIO, CACHE_D_VC, CACHE_K_GEOMETRIC, CACHE_FRICTION_LENGTH,
    CACHE_X, CACHE_LOG_Q, CACHE_K_CONTRACTION, CACHE_K_EXPANSION,
) = range(9)
N_CACHE = 9

# Leaflet hold flags.
FREE, HELD_OPEN, HELD_CLOSED = 0, 1, -1
