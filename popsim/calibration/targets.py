"""A real population's published statistics of observables (a targets file, TOML), checked:
every number with its source and unit.

    [population]
    name = "..."                # what population
    n = 435                     # its size (the published means' standard errors)
    source = "..."              # the paper, table and where it was read
    male_fraction = 0.61        # optional: the share of men, where published
    sex = "female"              # optional: the table describes one sex (its members only)
    grades = ["severe"]         # optional: ... members of these grades only (by area band)
    screened = 1525             # optional: how many were screened for the n selected (the
                                # share n / screened is then a target among those members)

    [population.selection]      # optional: the study's inclusion criteria, on observables
    mean_gradient_mmhg = { at_most = 40.0 }              # <= (at_least: >=)
    valve_area_cm2 = { below = 1.0 }                     # <  (above: >)
    lv_ejection_fraction_percent = { at_least = 55.0 }
    peak_velocity_m_s = { at_least = 2.5, at_most = 4.0 }
    sex = "female"                                       # or a sex

    [targets.systolic_pressure_mmhg]   # an observable (popsim.calibration.observables)
    mean = 146.0
    sd = 21.0
    unit = "mmHg"               # must be the observable's unit
    source = "Table 1"

    [[correlations]]            # optional, where published
    between = ["stroke_volume_index_ml_m2", "mean_gradient_mmhg"]
    r = 0.4
    source = "..."
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import popsim.cohorts
from popsim.cohorts.grades import GRADES
from popsim.cohorts.sexes import SEXES
from popsim.cohorts.spec import shipped_name
from popsim.calibration.fields import known_keys, known_tables, number, parse_toml, read_text
from popsim.calibration.fields import text as text_field
from popsim.calibration.observables import MIN_RELATIVE_SD, observable
from popsim.errors import InputError

TARGETS_DIRECTORY = Path(popsim.cohorts.__file__).resolve().parent / "targets"
DEFAULT_TARGETS = "seas_low_gradient_severe"


@dataclass(frozen=True)
class Target:
    observable: str
    mean: float
    sd: float
    unit: str
    source: str


@dataclass(frozen=True)
class Correlation:
    between: tuple[str, str]
    r: float
    source: str


# how a criterion's bound is worded in a selection table, and what it keeps
BOUNDS = {"at_least": (operator.ge, ">="), "above": (operator.gt, ">"),
          "at_most": (operator.le, "<="), "below": (operator.lt, "<")}
MIN_SELECTED = 50  # members a selection must keep: fewer give no moments worth fitting


@dataclass(frozen=True)
class Criterion:
    """One inclusion criterion of a study: observable ``bound`` value (BOUNDS)."""
    observable: str
    bound: str
    value: float

    def keeps(self, values: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return BOUNDS[self.bound][0](values, self.value)

    @property
    def text(self) -> str:
        return f"{self.observable} {BOUNDS[self.bound][1]} {self.value:g}"


@dataclass(frozen=True)
class TargetSet:
    name: str
    source: str
    n: int
    targets: tuple[Target, ...]
    correlations: tuple[Correlation, ...] = ()
    text: str = ""
    male_fraction: float | None = None   # the share of men, where published
    sex: str | None = None               # the table describes members of one sex only
    grades: tuple[str, ...] | None = None  # ... of these grades only
    selection: tuple[Criterion, ...] = ()  # the study's inclusion criteria on observables
    screened: int | None = None           # members screened for the n selected, where given

    def target(self, name: str) -> Target:
        return next(t for t in self.targets if t.observable == name)

    @property
    def observables(self) -> list[str]:
        return [t.observable for t in self.targets]

    def without(self, names) -> "TargetSet":
        """The same population without the targets (and correlations) of ``names``."""
        return replace(self, targets=tuple(t for t in self.targets if t.observable not in names),
                       correlations=tuple(c for c in self.correlations
                                          if not set(c.between) & set(names)))

    @property
    def selection_text(self) -> str:
        return " and ".join(c.text for c in self.selection)

    @property
    def selected_share(self) -> float | None:
        """n / screened: the share of the screened members that the criteria select."""
        return None if self.screened is None else self.n / self.screened

    def applies_to(self, sex: np.ndarray, grade: np.ndarray) -> np.ndarray:
        """Which members (by their sex and grade columns) the study screened: its selection,
        where it has one, then keeps some of them (calibration.population.selected)."""
        mask = np.ones(len(sex), dtype=bool)
        if self.sex is not None:
            mask &= np.asarray(sex).astype(str) == self.sex
        if self.grades is not None:
            mask &= np.isin(np.asarray(grade).astype(str), self.grades)
        return mask


def shipped_targets() -> dict[str, Path]:
    """The targets files popsim ships: {name: path}."""
    return {path.stem: path for path in sorted(TARGETS_DIRECTORY.glob("*.toml"))}


def parse_targets(text: str) -> TargetSet:
    """A targets file's text, checked; InputError names the first bad entry."""
    data = parse_toml(text, "targets")
    known_tables(data, {"population": "[population]", "targets": "[targets.OBSERVABLE]",
                        "correlations": "[[correlations]]"})
    population = data.get("population")
    if not isinstance(population, dict):
        raise InputError("[population]", "a table with the population's name and source")
    population = dict(population)
    selection, sex_criterion = _selection(population.pop("selection", {}))
    entries = data.get("targets")
    if not isinstance(entries, dict) or not entries:
        raise InputError("[targets]", "at least one [targets.OBSERVABLE] table")
    targets = tuple(_target(name, entry) for name, entry in entries.items())
    correlations = _correlations(data.get("correlations", []), entries)
    if sex_criterion is not None:
        if population.get("sex") not in (None, sex_criterion):
            raise InputError("population.selection.sex", "the population's own sex",
                             sex_criterion)
        population["sex"] = sex_criterion
    n, male_fraction, sex, grades = _population(population)
    screened = _screened(population, n)
    if sex_criterion is not None and screened is not None:
        raise InputError("population.screened", "left out where the selection names a sex "
                         "(the members screened are then of that sex only, and the share "
                         "n / screened would be among them)", screened)
    return TargetSet(text_field(population, "name", "population"),
                     text_field(population, "source", "population"), n, targets,
                     correlations, text, male_fraction, sex, grades, selection, screened)


