"""A virtual cohort's request (CohortRequest): what decides its rows, validated before any
work, with the checks that do not depend on the members (memory, chunks)."""

from __future__ import annotations

import hashlib
import os
from dataclasses import asdict, dataclass, field

import numpy as np

from popsim.cohorts.grades import GRADE_SOURCE, GRADES, check_grade
from popsim.cohorts.spec import CohortSpec, load_spec
from popsim._version import __version__
from popsim.io.files import PIECES_LIMIT
from popsim.solver import BEATS_LIMIT, SolverSettings
from popsim.errors import InputError
from popsim.model.cases import OPENING_PARAMETERS, check_case, check_opening_area
from popsim.model.valve_models import valve_model_code
from popsim.model.parameters import PARAMETERS, unknown_parameter
from popsim.model.defaults import (
    CHUNK_SIZE, COHORT_ATOL, COHORT_RTOL, COHORT_SIZE, CUDA_CHUNK_SIZE, DEFAULT_GRADE,
    DEFAULT_START, DEFAULT_VALVE,
    MAX_BEATS, MIN_BEATS, START_STRATEGIES, STEADY_TOL,
)

AREAS_LIMIT = 10_000  # opening areas of one sweep
# Memory a member holds at the peak of a cohort's run (parameters, start, identity, body size,
# the fitted start's design matrix), with a quarter to spare: benchmarks/results/member_memory.md.
MEMBER_BYTES = 6144
NOMINAL_BEATS = 40   # beats for the nominal patient's limit cycle (the start of every member)


def cohort_settings(device: str = "cpu") -> SolverSettings:
    """A cohort's solver settings: Tsit5 at COHORT_RTOL and COHORT_ATOL, on ``device``."""
    return SolverSettings(rtol=COHORT_RTOL, atol=COHORT_ATOL, device=device)


@dataclass(frozen=True)
class CohortRequest:
    n: int = COHORT_SIZE
    grade: str | None = DEFAULT_GRADE
    case: int | None = None
    valve: str = DEFAULT_VALVE
    seed: int = 0
    spec: CohortSpec = field(default_factory=load_spec)
    sets: dict[str, float] = field(default_factory=dict)
    settings: SolverSettings = field(default_factory=lambda: cohort_settings())
    steady_tol: float = STEADY_TOL
    min_beats: int = MIN_BEATS
    max_beats: int = MAX_BEATS
    start: str = DEFAULT_START
    chunk_size: int | None = None  # None: CHUNK_SIZE on the CPU, CUDA_CHUNK_SIZE on a GPU
    areas: tuple[float, ...] | None = None  # a sweep: the same members at each opening area

    def __post_init__(self):
        for name in ("n", "seed", "chunk_size", "min_beats", "max_beats"):
            value = getattr(self, name)
            if isinstance(value, np.integer):  # numpy's integers are integers (JSON needs int)
                object.__setattr__(self, name, int(value))
        if not is_integer(self.n) or self.n < 1:
            raise InputError("n", "an integer >= 1", self.n)
        self._check_groups()
        valve_model_code(self.valve)
        if not is_integer(self.seed) or not 0 <= self.seed < 2**63:
            raise InputError("seed", "an integer in [0, 2^63)", self.seed)
        self._check_sets()
        self._check_solver()
        if self.chunk_size is None:
            object.__setattr__(self, "chunk_size", default_chunk_size(self.settings.device))
        self._check_size()

    def _check_groups(self) -> None:
        """One of a grade, a paper case or a sweep's distinct areas."""
        if self.areas is None:
            if (self.grade is None) == (self.case is None):
                raise InputError("grade", "given, or case instead, not both")
            if self.grade is not None:
                check_grade(self.grade)
            else:
                check_case(self.case)
            return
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
            raise InputError("areas", "given without grade or case")

    def _check_sets(self) -> None:
        """Parameters fixed for every member: known, not the opening, in their ranges."""
        for name, value in self.sets.items():
            if name not in PARAMETERS:
                raise unknown_parameter(name)
            if name in OPENING_PARAMETERS:
                raise InputError("sets", "a parameter other than " + " and ".join(
                    OPENING_PARAMETERS) + ": the aortic opening comes from the grade, the case "
                    "or the sweep's areas", name)
            PARAMETERS[name].check(float(value))

    def _check_solver(self) -> None:
        if not (0 < self.steady_tol < 1):
            raise InputError("steady_tol", "in (0, 1)", self.steady_tol)
        if not (is_integer(self.max_beats) and 2 <= self.min_beats <= self.max_beats
                <= BEATS_LIMIT):
            raise InputError("max_beats", f"an integer in [{self.min_beats}, {BEATS_LIMIT}]",
                             self.max_beats)
        if self.start not in START_STRATEGIES:
            raise InputError("start", "one of " + ", ".join(START_STRATEGIES), self.start)

    def _check_size(self) -> None:
        """Chunks of at least one member, fewer than PIECES_LIMIT of them, members that fit
        in memory."""
        if not is_integer(self.chunk_size) or self.chunk_size < 1:
            raise InputError("chunk_size", "an integer >= 1", self.chunk_size)
        check_memory(self.size, "n" if self.areas is None else "areas")
        if -(-self.size // self.chunk_size) >= PIECES_LIMIT:
            raise InputError("chunk_size", f"at least {-(-self.size // (PIECES_LIMIT - 1))} "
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
            # a sweep's grade column holds the grade of each area (not 'area A' labels):
            # chunks of a sweep interrupted before that are not resumed into its rows
            **({} if self.areas is None else {"sweep_grade": "grade_of_area"}),
        }


def area_label(area: float) -> str:
    """A sweep group's name, 'area A', with A exact (the shortest text that reads back as A)."""
    return f"area {area:g}" if float(f"{area:g}") == area else f"area {area!r}"


def is_integer(value) -> bool:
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


def default_chunk_size(device: str) -> int:
    """Members per saved chunk: small on the CPU (a chunk is a few seconds of work there),
    large on a GPU (which needs its resident slots full to pay)."""
    return CUDA_CHUNK_SIZE if device == "cuda" else CHUNK_SIZE


def describe(request: CohortRequest) -> dict:
    """The request as text for the output's metadata."""
    return {
        "fingerprint": request.fingerprint(),
        "grades": {g: GRADES[g] for g in request.groups if g in GRADES},
        "grade_source": GRADE_SOURCE,
        "nominal_beats": NOMINAL_BEATS,
    }
