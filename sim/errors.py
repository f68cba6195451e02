"""Errors raised by flexcert for bad input.

Every error names the input field it is about, so the command line can print
one line (``field: what was expected``) and exit with code 2.
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """A user input is missing, malformed or out of range.

    Parameters
    ----------
    field : str
        Dotted name of the offending input, e.g. ``"joints.stiffness"``.
    message : str
        What was expected, in one line.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.reason = message
        super().__init__(f"{field}: {message}")
