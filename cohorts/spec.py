"""Cohort definitions: TOML files that say which parameters vary, how, and on what source.

A definition is read and validated in full before anything runs; every error names the field.
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from popsim.cohorts.copula import (
    MIN_EIGENVALUE, cholesky_factor, correlation_matrix, is_degenerate,
)
from popsim.cohorts.sexes import SEXES, by_sex
from popsim.cohorts.timing import EJECTION_SHARE, SHARE_NAME, ActivationTiming, parse_timing
from popsim.model.body import BODY_BUILD, BODY_SIZE
from popsim.errors import InputError, MissingInput
from popsim.model.cases import OPENING_PARAMETERS
from popsim.model.parameters import PARAMETERS

DEFAULT_SPEC = Path(__file__).with_name("adult_aortic_stenosis.toml")
# popsim 0.2.0's default (a community sample around the paper's patient), kept for its rows
NOMINAL_SPEC = Path(__file__).with_name("nominal_adult_aortic_stenosis.toml")
# patients referred for aortic valve replacement (docs/population.md): --spec of it
CANDIDATES_SPEC = Path(__file__).with_name("valve_replacement_candidates.toml")
DISTRIBUTIONS = ("normal", "lognormal", "uniform")
TIMING_PARAMETERS = ("t1_fraction", "t2_fraction")  # what a [timing] law sets


@dataclass(frozen=True)
class ParameterDistribution:
    """How one parameter is drawn. Values by sex are (female, male) pairs."""
    name: str
    distribution: str
    mean: tuple[float, float] = (math.nan, math.nan)
    sd: tuple[float, float] = (math.nan, math.nan)
    low: tuple[float, float] = (-math.inf, -math.inf)
    high: tuple[float, float] = (math.inf, math.inf)
    relative_to: str | None = None
    source: str = ""
    section: str = "parameters"  # the definition's table: parameters, body or timing


@dataclass(frozen=True)
class Correlation:
    """The correlation r of two drawn quantities' normal scores (cohorts/copula.py)."""
    between: tuple[str, str]
    r: float
    source: str = ""


@dataclass(frozen=True)
class CohortSpec:
    name: str
    description: str
    male_fraction: float
    parameters: tuple[ParameterDistribution, ...] = field(default_factory=tuple)
    body: tuple[ParameterDistribution, ...] = field(default_factory=tuple)  # popsim.model.body
    text: str = ""  # the definition as written, for the output's metadata
    timing: ActivationTiming | None = None  # cohorts/timing.py; None: the fractions as drawn
    correlations: tuple[Correlation, ...] = ()  # a Gaussian copula (cohorts/copula.py)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def drawn(self) -> tuple[ParameterDistribution, ...]:
        """Every distribution the definition draws from: [parameters], [body] and the timing
        law's ejection share where it is drawn, in that order."""
        share = () if self.timing is None or self.timing.share_distribution is None else (
            self.timing.share_distribution,)
        return self.parameters + self.body + share

    @property
    def correlated(self) -> tuple[str, ...]:
        """The quantities of the copula, in the definition's order (``drawn``)."""
        named = {name for c in self.correlations for name in c.between}
        return tuple(d.name for d in self.drawn if d.name in named)

    def correlation_matrix(self) -> np.ndarray:
        """R over ``correlated``."""
        return correlation_matrix(self.correlated, ((*c.between, c.r)
                                                    for c in self.correlations))


def _parameter(name: str, entry: dict, section: str = "parameters",
               table: dict = PARAMETERS) -> ParameterDistribution:
    """One [section.NAME] table: how NAME, a row of ``table``, is drawn."""
    where = f"{section}.{name}"
    kind, relative_to = _entry_kind(name, entry, where, section, table)
    low = by_sex(entry.get("low", -math.inf), f"{where}.low")
    high = by_sex(entry.get("high", math.inf), f"{where}.high")
    mean, sd = _moments(kind, entry, where, low, high)
    for i, sex in enumerate(SEXES):
        if low[i] > high[i]:
            raise InputError(f"{where}.low", f"at most high ({high[i]:g}) for {sex}", low[i])
        if kind != "uniform" and not (low[i] <= mean[i] <= high[i]):
            raise InputError(f"{where}.mean", f"inside [low, high] for {sex}", mean[i])
    _check_support(name, kind, relative_to, where, table, low, high, mean, sd)
    return ParameterDistribution(name, kind, mean, sd, low, high, relative_to,
                                 str(entry.get("source", "")), section)


