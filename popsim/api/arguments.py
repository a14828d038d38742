"""The Python functions' arguments: each checked before any work, an InputError naming the
argument as Python calls it and what it allows; the command line says its own option or
argument for that name (popsim.console.field_name)."""

from __future__ import annotations

import math
import numbers
from pathlib import Path

import numpy as np
import pandas as pd

from popsim.errors import InputError


def integer(value, name: str, low: int | None = None) -> int:
    """An integer (>= ``low`` where given; other ranges are the library's to check)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or \
            (low is not None and value < low):
        raise InputError(name, "an integer" if low is None else f"an integer >= {low}", value)
    return int(value)


def real(value, name: str, allowed: str) -> float:
    """A finite number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
            not math.isfinite(value):
        raise InputError(name, allowed, value)
    return float(value)


def flag(value, name: str) -> bool:
    """True or False."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(name, "True or False", value)
    return bool(value)


def path(value, name: str, allowed: str = "a path") -> Path:
    """A path (text or Path) as a Path."""
    if not isinstance(value, (str, Path)):
        raise InputError(name, allowed, type(value).__name__)
    return Path(value)


def path_or_none(value, name: str, allowed: str = "a path") -> Path | None:
    """A path (text or Path) as a Path; None as None."""
    return None if value is None else path(value, name, allowed)


def listed(value, name: str, allowed: str) -> list:
    """One path or name, or a list of them, as a list."""
    items = list(value) if isinstance(value, (list, tuple)) else [value]
    for item in items:
        if not isinstance(item, (str, Path)):
            raise InputError(name, allowed, type(item).__name__)
    return items


def call_text(name: str, **arguments) -> str:
    """A call as the files it writes record what made them: popsim.NAME(ARG=VALUE, ...), the
    arguments given (a DataFrame as such)."""
    def text(value):
        if isinstance(value, pd.DataFrame):
            return "<DataFrame>"
        if isinstance(value, (list, tuple)):
            return "[" + ", ".join(text(v) for v in value) + "]"
        return repr(str(value) if isinstance(value, Path) else value)
    given = ", ".join(f"{key}={text(value)}" for key, value in arguments.items()
                      if value is not None and value is not False)
    return f"popsim.{name}({given})"
