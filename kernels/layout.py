"""Index layout shared by every kernel: parameter rows, state slots, derived constants.

Kernels address a member's numbers by these integer constants (Numba folds module-level
ints into the compiled code). The order of the parameter rows is the order of
``popsim.parameters.PARAMETER_TABLE``; a test checks that the two agree name by name.
Per-valve quantities come in blocks of four in valve order AO, MI, PO, TI, so that
``CQ_AO + valve`` addresses valve ``valve``.
"""

# Valves, in the order of every per-valve block.
AO, MI, PO, TI = range(4)
N_VALVES = 4
VALVE_NAMES = ("ao", "mi", "po", "ti")

# Valve models.
M1, M2, M3 = 1, 2, 3

# ---------------------------------------------------------------- parameters
(
    HEART_PERIOD, T1_FRACTION, T2_FRACTION, TA_FRACTION, ATRIAL_DELAY,
    LV_ES, LV_ED, LV_V0, LV_P0,
    RV_ES, RV_ED, RV_V0, RV_P0,
    LA_EMAX, LA_EMIN, LA_V0, LA_P0,
    RA_EMAX, RA_EMIN, RA_V0, RA_P0,
    R_AS, L_AS, C_AS, R_SAT, L_SAT, C_SAT, R_SAR, R_SCP, R_SVN, C_SVN,
    R_PS, L_PS, C_PS, R_PAT, L_PAT, C_PAT, R_PAR, R_PCP, R_PVN, C_PVN,
    CQ_AO, CQ_MI, CQ_PO, CQ_TI,
    KP_AO, KP_MI, KP_PO, KP_TI,
    AR_MAX_AO, AR_MAX_MI, AR_MAX_PO, AR_MAX_TI,
    D_BASE_AO, D_BASE_MI, D_BASE_PO, D_BASE_TI,
    H_CUSP_AO, H_CUSP_MI, H_CUSP_PO, H_CUSP_TI,
    T_CUSP_AO, T_CUSP_MI, T_CUSP_PO, T_CUSP_TI,
    THETA_MAX_AO, THETA_MAX_MI, THETA_MAX_PO, THETA_MAX_TI,
    THETA_MIN_AO, THETA_MIN_MI, THETA_MIN_PO, THETA_MIN_TI,
    D_SINUS_AO, D_SINUS_PO, THETA_REFERENCE,
    BLOOD_VISCOSITY, BLOOD_DENSITY, CUSP_DENSITY,
    V_LA_START, V_LV_START, V_RA_START, V_RV_START, P_START,
) = range(84)
N_PARAMS = 84

# ---------------------------------------------------------------- state
(
    V_LA, V_LV, V_RA, V_RV,
    P_AS, Q_AS, P_SAT, Q_SAT, P_SVN,
    P_PS, Q_PS, P_PAT, Q_PAT, P_PVN,
    THETA_AO, OMEGA_AO, THETA_MI, OMEGA_MI, THETA_PO, OMEGA_PO, THETA_TI, OMEGA_TI,
) = range(22)
N_STATES = 22
N_CIRCULATION_STATES = 14  # the states before the leaflet angles
STATE_NAMES = (
    "v_la", "v_lv", "v_ra", "v_rv",
    "p_as", "q_as", "p_sat", "q_sat", "p_svn",
    "p_ps", "q_ps", "p_pat", "q_pat", "p_pvn",
    "theta_ao", "omega_ao", "theta_mi", "omega_mi",
    "theta_po", "omega_po", "theta_ti", "omega_ti",
)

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

# ---------------------------------------------------------------- right-hand-side outputs
# Algebraic quantities the right-hand side computes on the way. The first N_QUADRATURES are
# integrated over each accepted step with the method's weights (kernels/stepper.py): the four
# valve flows, max(dP_AO, 0), the aortic gradient while the flow is forward (in every valve
# model Q_AO > 0 exactly when dP_AO > 0), max(Q_AO, 0), the forward flow, and the square of
# the forward jet velocity [m^2/s^2] (0 without forward flow; the Doppler mean gradient). All are
# continuous in time; the indicator of forward flow is not, and is integrated from the step
# ends instead (kernels/summary.py).
(
    AUX_Q_AO, AUX_Q_MI, AUX_Q_PO, AUX_Q_TI,
    AUX_FORWARD_DP_AO, AUX_FORWARD_Q_AO, AUX_FORWARD_V2_AO,
    AUX_DP_AO, AUX_DP_MI, AUX_DP_PO, AUX_DP_TI,
    AUX_AR_AO, AUX_AR_MI, AUX_AR_PO, AUX_AR_TI,
    AUX_RE_AO, AUX_RE_MI, AUX_RE_PO, AUX_RE_TI,
    AUX_KT_AO, AUX_KT_MI, AUX_KT_PO, AUX_KT_TI,
    AUX_P_LA, AUX_P_LV, AUX_P_RA, AUX_P_RV,
) = range(27)
N_AUX = 27
N_QUADRATURES = 7
AUX_Q, AUX_DP, AUX_AR, AUX_RE, AUX_KT = AUX_Q_AO, AUX_DP_AO, AUX_AR_AO, AUX_RE_AO, AUX_KT_AO

# Leaflet hold flags.
FREE, HELD_OPEN, HELD_CLOSED = 0, 1, -1

# Member status codes.
(STATUS_OK, STATUS_NOT_CONVERGED, STATUS_STEP_UNDERFLOW, STATUS_TOO_MANY_STEPS,
 STATUS_NONFINITE, STATUS_NEGATIVE_VOLUME) = range(6)
STATUS_REASONS = (
    "",
    "beat-to-beat change above tolerance after the maximum number of beats",
    "step size underflow",
    "too many steps in one beat",
    "non-finite state",
    "negative chamber volume (a state no circulation can be in)",
)
