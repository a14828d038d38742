"""Reading the calibration's TOML files (targets, patients): each entry checked, an
InputError naming the entry where one is wrong."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from popsim.cohorts.spec import read_text_file
from popsim.errors import InputError


def read_text(path, field: str, allowed: str = "a readable TOML file") -> str:
    """A regular text file's text (cohorts/spec.py, read_text_file)."""
    return read_text_file(Path(path), field, allowed)


def parse_toml(text: str, field: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(field, f"a TOML file ({error})") from None


def number(table: dict, key: str, where: str, positive: bool = False) -> float:
    """table[key] as a finite number (> 0 if ``positive``)."""
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}.{key}", "a finite number", value)
    if positive and value <= 0:
        raise InputError(f"{where}.{key}", "a number > 0", value)
    return float(value)


def text(table: dict, key: str, where: str) -> str:
    """table[key] as a non-empty text."""
    value = table.get(key)
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{where}.{key}", "a non-empty text (every number needs its source)")
    return value


def known_keys(entry: dict, where: str, keys: tuple[str, ...]) -> None:
    """Refuse a key of ``entry`` that is not one of ``keys`` (a typo would be dropped)."""
    for key in entry:
        if key not in keys:
            raise InputError(f"{where}.{key}", "one of " + ", ".join(keys), key)


def known_tables(data: dict, tables: dict[str, str]) -> None:
    """Refuse a top-level table of a file that is not one of ``tables`` ({name: how it is
    written}), naming them all."""
    for key in data:
        if key not in tables:
            raise InputError(key, "one of the tables " + ", ".join(tables.values()), key)
