"""Values that a cohort definition may give per sex: a number, or {female = ..., male = ...}."""

from __future__ import annotations

from popsim.errors import InputError

SEXES = ("female", "male")


def by_sex(value, where: str) -> tuple[float, float]:
    """(female, male) of a definition's value; an error naming ``where`` otherwise."""
    if isinstance(value, dict):
        if set(value) != set(SEXES):
            raise InputError(where, "a number or a table {female = ..., male = ...}", value)
        pair = (value["female"], value["male"])
    else:
        pair = (value, value)
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair):
        raise InputError(where, "a number", value)
    try:
        return float(pair[0]), float(pair[1])
    except OverflowError:  # an integer past float range
        raise InputError(where, "a number within float range", value) from None