def _entry_kind(name: str, entry, where: str, section: str, table: dict):
    """An entry's distribution and relative_to, its name and keys checked."""
    if name not in table:
        allowed = ("a parameter of popsim.model.parameters.PARAMETER_TABLE" if table is PARAMETERS
                   else "one of " + ", ".join(table))
        raise InputError(where, allowed, name)
    if not isinstance(entry, dict):
        raise InputError(where, "a table", entry)
    known = {"distribution", "mean", "sd", "low", "high", "relative_to", "source", "unit"}
    for key in entry:
        if key not in known:
            raise InputError(f"{where}.{key}", "one of " + ", ".join(sorted(known)), key)
    kind = entry.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise InputError(f"{where}.distribution", "one of " + ", ".join(DISTRIBUTIONS), kind)
    relative_to = entry.get("relative_to")
    if relative_to is not None and (not isinstance(relative_to, str) or relative_to not in table):
        raise InputError(f"{where}.relative_to", f"a name of [{section}]", relative_to)
    return kind, relative_to


def _moments(kind: str, entry: dict, where: str, low, high):
    """(mean, sd) by sex: NaN for a uniform distribution (whose low and high are finite), else
    finite, sd > 0, and a lognormal's mean > 0."""
    if kind == "uniform":
        if not all(map(math.isfinite, low + high)):
            raise InputError(f"{where}.low", "finite low and high for a uniform distribution")
        return (math.nan, math.nan), (math.nan, math.nan)
    mean = by_sex(entry.get("mean"), f"{where}.mean")
    sd = by_sex(entry.get("sd"), f"{where}.sd")
    if not all(map(math.isfinite, mean)):
        raise InputError(f"{where}.mean", "a finite number", entry.get("mean"))
    if not all(0 < s < math.inf for s in sd):
        raise InputError(f"{where}.sd", "a finite number > 0", entry.get("sd"))
    if kind == "lognormal" and not all(m > 0 for m in mean):
        raise InputError(f"{where}.mean", "a number > 0 for a lognormal", entry.get("mean"))
    return mean, sd


def _check_support(name, kind, relative_to, where, table, low, high, mean, sd) -> None:
    """The support of the draws ([low, high], or 8 sd around the mean where unbounded) inside
    the parameter's allowed range; a ratio's support positive."""
    support_low = min(low[i] if math.isfinite(low[i]) else
                      (0.0 if kind == "lognormal" else mean[i] - 8 * sd[i]) for i in range(2))
    support_high = max(high[i] if math.isfinite(high[i]) else mean[i] + 8 * sd[i]
                       for i in range(2))
    if relative_to is not None:
        if not (support_low > 0 or kind == "lognormal"):
            raise InputError(f"{where}.low", "a ratio > 0 (relative_to needs a positive "
                             "factor)", support_low)
        return
    param = table[name]
    for value, end in ((support_low, "low"), (support_high, "high")):
        if value == 0.0 and kind == "lognormal":
            continue
        try:
            param.check(value)
        except InputError:
            raise InputError(f"{where}.{end}", f"inside the allowed range of {name}, "
                             f"{param.range_text}", value) from None


