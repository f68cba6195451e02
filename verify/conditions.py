"""Conditions of the certificate: each with its number, threshold and margin (docs/theory.md §4)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Condition", "SENSES", "check", "float_tolerance", "definiteness_condition"]


@dataclass(frozen=True)
class Condition:
    """One checked condition; whether it holds is computed from its numbers.

    Attributes
    ----------
    name : str
    value : float
        The measured number (e.g. a smallest eigenvalue); 1 or 0 for a yes/no check.
    threshold : float
    detail : str
        What was checked (the requirement), in words.
    sense : {">", ">=", "bool"}
        ``passed`` is ``value > threshold`` (``>`` and ``bool``) or ``value >= threshold``
        (``>=``). ``bool`` marks a yes/no check (value 1 or 0, threshold 0.5), shown as
        pass/fail without numbers. A NaN value never passes.
    in_verdict : bool
        False for conditions that are reported but do not decide the verdict
        (the paper's stricter ``K_t ≻ 0``).
    violation : str, optional
        For a failed condition: what was found, e.g. ``spectral radius 1.00489 ≥ 1``.
    """

    name: str
    value: float
    threshold: float
    detail: str
    sense: str = ">"
    in_verdict: bool = True
    violation: str | None = None

    def __post_init__(self):
        if self.sense not in SENSES:
            raise ValueError(f"sense: expected one of {', '.join(SENSES)}, got {self.sense!r}")

    @property
    def passed(self) -> bool:
        if self.sense == ">=":
            return bool(self.value >= self.threshold)
        return bool(self.value > self.threshold)

    @property
    def margin(self) -> float:
        return float(self.value - self.threshold)

    @property
    def finding(self) -> str:
        """The requirement when it holds; the violation (what was found) when it fails."""
        if self.passed:
            return self.detail
        return self.violation or f"value {self.value:.6g} does not meet the threshold {self.threshold:.6g}"

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(passed=self.passed, margin=self.margin, finding=self.finding)
        return d


SENSES = (">", ">=", "bool")


def check(name: str, ok: bool, detail: str, violation: str | None = None, in_verdict: bool = True) -> Condition:
    """A yes/no condition (sense ``bool``): value 1 when ``ok``, else 0."""
    return Condition(name, 1.0 if ok else 0.0, 0.5, detail, "bool", in_verdict, violation)


def float_tolerance(M: np.ndarray) -> float:
    """Round-off tolerance of an eigenvalue test on M: ``64 · dim · eps · ‖M‖₂``."""
    M = np.asarray(M, dtype=float)
    return 64.0 * M.shape[0] * np.finfo(float).eps * max(float(np.linalg.norm(M, 2)), np.finfo(float).tiny)


def definiteness_condition(name: str, M: np.ndarray, what: str, symmetric_required: bool = True) -> Condition:
    """``M`` symmetric positive definite: smallest eigenvalue above the round-off tolerance."""
    M = np.asarray(M, dtype=float)
    if not np.all(np.isfinite(M)):
        return Condition(name, float("nan"), 0.0, f"{what}: not finite", violation="not finite")
    asym = float(np.max(np.abs(M - M.T))) if M.size else 0.0
    tol = float_tolerance(M)
    if symmetric_required and asym > tol:
        return Condition(name, -asym, 0.0, f"{what}: not symmetric (max |M - Mᵀ| = {asym:.3g})",
                         violation=f"not symmetric: max |M − Mᵀ| = {asym:.3g}")
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    return Condition(name, lam, tol, f"{what}: smallest eigenvalue > {tol:.2g} (round-off tolerance)",
                     violation=f"smallest eigenvalue {lam:.6g} ≤ {tol:.2g}")
