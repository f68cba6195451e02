"""How the simulator's derivatives and generated code run: parameters of the process, not environment variables.

The library reads :func:`current_settings`; nothing below the command line reads the environment. The ``flexcert``
command (and a campaign task, where a worker process starts) translates ``FLEXCERT_JETS``, ``FLEXCERT_COMPILE``
and ``FLEXCERT_CACHE`` with :func:`from_environment` and runs inside :func:`configured`; a script sets them with
:func:`configure` or :func:`configured`.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, replace
from pathlib import Path

from .errors import InputError

__all__ = ["JET_METHODS", "Settings", "current_settings", "configure", "configured", "from_environment"]

#: how τ̇_d and τ̈_d are computed: exact where the expressions allow (else the differences), exact only, or the
#: difference stencils only
JET_METHODS = ("auto", "exact", "differences")


@dataclass(frozen=True)
class Settings:
    """The simulator's settings.

    Attributes
    ----------
    jets : {"auto", "exact", "differences"}
        The jet method (:func:`flexcert.sim.desired_torque_jet`).
    compile : bool
        Generate C for the CasADi functions and compile it (needs a C compiler); False runs CasADi's evaluator.
    cache : pathlib.Path or None
        Where compiled functions are kept (None: ``~/.cache/flexcert``).
    """

    jets: str = "auto"
    compile: bool = True
    cache: Path | None = None

    def __post_init__(self):
        if self.jets not in JET_METHODS:
            raise InputError("jets", f"expected one of {', '.join(JET_METHODS)}, got {self.jets!r}")
        if not isinstance(self.compile, bool):
            raise InputError("compile", f"expected True or False, got {self.compile!r}")
        if self.cache is not None:
            object.__setattr__(self, "cache", Path(self.cache))


_CURRENT = [Settings()]


def current_settings() -> Settings:
    """The settings in force."""
    return _CURRENT[0]


def configure(**changes) -> Settings:
    """Change the settings (``jets``, ``compile``, ``cache``); returns the previous ones."""
    previous = _CURRENT[0]
    _CURRENT[0] = replace(previous, **changes)
    return previous


@contextlib.contextmanager
def configured(**changes):
    """The settings changed for the duration of a ``with`` block (restored after it, also on an error)."""
    previous = configure(**changes)
    try:
        yield current_settings()
    finally:
        _CURRENT[0] = previous


def from_environment(environ=None) -> dict:
    """The settings that ``FLEXCERT_JETS``, ``FLEXCERT_COMPILE`` (``0`` turns compilation off) and
    ``FLEXCERT_CACHE`` name, for :func:`configure`; a bad value is an ``InputError`` naming the variable."""
    environ = os.environ if environ is None else environ
    out = {}
    if "FLEXCERT_JETS" in environ:
        if environ["FLEXCERT_JETS"] not in JET_METHODS:
            raise InputError("FLEXCERT_JETS", f"expected one of {', '.join(JET_METHODS)}, got "
                                              f"{environ['FLEXCERT_JETS']!r}")
        out["jets"] = environ["FLEXCERT_JETS"]
    if "FLEXCERT_COMPILE" in environ:
        out["compile"] = environ["FLEXCERT_COMPILE"] != "0"
    if environ.get("FLEXCERT_CACHE"):
        out["cache"] = Path(environ["FLEXCERT_CACHE"])
    return out
