"""Members' start states near their limit cycle: the paper's start, the nominal patient's
limit cycle conformed to each member, or the fitted start (a ridge regression of pilots' cycle
states on their parameters)."""

from __future__ import annotations

import warnings

import numpy as np

from popsim.cohorts.grades import band_midpoint
from popsim.errors import PopsimWarning
from popsim.kernels import layout
from popsim.model.cases import base_area_cm2, set_case_opening, set_opening_ratio
from popsim.model.matrix import parameter_matrix
from popsim.model.parameters import PARAMETER_INDEX
from popsim.progress import Progress
from popsim.solver import compile_kernels, paper_starts, run_cohort, run_member_with_waveform
from popsim.virtual_cohort.request import NOMINAL_BEATS, CohortRequest
from popsim.virtual_cohort.sampling import Members, sample_members

PILOTS_PER_GROUP = 256     # members of a group whose limit cycles the fitted start learns from
MIN_PILOTS = 16            # below this (groups under 4 x 16 members) the fitted start falls back
QUADRATIC_MIN_PILOTS = 128  # from this many pilots on the fit is quadratic, below it linear
PILOT_RIDGE = 1.0          # ridge penalty on the standardised features
COMPLIANCES = (("p_as", layout.C_AS), ("p_sat", layout.C_SAT), ("p_svn", layout.C_SVN),
               ("p_ps", layout.C_PS), ("p_pat", layout.C_PAT), ("p_pvn", layout.C_PVN))


