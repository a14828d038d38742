"""A prosthesis catalogue: one TOML file per valve family (cohorts/prostheses/), each size with
the annulus range its manufacturer's chart chooses it for, its effective orifice area (mean and
SD of a published echo series) and its internal diameter where published; every number with
its source. A user's own file reads the same way (``--catalogue FILE``).

A file is read and checked in full before any work: every error names the field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import popsim.cohorts
from popsim.cohorts.spec import read_text_file
from popsim.errors import InputError, MissingInput
from popsim.model.clinical import PROSTHESIS_KINDS as KINDS

CATALOGUE_DIR = Path(popsim.cohorts.__file__).with_name("prostheses")
# the annulus measure a sizing chart is written in, and its unit
SIZING_MEASURES = {"area": "mm2", "perimeter": "mm", "diameter": "mm"}
# which size an annulus gets where two sizes' ranges both hold it
OVERLAP_RULES = ("larger", "smaller")
NOT_FOUND = "not found"  # a source that says a number is missing from the stored literature


@dataclass(frozen=True)
class ProsthesisSize:
    """One size of a family: its label [mm], the annulus range of the chart (in the family's
    sizing measure), the effective orifice area [cm2] as echo reads it, and the internal
    diameter [mm] where published (NaN otherwise)."""
    label: float
    annulus_low: float
    annulus_high: float
    eoa_mean_cm2: float
    eoa_sd_cm2: float
    internal_diameter_mm: float
    annulus_source: str
    eoa_source: str
    internal_diameter_source: str

    @property
    def name(self) -> str:
        return f"{self.label:g} mm"

    @property
    def annulus_middle(self) -> float:
        return 0.5 * (self.annulus_low + self.annulus_high)


@dataclass(frozen=True)
class Prosthesis:
    """A valve family and its sizes, smallest first."""
    name: str
    label: str
    kind: str
    sizing: str               # a key of SIZING_MEASURES
    overlap: str              # one of OVERLAP_RULES
    sizing_source: str
    sizes: tuple[ProsthesisSize, ...]
    text: str = ""            # the file as written, for the trial's metadata

    @property
    def sizing_unit(self) -> str:
        return SIZING_MEASURES[self.sizing]


def shipped_catalogues() -> dict[str, Path]:
    """The shipped families by name (their file's stem)."""
    return {path.stem: path for path in sorted(CATALOGUE_DIR.glob("*.toml"))}


def _number(entry: dict, key: str, where: str, positive: bool = True) -> float:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value) or (positive and value <= 0):
        raise InputError(f"{where}.{key}", "a positive number" if positive else "a number",
                         value)
    return float(value)


def _text(entry: dict, key: str, where: str) -> str:
    value = entry.get(key)
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{where}.{key}", "a source as text (or 'not found: ...' where the "
                         "stored literature lacks the number)", value)
    return value


def _size(entry, where: str) -> ProsthesisSize:
    if not isinstance(entry, dict):
        raise InputError(where, "a table", entry)
    known = {"size", "annulus_low", "annulus_high", "annulus_source", "eoa_mean", "eoa_sd",
             "eoa_source", "internal_diameter", "internal_diameter_source"}
    for key in entry:
        if key not in known:
            raise InputError(f"{where}.{key}", "one of " + ", ".join(sorted(known)), key)
    low = _number(entry, "annulus_low", where)
    high = _number(entry, "annulus_high", where)
    if not low < high:
        raise InputError(f"{where}.annulus_high", f"above annulus_low ({low:g})", high)
    mean = _number(entry, "eoa_mean", where)
    if mean > 6.0:
        raise InputError(f"{where}.eoa_mean", "an effective orifice area in cm2, at most 6",
                         mean)
    sd = _number(entry, "eoa_sd", where, positive=False)
    if not 0 <= sd < mean:
        raise InputError(f"{where}.eoa_sd", f"in [0, eoa_mean = {mean:g}) cm2", sd)
    internal_source = _text(entry, "internal_diameter_source", where)
    internal = math.nan
    if "internal_diameter" in entry:
        internal = _number(entry, "internal_diameter", where)
    elif not internal_source.lower().startswith(NOT_FOUND):
        raise InputError(f"{where}.internal_diameter", "given, or internal_diameter_source "
                         f"starting '{NOT_FOUND}'")
    return ProsthesisSize(_number(entry, "size", where), low, high, mean, sd, internal,
                          _text(entry, "annulus_source", where),
                          _text(entry, "eoa_source", where), internal_source)


