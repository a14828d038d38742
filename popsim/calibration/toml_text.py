"""TOML written as text: a parsed cohort definition written back (definition_toml), a fitted
one (definition_text: popsim calibrate definition's result), any document of tables
(toml_document: a patient given as a dict), and the short digest that names a text."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from popsim.calibration.definition import FittedMarginal
    from popsim.cohorts.spec import CohortSpec

DIGITS = 6               # significant digits of a fitted number


def text_digest(text: str) -> str:
    """The 12 hexadecimal digits that name a text (a definition, a targets file)."""
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value) if isinstance(value, int) or math.isfinite(value) else (
            "inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML for {value!r}")


def _table(header: str, entries: dict) -> list[str]:
    return [header, *(f"{key} = {_toml_value(value)}" for key, value in entries.items()), ""]


def _key(key) -> str:
    """A key as TOML writes it: bare where it may be, else quoted."""
    key = str(key)
    return key if key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key) \
        else json.dumps(key, ensure_ascii=False)


def toml_document(data: dict, prefix: str = "") -> str:
    """A dict of TOML tables as text: each dict a [table] of its plain values (in order),
    each dict in it a [table.sub] of its own; what ``tomllib.loads`` reads back as ``data``.
    TypeError for a value TOML has no text for."""
    plain = [f"{_key(k)} = {_toml_value(v)}" for k, v in data.items()
             if not isinstance(v, dict)]
    lines = ([f"[{prefix}]"] if prefix and (plain or not data) else []) + plain + \
        ([""] if prefix and (plain or not data) else [])
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(toml_document(value, f"{prefix}.{_key(key)}" if prefix else _key(key)))
    return "\n".join(lines)


def definition_toml(data: dict, comments: tuple[str, ...] = ()) -> str:
    """A definition's parsed TOML (``tomllib.loads``) written back: its [cohort], its
    [parameters], [body] and [timing] tables in their order, its [[correlations]]; the
    ``comments`` first, one per line."""
    lines = [f"# {line}" for line in comments] + ([""] if comments else [])
    lines += _table("[cohort]", data.get("cohort", {}))
    for section in ("parameters", "body", "timing"):
        for name, entry in data.get(section, {}).items():
            lines += _table(f"[{section}.{name}]", entry)
    for entry in data.get("correlations", []):
        lines += _table("[[correlations]]", entry)
    return "\n".join(lines)


def _rounded(x: float) -> float:
    return float(f"{x:.{DIGITS}g}")


def _pair(values: tuple[float, float]):
    """A fitted (female, male) pair as the definition writes it: one number where equal."""
    female, male = map(_rounded, values)
    return female if female == male else {"female": female, "male": male}


def _fitted_entry(m: FittedMarginal, entry: dict, provenance: str) -> dict:
    """A fitted quantity's table: its fitted distribution in the wide range, and whatever
    else the wide table says that is not a distribution's (the timing law's slope)."""
    kept = {k: v for k, v in entry.items()
            if k not in ("distribution", "mean", "sd", "low", "high", "source", "unit")}
    return {"distribution": m.distribution, "mean": _pair(m.mean), "sd": _pair(m.sd),
            "low": entry["low"], "high": entry["high"], **kept,
            "source": f"fitted ({m.distribution}, weighted maximum likelihood truncated to "
                      f"[{entry['low']}, {entry['high']}]): {provenance}. Wide prior: "
                      f"{entry.get('source', '')}"}


def definition_text(wide: CohortSpec, marginals: list[FittedMarginal], names: list[str],
                    correlation: np.ndarray, male_fraction: float | None,
                    provenance: str) -> str:
    """The fitted definition as TOML: the wide definition's tables in its order, the fitted
    ones replaced (each source saying how it was fitted, and what the wide prior was), the
    copula as [[correlations]], every other number and its source as the wide one had it."""
    data = tomllib.loads(wide.text)
    head = dict(data.get("cohort", {}))
    wide_name = head.get("name", "a wide definition")
    head["name"] = f"{wide_name}-fitted"
    head["description"] = f"Fitted by popsim calibrate definition from {wide_name}: {provenance}"
    if male_fraction is not None:
        head["male_fraction"] = _rounded(male_fraction)
        head["male_fraction_source"] = f"fitted (share of men, weighted): {provenance}"
    lines = ["# A cohort definition fitted by popsim calibrate definition (docs/population.md).",
             "# Every number not fitted keeps the wide definition's value and source.", ""]
    lines += _table("[cohort]", head)
    fitted = {m.name: m for m in marginals}
    for section in ("parameters", "body", "timing"):
        for name, entry in data.get(section, {}).items():
            if name in fitted:
                entry = _fitted_entry(fitted[name], entry, provenance)
            lines += _table(f"[{section}.{name}]", entry)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if correlation[i, j] != 0.0:
                lines += _table("[[correlations]]", {
                    "between": [names[i], names[j]], "r": float(correlation[i, j]),
                    "source": f"fitted (weighted correlation of normal scores): {provenance}"})
    return "\n".join(lines)
