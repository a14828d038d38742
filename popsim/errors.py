"""Errors that reach the user as one line naming the field and what it allows."""


class InputError(ValueError):
    """Bad input, found before any work starts."""

    def __init__(self, field: str, allowed: str, got=None):
        self.field = field
        self.allowed = allowed
        self.got = got
        got_text = "" if got is None else f" (got {got!r})"
        super().__init__(f"{field} must be {allowed}{got_text}")