def _choice(value, choices, field: str) -> str:
    """``value`` where it is one of ``choices`` (a text), else an InputError naming field."""
    if not (isinstance(value, str) and value in choices):
        raise InputError(field, "one of " + ", ".join(choices), value)
    return value


def parse_catalogue(text: str, name: str, where: str = "catalogue") -> Prosthesis:
    """A family's TOML text, checked in full."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(where, f"a TOML file ({err})", name) from None
    head = data.get("prosthesis")
    if not isinstance(head, dict):
        raise InputError(f"{where}.prosthesis", "a [prosthesis] table")
    for key in data:
        if key not in ("prosthesis", "sizes"):
            raise InputError(f"{where}.{key}", "one of prosthesis, sizes", key)
    known = {"name", "label", "kind", "sizing", "overlap", "sizing_source"}
    for key in head:
        if key not in known:
            raise InputError(f"{where}.prosthesis.{key}", "one of " + ", ".join(sorted(known)),
                             key)
    for key in ("name", "label"):
        if key in head and (not isinstance(head[key], str) or not head[key].strip()):
            raise InputError(f"{where}.prosthesis.{key}", "a text", head[key])
    kind = _choice(head.get("kind"), KINDS, f"{where}.prosthesis.kind")
    sizing = _choice(head.get("sizing"), SIZING_MEASURES, f"{where}.prosthesis.sizing")
    overlap = _choice(head.get("overlap", "larger"), OVERLAP_RULES,
                      f"{where}.prosthesis.overlap")
    sizes = _sizes(data.get("sizes"), where)
    return Prosthesis(head.get("name", name), head.get("label", name), kind, sizing, overlap,
                      _text(head, "sizing_source", f"{where}.prosthesis"), sizes, text)


def _sizes(entries, where: str) -> tuple:
    """The [[sizes]] tables, checked, from the smallest annulus up: labels distinct, annulus
    ranges that rise with the size."""
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{where}.sizes", "one [[sizes]] table per size, at least one")
    sizes = tuple(sorted((_size(e, f"{where}.sizes[{i}]") for i, e in enumerate(entries)),
                         key=lambda s: s.annulus_low))
    labels = [s.label for s in sizes]
    if len(set(labels)) != len(labels):
        raise InputError(f"{where}.sizes", "sizes of different labels", labels)
    for smaller, larger in zip(sizes, sizes[1:]):
        if not (smaller.annulus_low < larger.annulus_low
                and smaller.annulus_high < larger.annulus_high):
            raise InputError(f"{where}.sizes", "annulus ranges that rise with the size "
                             f"({smaller.name} and {larger.name} do not)")
    return sizes


def load_catalogue(reference: str | Path, field: str = "prostheses") -> Prosthesis:
    """A shipped family by name (``sapien3``), or a catalogue file's path (an error names
    ``field``, the option that gave it)."""
    shipped = shipped_catalogues()
    if str(reference) in shipped:
        path = shipped[str(reference)]
    else:
        path = Path(reference)
        refusal = MissingInput if path.suffix == ".toml" and not path.exists() else InputError
        if path.suffix != ".toml" or not path.is_file():
            raise refusal(field, "a shipped family (" + ", ".join(shipped)
                             + ") or a readable catalogue .toml file", str(reference))
    text = read_text_file(path, field, "a readable catalogue file")
    return parse_catalogue(text, path.stem, f"catalogue {path.name}")
