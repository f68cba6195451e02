"""Progress of the long stages, for a person at a terminal and for a log (the library reports through a
``progress(stage, done, total)`` callback and never prints; this module turns the calls into lines).

On a terminal one line is rewritten in place. In a log (standard error not a terminal: CI, ``nohup``, a pipe) a
full line is written once the run has lasted :data:`LOG_INTERVAL` seconds and then at most every
:data:`LOG_INTERVAL` seconds, so a short run prints nothing and a 15-minute proof prints about 30 lines. Each line
gives a true fraction where there is one — the share of the box (or of the set points × parameters) already
proven, the samples drawn, the runs or cells done — and, from the rate so far, an estimate of the time left.
A cell count against the budget is not a fraction of the work: it is printed as a count, with its budget.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "LOG_INTERVAL"]

#: seconds between two progress lines in a log (and before the first)
LOG_INTERVAL = 30.0

#: stages whose ``done / total`` is the fraction of their work done, and how a line names them
_FRACTIONS = {"region": ("sampling region", "samples"), "campaign": ("campaign", "runs"),
              "check": ("checking the certificate", "cells")}
#: branch-and-bound stages: their cell count (against a budget) and the stage that reports their proven share
_PROOFS = {"coverage": ("box coverage", "of the box proven"),
           "implemented": ("implemented loop", "of the set points × parameters proven")}


class Progress:
    """The ``progress(stage, done, total)`` callback of the CLI.

    Parameters
    ----------
    quiet : bool
        Print nothing (``--quiet``).
    stream : file, optional
        Where the lines go (standard error).
    clock : callable, optional
        Seconds, monotonic (for tests).
    interval : float
        :data:`LOG_INTERVAL`.
    terminal : bool, optional
        Whether ``stream`` is a terminal (its ``isatty()`` by default).
    """

    def __init__(self, quiet: bool, stream=None, clock=time.monotonic, interval: float = LOG_INTERVAL,
                 terminal: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        self.quiet, self.clock, self.interval = quiet, clock, interval
        self.terminal = self.stream.isatty() if terminal is None else terminal
        self.open_line = False
        self.last_line = clock()                 # the first log line waits a whole interval from the start
        self.stage, self.stage_start, self.counts, self.proven = None, self.last_line, None, None

    def __call__(self, stage: str, done: int, total: int) -> None:
        from .output import check_interrupt

        check_interrupt()                  # a Ctrl-C swallowed by an extension's callback stops the run here
        if self.quiet:
            return
        now = self.clock()
        base = stage.removesuffix("-proven")
        if base != self.stage:
            self.stage, self.stage_start, self.counts, self.proven = base, now, None, None
        if stage.endswith("-proven"):
            self.proven = done / total if total else None
        else:
            self.counts = (done, total)
            if base in _PROOFS and self.proven is not None:
                return                     # the line waits for the proven share that follows the count
        text = self.text(now)
        if text is None:
            return
        if self.terminal:
            print(f"\r{text:<78}", end="", file=self.stream, flush=True)
            self.open_line = True
        elif now - self.last_line >= self.interval:
            print(f"flexcert: progress: {text}", file=self.stream, flush=True)
            self.last_line = now

    def text(self, now: float) -> str | None:
        """The line for the current stage (None before its first count)."""
        stage, counts = self.stage, self.counts
        if counts is None:
            return None
        done, total = counts
        elapsed = now - self.stage_start
        if stage in _FRACTIONS:
            name, unit = _FRACTIONS[stage]
            return f"{name}: {done}/{total} {unit}" + _tail(done / total if total else None, elapsed)
        if stage in _PROOFS:
            name, what = _PROOFS[stage]
            cells = f"{done} cells evaluated (budget {total})"
            if self.proven is None:
                return f"{name}: {cells}, {elapsed:.0f} s"
            return f"{name}: {100 * self.proven:.1f} % {what}; {cells}" + _tail(self.proven, elapsed, percent=False)
        if stage == "lmi":
            return f"LMI: constraint-generation round {done}, {total} block(s), {elapsed:.0f} s"
        if stage == "design":
            return f"design: {done} evaluations, {elapsed:.0f} s"
        return f"{stage}: {done + 1} of {total}, {elapsed:.0f} s"

    def finish(self) -> None:
        if self.open_line:
            print(file=self.stream)
            self.open_line = False


def _tail(fraction: float | None, elapsed: float, percent: bool = True) -> str:
    """`` (37.5 %, 42 s, about 1 min 10 s left at the rate so far)``: the time left from the rate so far, once
    a second has passed and some of the work is done."""
    parts = [f"{100 * fraction:.1f} %"] if percent and fraction is not None else []
    parts.append(f"{elapsed:.0f} s")
    if fraction is not None and 0 < fraction < 1 and elapsed >= 1.0:
        parts.append(f"about {_duration(elapsed * (1 - fraction) / fraction)} left at the rate so far")
    return " (" + ", ".join(parts) + ")"


def _duration(seconds: float) -> str:
    """``42 s``, ``3 min 5 s``, ``2 h 10 min``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60} min"