def parse_spec(text: str, origin: str = "definition") -> CohortSpec:
    """Parse and validate a cohort definition."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError("spec", f"valid TOML ({origin}: {err})") from None
    if not data:
        raise InputError("spec", f"a cohort definition with [parameters.NAME] tables ({origin} "
                         "is empty)")
    known = {"cohort", "parameters", "body", "timing", "correlations"}
    for key in data:
        if key not in known:
            raise InputError(key, "one of the tables [cohort], [parameters.NAME], [body.NAME], "
                             "[timing.NAME], [[correlations]]", key)
    head = data.get("cohort", {})
    if not isinstance(head, dict):
        raise InputError("[cohort]", "a table (name, description, male_fraction)", head)
    for key in head:
        if key not in ("name", "description", "male_fraction", "male_fraction_source"):
            raise InputError(f"cohort.{key}", "one of name, description, male_fraction, "
                             "male_fraction_source", key)
    fraction = head.get("male_fraction", 0.5)
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) \
            or not 0.0 <= fraction <= 1.0:
        raise InputError("cohort.male_fraction", "a number in [0, 1]", fraction)
    params = _section(data, "parameters", PARAMETERS)
    opening = [d.name for d in params if d.name in OPENING_PARAMETERS]
    if opening:
        raise InputError(f"parameters.{opening[0]}", "left out: the aortic opening comes from "
                         "the request's grade, case or areas")
    body = _section(data, "body", BODY_SIZE)
    drawn = {d.name for d in body}
    if drawn and ("height_cm" not in drawn or len(drawn & set(BODY_BUILD)) != 1):
        raise InputError("body", "height_cm and one of " + ", ".join(BODY_BUILD) + " (the "
                         "other follows from the two)", ", ".join(sorted(drawn)))
    timing = parse_timing(data.get("timing"), functools.partial(
        _parameter, SHARE_NAME, section="timing", table={SHARE_NAME: EJECTION_SHARE}))
    fixed = [d.name for d in params if d.name in TIMING_PARAMETERS]
    if timing is not None and fixed:
        raise InputError(f"parameters.{fixed[0]}", "left out where [timing] sets the activation "
                         "from the heart rate (give one or the other)")
    share = () if timing is None or timing.share_distribution is None else (
        timing.share_distribution,)
    correlations = _correlations(data.get("correlations", []), params + body + share)
    return CohortSpec(str(head.get("name", origin)), str(head.get("description", "")),
                      float(fraction), params, body, text, timing, correlations)


def _correlations(entries, drawn: tuple[ParameterDistribution, ...]) -> tuple[Correlation, ...]:
    """The [[correlations]] entries, checked: each between two different quantities that the
    definition draws with a spread of their own (not a relative_to ratio, not a fixed value),
    each pair once, r in (-1, 1), and a positive definite matrix in all."""
    if not isinstance(entries, list):
        raise InputError("correlations", "an array of tables [[correlations]] (between, r, "
                         "source)", entries)
    by_name = {d.name: d for d in drawn}
    out: list[Correlation] = []
    for i, entry in enumerate(entries):
        out.append(_correlation(f"correlations[{i}]", entry, by_name, out))
    if out:
        names = tuple(d.name for d in drawn if any(d.name in c.between for c in out))
        matrix = correlation_matrix(names, ((*c.between, c.r) for c in out))
        if cholesky_factor(matrix) is None:
            smallest = float(np.linalg.eigvalsh(matrix).min())
            raise InputError("correlations", "a positive definite correlation matrix, its "
                             f"smallest eigenvalue at least {MIN_EIGENVALUE:g} (it is "
                             f"{smallest:.3g}: one parameter is, or nearly is, a linear "
                             "function of others)")
    return tuple(out)


def _correlation(where: str, entry, by_name: dict, before: list[Correlation]) -> Correlation:
    """One [[correlations]] entry, checked against the drawn quantities and the pairs
    ``before`` it."""
    if not isinstance(entry, dict):
        raise InputError(where, "a table with between, r and source", entry)
    for key in entry:
        if key not in ("between", "r", "source"):
            raise InputError(f"{where}.{key}", "one of between, r, source", key)
    between = entry.get("between")
    if not (isinstance(between, list) and len(between) == 2
            and all(isinstance(b, str) for b in between) and between[0] != between[1]):
        raise InputError(f"{where}.between", "two different names", between)
    for name in between:
        _check_correlated(where, name, by_name.get(name))
    pair = tuple(between)
    if any(set(c.between) == set(pair) for c in before):
        raise InputError(f"{where}.between", "a pair not given before", between)
    r = entry.get("r")
    if isinstance(r, bool) or not isinstance(r, (int, float)) or not -1.0 < r < 1.0:
        raise InputError(f"{where}.r", "a number in (-1, 1)", r)
    source = entry.get("source", "")
    if not isinstance(source, str):
        raise InputError(f"{where}.source", "a text", source)
    return Correlation(pair, float(r), source)


def _check_correlated(where: str, name: str, dist: ParameterDistribution | None) -> None:
    """A correlated quantity: drawn by the definition, in its own units, with a spread."""
    if dist is None:
        raise InputError(f"{where}.between", "names drawn by this definition "
                         "([parameters.NAME], [body.NAME] or a drawn "
                         "[timing.ejection_share])", name)
    if dist.relative_to is not None:
        raise InputError(f"{where}.between", f"quantities drawn in their own units "
                         f"({name} is a ratio to {dist.relative_to}: correlate "
                         f"{dist.relative_to} instead)", name)
    if is_degenerate(dist):
        raise InputError(f"{where}.between", f"quantities that vary ({name} is fixed: "
                         "its low and high are equal)", name)


def _section(data: dict, section: str, table: dict) -> tuple[ParameterDistribution, ...]:
    """The [section.NAME] tables of a definition, validated; relative_to names one above."""
    entries = data.get(section, {})
    if not isinstance(entries, dict):
        raise InputError(f"[{section}]", f"tables [{section}.NAME]", entries)
    dists = tuple(_parameter(name, entry, section, table) for name, entry in entries.items())
    names = [d.name for d in dists]
    for d in dists:
        if d.relative_to is not None:
            if d.relative_to == d.name:
                raise InputError(f"{section}.{d.name}.relative_to", "another name")
            if d.relative_to in names and names.index(d.relative_to) > names.index(d.name):
                raise InputError(f"{section}.{d.name}.relative_to",
                                 "a name defined above it", d.relative_to)
            if section != "parameters" and d.relative_to not in names:
                raise InputError(f"{section}.{d.name}.relative_to",
                                 f"a name drawn in [{section}]", d.relative_to)
    return dists


TEXT_FILE_LIMIT = 4 * 2 ** 20  # bytes: a definition, targets, patient or catalogue file is a few KB


def read_text_file(path: Path, field: str, allowed: str) -> str:
    """The UTF-8 text of a regular file of at most TEXT_FILE_LIMIT bytes; an InputError
    naming ``field`` otherwise (a device such as /dev/zero, a pipe, a directory or a large
    file is refused before it is read: reading it could fill the memory)."""
    try:
        size = path.stat().st_size
        if not path.is_file():
            raise InputError(field, f"{allowed} (it is not a regular file)", str(path))
        if size > TEXT_FILE_LIMIT:
            raise InputError(field, f"{allowed} of at most {TEXT_FILE_LIMIT // 2 ** 20} MiB "
                             f"(it has {size:,} bytes)", str(path))
        return path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise MissingInput(field, f"{allowed} ({err.strerror})", str(path)) from None
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else \
            "not UTF-8 text" if isinstance(err, UnicodeDecodeError) else type(err).__name__
        raise InputError(field, f"{allowed} ({reason})", str(path)) from None


def shipped_name(path: str | Path, shipped: dict[str, Path]) -> Path | None:
    """The shipped file that ``path`` names, where no file of that name is here: its name
    (``wide_adult_aortic_stenosis``) or its file name (``wide_adult_aortic_stenosis.toml``)."""
    path = Path(path)
    if path.exists():
        return None
    if str(path) in shipped:
        return shipped[str(path)]
    if path.parent == Path(".") and path.suffix == ".toml" and path.stem in shipped:
        return shipped[path.stem]
    return None


def shipped_specs() -> dict[str, Path]:
    """The definitions popsim ships, by name (the file's stem)."""
    return {p.stem: p for p in sorted(DEFAULT_SPEC.parent.glob("*.toml"))}


def load_spec(path: str | Path | None = None) -> CohortSpec:
    """Read a definition file, or a shipped one by name (shipped_specs; the default adult
    aortic-stenosis cohort when None)."""
    if path is not None and not isinstance(path, (str, Path)):
        raise InputError("spec", "a definition file's path or a shipped definition's name",
                         type(path).__name__)
    path = Path(path) if path is not None else DEFAULT_SPEC
    path = shipped_name(path, shipped_specs()) or path
    text = read_text_file(path, "spec", "a readable TOML file, or a shipped definition's name "
                          "(" + ", ".join(shipped_specs()) + ")")
    return parse_spec(text, str(path))
