"""Virtual cohorts: the request (CohortRequest), its members sampled from the cohort
definition (sample_members), their starts near the limit cycle, and the chunks they run in to
a periodic steady state (run_chunks); the parameter matrix itself is assembled by
popsim.model.matrix. popsim.virtual_cohort.rows builds the rows, popsim.io.chunks keeps the
finished chunks and popsim.virtual_cohort.run writes the file."""

from __future__ import annotations

import hashlib
import os
import warnings
from dataclasses import asdict, dataclass, field
from typing import Callable, Iterator

import numba
import numpy as np

from popsim.cohorts.grades import GRADE_SOURCE, GRADES, band_midpoint, check_grade
from popsim.cohorts.sampler import correlated_uniforms, sample, sample_body, sample_ejection_share
from popsim.cohorts.spec import CohortSpec, load_spec
from popsim.cohorts.timing import ActivationTiming, draw_spread
from popsim.kernels import layout
from popsim._version import __version__
from popsim.model.body import BODY_SIZE_NAMES
from popsim.io.files import PIECES_LIMIT
from popsim.solver import (
    BEATS_LIMIT, SolverSettings, compile_kernels, launch_cohort, run_cohort,
    run_member_with_waveform,
)
from popsim.errors import InputError, PopsimWarning
from popsim.model.cases import (
    OPENING_PARAMETERS, base_area_cm2, check_case, check_opening_area, diameter_of_area_mm,
    open_to_area,
    set_case_opening, set_opening_ratio,
)
from popsim.model.matrix import (
    INSIDE_THE_BEAT, apply_timing_law, check_members, parameter_matrix,
)
from popsim.model.valve_models import valve_model_code
from popsim.model.parameters import (
    PARAMETER_INDEX, PARAMETERS, default_vector, unknown_parameter,
)
from popsim.model.defaults import (  # noqa: F401 (the cohort's defaults, used from here)
    CHUNK_SIZE, COHORT_ATOL, COHORT_RTOL, CUDA_CHUNK_SIZE, MAX_BEATS, MIN_BEATS,
    START_STRATEGIES, STEADY_TOL,
)
from popsim.progress import Progress

AREAS_LIMIT = 10_000  # opening areas of one sweep
# Memory a member holds at the peak of a cohort's run (parameters, start, identity, body size,
# the fitted start's design matrix), with a quarter to spare: benchmarks/results/member_memory.md.
MEMBER_BYTES = 6144
NOMINAL_BEATS = 40   # beats for the nominal patient's limit cycle (the start of every member)
PILOTS_PER_GROUP = 256     # members of a group whose limit cycles the fitted start learns from
MIN_PILOTS = 16            # below this (groups under 4 x 16 members) the fitted start falls back
QUADRATIC_MIN_PILOTS = 128  # from this many pilots on the fit is quadratic, below it linear
PILOT_RIDGE = 1.0          # ridge penalty on the standardised features
COMPLIANCES = (("p_as", layout.C_AS), ("p_sat", layout.C_SAT), ("p_svn", layout.C_SVN),
               ("p_ps", layout.C_PS), ("p_pat", layout.C_PAT), ("p_pvn", layout.C_PVN))


def cohort_settings(device: str = "cpu") -> SolverSettings:
    """A cohort's solver settings: Tsit5 at COHORT_RTOL and COHORT_ATOL, on ``device``."""
    return SolverSettings(rtol=COHORT_RTOL, atol=COHORT_ATOL, device=device)