def _selection(table) -> tuple[tuple[Criterion, ...], str | None]:
    """A [population.selection] table: criteria on observables (each a table of BOUNDS'
    keys) and, optionally, a sex; checked."""
    where = "population.selection"
    if not isinstance(table, dict):
        raise InputError(where, "a table of criteria, e.g. mean_gradient_mmhg = "
                         "{ at_most = 40.0 }", table)
    criteria, sex = [], None
    for name, entry in table.items():
        if name == "sex":
            if entry not in SEXES:
                raise InputError(f"{where}.sex", "one of " + ", ".join(SEXES), entry)
            sex = entry
            continue
        observable(name, f"{where}.{name}")
        if not isinstance(entry, dict) or not entry:
            raise InputError(f"{where}.{name}", "a table of bounds (" + ", ".join(BOUNDS)
                             + "), e.g. { at_most = 40.0 }", entry)
        known_keys(entry, f"{where}.{name}", tuple(BOUNDS))
        for bound in entry:
            criteria.append(Criterion(name, bound, number(entry, bound, f"{where}.{name}")))
    return tuple(criteria), sex


def _screened(population: dict, n: int) -> int | None:
    screened = population.get("screened")
    if screened is None:
        return None
    if isinstance(screened, bool) or not isinstance(screened, int) or not n < screened \
            <= MAX_POPULATION:
        raise InputError("population.screened", f"the number screened, an integer in "
                         f"(n = {n}, {MAX_POPULATION:.0e}]", screened)
    return screened


def _target(name: str, entry) -> Target:
    """One [targets.OBSERVABLE] table: a known observable, in its unit, with a spread."""
    where = f"targets.{name}"
    if not isinstance(entry, dict):
        raise InputError(where, "a table with mean, sd, unit and source")
    known = observable(name, where)
    known_keys(entry, where, ("mean", "sd", "unit", "source"))
    unit = text_field(entry, "unit", where)
    if unit != known.unit:
        raise InputError(f"{where}.unit", f"{known.unit!r} (the observable's unit)", unit)
    mean, sd = number(entry, "mean", where), number(entry, "sd", where, positive=True)
    if sd < MIN_RELATIVE_SD * abs(mean):
        raise InputError(f"{where}.sd", f"at least {MIN_RELATIVE_SD:g} of the mean's "
                         "magnitude (a population's spread)", sd)
    return Target(name, mean, sd, unit, text_field(entry, "source", where))


def _correlations(entries, targets: dict) -> tuple[Correlation, ...]:
    """The [[correlations]] tables: each between two different observables with targets."""
    if not isinstance(entries, list):
        raise InputError("correlations", "an array of tables [[correlations]]", entries)
    correlations = []
    for i, entry in enumerate(entries):
        where = f"correlations[{i}]"
        between = entry.get("between") if isinstance(entry, dict) else None
        if isinstance(entry, dict):
            known_keys(entry, where, ("between", "r", "source"))
        if not (isinstance(between, list) and len(between) == 2 and
                all(isinstance(b, str) and b in targets for b in between)
                and between[0] != between[1]):
            raise InputError(f"{where}.between", "two different observables with targets",
                             between)
        r = number(entry, "r", where)
        if not -1 < r < 1:
            raise InputError(f"{where}.r", "in (-1, 1)", r)
        correlations.append(Correlation(tuple(between), r, text_field(entry, "source", where)))
    return tuple(correlations)


def _population(population: dict):
    """(n, male_fraction, sex, grades) of the [population] table, checked."""
    n = population.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= MAX_POPULATION:
        raise InputError("population.n", f"the population's size, an integer in [2, "
                         f"{MAX_POPULATION:.0e}]", n)
    for key in population:
        if key not in POPULATION_KEYS:
            raise InputError(f"population.{key}", "one of " + ", ".join(POPULATION_KEYS), key)
    male_fraction = None
    if "male_fraction" in population:
        male_fraction = number(population, "male_fraction", "population")
        if not 0.0 < male_fraction < 1.0:
            raise InputError("population.male_fraction", "a share in (0, 1)", male_fraction)
    sex = population.get("sex")
    if sex is not None and sex not in SEXES:
        raise InputError("population.sex", "one of " + ", ".join(SEXES), sex)
    if sex is not None and male_fraction is not None:
        raise InputError("population.male_fraction", "left out where the table is of one sex")
    grades = population.get("grades")
    if grades is not None:
        if not (isinstance(grades, list) and grades and all(g in GRADES for g in grades)):
            raise InputError("population.grades", "a list of grades (" + ", ".join(GRADES)
                             + ")", grades)
        grades = tuple(grades)
    return n, male_fraction, sex, grades


POPULATION_KEYS = ("name", "n", "source", "male_fraction", "sex", "grades", "screened")
MAX_POPULATION = 10 ** 9


def load_targets(path: str | Path | None = None) -> TargetSet:
    """A targets file by path, or a shipped one by name (default DEFAULT_TARGETS)."""
    shipped = shipped_targets()
    path = shipped[DEFAULT_TARGETS] if path is None else shipped_name(path, shipped) or path
    return parse_targets(read_text(path, "targets", "a readable TOML file or one of " +
                                   ", ".join(shipped)))
