"""Errors raised by flexcert for bad input.

Every error names the input field it is about, so the command line can print
one line (``field: what was expected``) and exit with code 2.
"""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["FlexcertError", "InputError", "SolverError", "WorkerError", "renamed_fields", "counted", "require_type"]


#: classes whose public name differs (``RobotModel`` is the documented name of ``FlexiblePlant``)
_PUBLIC_NAMES = {"FlexiblePlant": "RobotModel"}


def require_type(value, expected, argument: str) -> None:
    """Raise an :class:`InputError` naming ``argument`` when ``value`` is not an instance of ``expected`` (a class or
    a tuple of them): API misuse such as ``certify(gains, robot)`` is named, not an AttributeError deep inside."""
    if not isinstance(value, expected):
        names = " or ".join(_PUBLIC_NAMES.get(c.__name__, c.__name__)
                            for c in (expected if isinstance(expected, tuple) else (expected,)))
        raise InputError(argument, f"expected a {names}, got {type(value).__name__}")


def counted(count: int, noun: str) -> str:
    """``"1 cell"``, ``"3 cells"``: a count and its noun, singular for one (the messages' wording)."""
    return f"{count} {noun if count == 1 else noun + 's'}"


class FlexcertError(Exception):
    """Base class of the errors flexcert raises on purpose (a bug is any other exception)."""


class SolverError(FlexcertError, RuntimeError):
    """A numerical solver crashed (not a result such as "infeasible", which is reported, not raised)."""


class WorkerError(FlexcertError, RuntimeError):
    """Work sent to other processes (Dask workers) failed on each worker it was given."""


class InputError(FlexcertError, ValueError):
    """A user input is missing, malformed or out of range.

    Parameters
    ----------
    field : str
        The offending input: a Python parameter at the API (``"stiffness"``), a
        TOML field in the config layer (``"joints.stiffness"``).
    message : str
        What was expected, in one line.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.reason = message
        super().__init__(f"{field}: {message}")


@contextmanager
def renamed_fields(**mapping: str):
    """Re-raise an :class:`InputError` about one of ``mapping``'s keys as an error about its value.

    A function that passes its own parameter ``torque_bandwidth_hz`` to a
    helper whose parameter is ``bandwidth_hz`` wraps the call in
    ``renamed_fields(bandwidth_hz="torque_bandwidth_hz")``, so the error names
    the parameter the caller actually gave.
    """
    try:
        yield
    except InputError as exc:
        if exc.field not in mapping:
            raise
        raise InputError(mapping[exc.field], exc.reason) from None