@dataclass(frozen=True)
class CohortRequest:
    n: int = 10_000
    grade: str | None = "severe"
    case: int | None = None
    valve: str = "M3"
    seed: int = 0
    spec: CohortSpec = field(default_factory=load_spec)
    sets: dict[str, float] = field(default_factory=dict)
    settings: SolverSettings = field(default_factory=lambda: cohort_settings())
    steady_tol: float = STEADY_TOL
    min_beats: int = MIN_BEATS
    max_beats: int = MAX_BEATS
    start: str = "fitted"
    chunk_size: int | None = None  # None: CHUNK_SIZE on the CPU, CUDA_CHUNK_SIZE on a GPU
    areas: tuple[float, ...] | None = None  # a sweep: the same members at each opening area

    def __post_init__(self):
        for name in ("n", "seed", "chunk_size", "min_beats", "max_beats"):
            value = getattr(self, name)
            if isinstance(value, np.integer):  # numpy's integers are integers (JSON needs int)
                object.__setattr__(self, name, int(value))
        if not _is_integer(self.n) or self.n < 1:
            raise InputError("n", "an integer >= 1", self.n)
        if self.areas is not None:
            if not 1 <= len(self.areas) <= AREAS_LIMIT:
                raise InputError("areas", f"1 to {AREAS_LIMIT} opening areas", len(self.areas))
            for area in self.areas:
                check_opening_area(area, "areas")
            labels = [area_label(a) for a in self.areas]
            if len(set(labels)) < len(labels):
                twice = next(a for a, name in zip(self.areas, labels) if labels.count(name) > 1)
                raise InputError("areas", "distinct opening areas (each is a group of its own)",
                                 f"{twice:g} given twice")
            if self.grade is not None or self.case is not None:
                raise InputError("areas", "given without --grade or --case")
        elif (self.grade is None) == (self.case is None):
            raise InputError("grade", "given, or --case instead, not both")
        elif self.grade is not None:
            check_grade(self.grade)
        else:
            check_case(self.case)
        valve_model_code(self.valve)
        if not _is_integer(self.seed) or not 0 <= self.seed < 2**63:
            raise InputError("seed", "an integer in [0, 2^63)", self.seed)
        for name, value in self.sets.items():
            if name not in PARAMETERS:
                raise unknown_parameter(name)
            if name in OPENING_PARAMETERS:
                raise InputError("set", "a parameter other than " + " and ".join(
                    OPENING_PARAMETERS) + ": the aortic opening comes from --grade, --case "
                    "or the sweep's --areas", name)
            PARAMETERS[name].check(float(value))
        if not (0 < self.steady_tol < 1):
            raise InputError("steady-tol", "in (0, 1)", self.steady_tol)
        if not (_is_integer(self.max_beats) and 2 <= self.min_beats <= self.max_beats
                <= BEATS_LIMIT):
            raise InputError("max-beats", f"an integer in [{self.min_beats}, {BEATS_LIMIT}]",
                             self.max_beats)
        if self.start not in START_STRATEGIES:
            raise InputError("start", "one of " + ", ".join(START_STRATEGIES), self.start)
        if self.chunk_size is None:
            object.__setattr__(self, "chunk_size", default_chunk_size(self.settings.device))
        if not _is_integer(self.chunk_size) or self.chunk_size < 1:
            raise InputError("chunk-size", "an integer >= 1", self.chunk_size)
        check_memory(self.size, "n" if self.areas is None else "areas")
        if -(-self.size // self.chunk_size) >= PIECES_LIMIT:
            raise InputError("chunk-size", f"at least {-(-self.size // (PIECES_LIMIT - 1))} "
                             f"for {self.size} members (fewer than {PIECES_LIMIT:,} chunks)",
                             self.chunk_size)

    @property
    def valve_code(self) -> int:
        return valve_model_code(self.valve)

    @property
    def groups(self) -> list[str]:
        """Grade names, the paper case as 'case N', or the sweep's areas as 'area A'."""
        if self.areas is not None:
            return [area_label(a) for a in self.areas]
        return check_grade(self.grade) if self.grade is not None else [f"case {self.case}"]

    @property
    def size(self) -> int:
        return self.n * len(self.groups)

    def fingerprint(self) -> dict:
        """Everything that decides the rows: a resumed run must match it."""
        return {
            "popsim_version": __version__, "n": self.n, "grade": self.grade, "case": self.case,
            "valve": self.valve.upper(), "seed": self.seed,
            "definition_sha256": hashlib.sha256(self.spec.text.encode()).hexdigest(),
            "sets": dict(sorted(self.sets.items())), "settings": asdict(self.settings),
            "steady_tol": self.steady_tol, "min_beats": self.min_beats,
            "max_beats": self.max_beats, "start": self.start, "chunk_size": self.chunk_size,
            "areas": None if self.areas is None else list(self.areas),
        }


def area_label(area: float) -> str:
    """A sweep group's name, 'area A', with A exact (the shortest text that reads back as A)."""
    return f"area {area:g}" if float(f"{area:g}") == area else f"area {area!r}"


def _is_integer(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def available_memory() -> int:
    """Bytes this machine can give a new allocation (MemAvailable on Linux, else physical)."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 2**62


def check_memory(members: int, field: str) -> None:
    """Refuse a cohort whose members do not fit in the memory available now."""
    limit = available_memory() // MEMBER_BYTES
    if members > limit:
        raise InputError(field, f"a cohort of at most about {limit:,} members on this machine "
                         f"({available_memory() / 2**30:.1f} GiB free; split it by --seed, or "
                         "run past one machine with --scheduler dask)", f"{members:,} members")


@dataclass
class Members:
    """The sampled cohort, struct of arrays: params[parameter, member]."""
    params: np.ndarray
    starts: np.ndarray            # [member, state]
    group: np.ndarray             # grade name or "case N" per member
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
                         f"{at}; --set t1_fraction and t2_fraction as well to fix the "
                         "timing by hand", float(period[worst]))
    raise InputError("timing", "a law that puts the contraction inside the beat "
                     f"{INSIDE_THE_BEAT} for every member; {at}")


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
    paper = np.full((params.shape[1], layout.N_STATES), np.nan)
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
    return Members(params, np.full((total, layout.N_STATES), np.nan), group.astype(str), male,
                   np.arange(total, dtype=np.int64), body, shares)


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


def default_chunk_size(device: str) -> int:
    """Members per saved chunk: small on the CPU (a chunk is a few seconds of work there),
    large on a GPU (which needs its resident slots full to pay)."""
    return CUDA_CHUNK_SIZE if device == "cuda" else CHUNK_SIZE


def run_chunk(request: CohortRequest, members: Members, lo: int, hi: int,
              on_batch: Callable[[int], None] | None = None) -> dict:
    """Integrate members lo..hi-1 to their steady state. With ``on_batch`` (a progress
    report) the chunk runs in batches of progress_batch() members on the CPU, each reported as
    it ends, and in one call on a GPU; every member's row is the same either way (members are
    independent)."""
    if on_batch is not None and request.settings.device == "cuda":
        result = run_chunk(request, members, lo, hi)
        on_batch(hi - lo)
        return result
    if on_batch is None:
        return run_cohort(members.params[:, lo:hi], request.valve_code, request.settings,
                          request.min_beats, request.max_beats, request.steady_tol,
                          members.starts[lo:hi])
    parts = []
    step = progress_batch()
    for first in range(lo, hi, step):
        last = min(first + step, hi)
        parts.append(run_chunk(request, members, first, last))
        on_batch(last - first)
    return {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}



def run_chunks(request: CohortRequest, members: Members, bounds: dict[int, tuple[int, int]],
               on_batch: Callable[[int], None] | None = None) -> Iterator[tuple[int, dict]]:
    """(index, rows) of each chunk of ``bounds`` {index: (lo, hi)}, in order, as each is
    done (run_chunk). On a GPU the next chunk is launched before this one is collected, so
    its members start in the slots this one's last members free (launch_cohort)."""
    if request.settings.device != "cuda":
        for index, (lo, hi) in bounds.items():
            yield index, run_chunk(request, members, lo, hi, on_batch)
        return
    in_flight = None
    for index, (lo, hi) in bounds.items():
        launched = index, hi - lo, launch_cohort(
            members.params[:, lo:hi], request.valve_code, request.settings, request.min_beats,
            request.max_beats, request.steady_tol, members.starts[lo:hi])
        if in_flight is not None:
            yield _collected(in_flight, on_batch)
        in_flight = launched
    if in_flight is not None:
        yield _collected(in_flight, on_batch)


def _collected(launched, on_batch) -> tuple[int, dict]:
    index, size, collect = launched
    rows = collect()
    if on_batch is not None:
        on_batch(size)
    return index, rows

def progress_batch() -> int:
    """Members per kernel call when progress is shown: prange gives each thread an equal share
    of a call's members, and members take different numbers of beats, so a call needs many
    members per thread to keep them all busy (docs/performance.md, "Progress batches"). A
    cohort's chunk is one batch; a sensitivity analysis's Saltelli points come in batches of
    this size."""
    return max(CHUNK_SIZE, 64 * numba.get_num_threads())


def set_threads(threads: int | None) -> int:
    """Numba's threads for this thread's kernels (None: as they are); returns the count."""
    limit = numba.config.NUMBA_NUM_THREADS
    if threads is None:
        return numba.get_num_threads()
    if not (_is_integer(threads) and 1 <= threads <= limit):
        raise InputError("threads", f"an integer in [1, {limit}]", threads)
    numba.set_num_threads(threads)
    return threads


def describe(request: CohortRequest) -> dict:
    """The request as text for the output's metadata."""
    return {
        "fingerprint": request.fingerprint(),
        "grades": {g: GRADES[g] for g in request.groups if g in GRADES},
        "grade_source": GRADE_SOURCE,
        "nominal_beats": NOMINAL_BEATS,
    }
