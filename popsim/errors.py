"""Errors that reach the user as one line: bad input names the field and what it allows."""


class InputError(ValueError):
    """Bad input, found before any work starts (the command line exits with 2)."""

    def __init__(self, field: str, allowed: str, got=None):
        self.field = field
        self.allowed = allowed
        self.got = got
        got_text = "" if got is None else f" (got {got!r})"
        super().__init__(f"{field} must be {allowed}{got_text}")


class MissingInput(InputError, FileNotFoundError):
    """An input file or folder that is not there: an InputError (one line, exit code 2) that
    Python code can also catch as FileNotFoundError."""


def did_you_mean(given: str, names, describe=None) -> str:
    """"; did you mean NAME?" for the nearest of ``names`` to ``given`` (difflib, in any
    case), with
    ``describe(NAME)`` after it where given; empty where none is near."""
    import difflib

    names = list(names)
    by_case = {name.lower(): name for name in names}
    near = difflib.get_close_matches(str(given).lower(), list(by_case), n=1, cutoff=0.5)
    if not near:
        return ""
    name = by_case[near[0]]
    return f"; did you mean {name}{describe(name) if describe else ''}?"


class RunFailed(RuntimeError):
    """A valid request whose run cannot give its result, for a reason worth one line (the
    command line exits with 1)."""


class PopsimWarning(UserWarning):
    """Something a run did instead of what was asked, and why (printed as one line)."""