def circulating_volume(states: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Blood volume of states[member, state] [mL]: chambers plus C P of every compliance."""
    volume = states[:, layout.V_LA] + states[:, layout.V_LV] + states[:, layout.V_RA] \
        + states[:, layout.V_RV]
    for state_name, c_index in COMPLIANCES:
        volume = volume + params[c_index] * states[:, layout.STATE_NAMES.index(state_name)]
    return volume


def start_volume(params: np.ndarray) -> np.ndarray:
    """The volume the paper's start gives each member (its definition of circulating volume)."""
    chambers = sum(params[PARAMETER_INDEX[n]] for n in
                   ("v_la_start", "v_lv_start", "v_ra_start", "v_rv_start"))
    return chambers + params[PARAMETER_INDEX["p_start"]] * sum(
        params[c] for _, c in COMPLIANCES)


class NominalFailed(RuntimeError):
    """The nominal patient of a group, whose limit cycle starts its members, did not run."""


def nominal_limit_cycle(request: CohortRequest, group: str) -> np.ndarray:
    """State at a beat start on the limit cycle of the paper's patient with this group's
    opening (the grade's mid-band area), run NOMINAL_BEATS beats."""
    vector = parameter_matrix(1, sets=request.sets)[:, 0]
    if group.startswith("case "):
        set_case_opening(vector, int(group.split()[1]))
    else:
        mid = float(group.split()[1]) if group.startswith("area ") else band_midpoint(group)
        a_base = base_area_cm2(vector[PARAMETER_INDEX["d_base_ao"]])
        set_opening_ratio(vector, 1.0 if mid is None else min(mid / a_base, 1.0))
    out = run_member_with_waveform(vector, request.valve_code, request.settings, NOMINAL_BEATS)
    if out["status"][0] != layout.STATUS_OK:
        raise NominalFailed(f"the nominal patient of {group} did not run "
                            f"({layout.STATUS_REASONS[out['status'][0]]})")
    return out["wave"][-1, 1:1 + layout.N_STATES].copy()


def rescaled_starts(nominal: np.ndarray, params: np.ndarray) -> np.ndarray:
    """The nominal limit-cycle state for every member, conformed to it (conform_starts)."""
    return conform_starts(np.tile(nominal, (params.shape[1], 1)), params)


def conform_starts(states: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Start states made valid for their members: volumes, pressures and flows scaled so that
    each member's circulating volume is the one its definition gives (start_volume, the
    invariant that decides which limit cycle a closed loop reaches); leaflet angles clipped to
    the member's stops."""
    states = np.array(states, dtype=np.float64)
    scale = start_volume(params) / circulating_volume(states, params)
    states[:, :layout.N_CIRCULATION_STATES] *= scale[:, None]
    for v in range(layout.N_VALVES):
        theta = layout.THETA_AO + 2 * v
        low = np.radians(params[layout.THETA_MIN_AO + v])
        high = np.radians(params[layout.THETA_MAX_AO + v])
        states[:, theta] = np.clip(states[:, theta], low, high)
    return states


def pilot_count(n: int) -> int:
    """Pilots for a group of n members: PILOTS_PER_GROUP, at most a quarter of the group (the
    pilots cost about as many beats as they save a quarter of the group)."""
    return min(PILOTS_PER_GROUP, n // 4)


def start_features(params: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The fit's features, [member, feature]: each varying parameter, by its log where it is
    positive for every member (sizes, resistances, elastances act multiplicatively)."""
    values = params[rows].T
    positive = (values > 0).all(axis=0)
    values[:, positive] = np.log(values[:, positive])
    return values


def design_matrix(z: np.ndarray, quadratic: bool) -> np.ndarray:
    """Columns 1, z_i and, if quadratic, every z_i z_j with i <= j, for standardised features
    z[member, feature]. Quadratic terms matter with enough pilots and overfit with few
    (QUADRATIC_MIN_PILOTS; docs/performance.md)."""
    columns = [np.ones(z.shape[0]), *z.T]
    if quadratic:
        for i in range(z.shape[1]):
            for j in range(i, z.shape[1]):
                columns.append(z[:, i] * z[:, j])
    return np.column_stack(columns)


def cycle_state_fit(params: np.ndarray, learn, learn_states: np.ndarray,
                    quadratic: bool) -> np.ndarray:
    """Every member's cycle state [member, state] predicted by a ridge regression of
    learn_states (the states of the members params[:, learn]) on the standardised features of
    the parameters that vary in the group (start_features, design_matrix; the intercept is
    not shrunk). Not conformed to the members (conform_starts)."""
    varying = np.flatnonzero(params.std(axis=1) > 1e-12 * np.abs(params).mean(axis=1))
    features = start_features(params, varying)
    mean = features[learn].mean(axis=0)
    sd = features[learn].std(axis=0)
    sd[sd == 0] = 1.0
    design = design_matrix((features - mean) / sd, quadratic)
    fit_rows = design[learn]
    penalty = PILOT_RIDGE * np.eye(design.shape[1])
    penalty[0, 0] = 0.0
    coefficients = np.linalg.solve(fit_rows.T @ fit_rows + penalty, fit_rows.T @ learn_states)
    return design @ coefficients


def fitted_starts(request: CohortRequest, params: np.ndarray,
                  nominal_starts: np.ndarray) -> np.ndarray:
    """Starts predicted from the group's own pilots: the first pilot_count(n) members run from
    the nominal start to the cohort's steady tolerance; a ridge regression of their end
    states on the log of the parameters that vary in the group (quadratic from
    QUADRATIC_MIN_PILOTS pilots on, cycle_state_fit) predicts every member's limit-cycle state,
    conformed to it (conform_starts).

    Why: a member converges at the rate of the beat map's slowest modes (a pair of modulus
    0.57 per beat on the severe nominal patient), so beats needed grow with the log of the
    start's distance, and the fit starts each member much nearer its cycle than the nominal
    patient's state does. How near, and why the pilots run to the cohort's own tolerance and
    number 256: docs/performance.md. The pilots' rows are not reused: every member, pilot or
    not, runs from its fitted start, so a row does not depend on whether it was a pilot.
    Falls back to nominal_starts for groups too small to have MIN_PILOTS pilots, or where
    fewer than MIN_PILOTS pilots converged."""
    n = params.shape[1]
    k = pilot_count(n)
    if k < MIN_PILOTS:
        return nominal_starts
    pilots = run_cohort(params[:, :k], request.valve_code, request.settings, request.min_beats,
                        request.max_beats, request.steady_tol, nominal_starts[:k])
    usable = np.flatnonzero(np.isin(pilots["status"], (layout.STATUS_OK,
                                                       layout.STATUS_NOT_CONVERGED)))
    if usable.size < MIN_PILOTS:
        return nominal_starts
    predicted = conform_starts(
        cycle_state_fit(params, usable, pilots["ends"][usable],
                        quadratic=usable.size >= QUADRATIC_MIN_PILOTS), params)
    bad = ~np.isfinite(predicted).all(axis=1)
    predicted[bad] = nominal_starts[bad]
    return predicted


def group_starts(request: CohortRequest, group: str, params: np.ndarray) -> np.ndarray:
    """Start states [member, state] of one group's members by request.start: NaN rows (the
    paper's start), the nominal limit cycle rescaled to each member, or the fitted start.
    Where the group's nominal patient does not run, its members start from the paper's start
    (with a warning), so that each member's own run decides its status."""
    paper = paper_starts(params.shape[1])
    if request.start == "paper":
        return paper
    try:
        nominal = nominal_limit_cycle(request, group)
    except NominalFailed as failure:
        warnings.warn(f"{failure}; its members start from the paper's start instead",
                      PopsimWarning, stacklevel=2)
        return paper
    starts = rescaled_starts(nominal, params)
    if request.start == "fitted":
        starts = fitted_starts(request, params, starts)
    return starts


def start_members(request: CohortRequest, members: Members,
                  progress: Progress | None = None) -> Members:
    """Every group's start states (group_starts), in place; returns ``members``."""
    progress = progress or Progress(request.size, quiet=True)
    compile_kernels(request.settings, progress.note)
    with progress.stage(start_description(request), len(request.groups), "groups") as advance:
        for g, name in enumerate(request.groups):
            columns = slice(g * request.n, (g + 1) * request.n)
            members.starts[columns] = group_starts(request, name, members.params[:, columns])
            advance(1)
    return members


def start_description(request: CohortRequest) -> str:
    """What the start stage does, for its progress line."""
    if request.start == "paper":
        return "starts (the paper's)"
    pilots = pilot_count(request.n)
    if request.start == "fitted" and pilots >= MIN_PILOTS:
        return f"starts (nominal limit cycle, then {pilots} pilots per group)"
    return "starts (nominal limit cycle per group)"


def build_members(request: CohortRequest) -> Members:
    """The members of ``request``, sampled and started (sample_members, start_members)."""
    return start_members(request, sample_members(request))
