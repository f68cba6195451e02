"""Conditions of the certificate: each with its number, threshold and margin (docs/theory.md §4)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Condition", "float_tolerance", "definiteness_condition"]


@dataclass
class Condition:
    """One checked condition.

    Attributes
    ----------
    name : str
    passed : bool
    value : float
        The measured number (e.g. a smallest eigenvalue).
    threshold : float
        ``passed`` means ``value > threshold`` (or ``<`` for upper bounds, see ``detail``).
    detail : str
        What was checked (the requirement), in words.
    in_verdict : bool
        False for conditions that are reported but do not decide the verdict
        (the paper's stricter ``K_t ≻ 0``).
    violation : str, optional
        For a failed condition: what was found, e.g. ``spectral radius 1.00489 ≥ 1``.
    sense : {">", "bool"}
        ``>``: ``value`` is a number compared with ``threshold``; ``bool``: a
        yes/no check (``value`` 1 or 0), shown as pass/fail without numbers.
    """

    name: str
    passed: bool
    value: float
    threshold: float
    detail: str
    in_verdict: bool = True
    violation: str | None = None
    sense: str = ">"

    @property
    def finding(self) -> str:
        """The requirement when it holds; the violation (what was found) when it fails."""
        if self.passed:
            return self.detail
        return self.violation or f"value {self.value:.6g} does not meet the threshold {self.threshold:.6g}"

    @property
    def margin(self) -> float:
        return float(self.value - self.threshold)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["margin"] = self.margin
        d["finding"] = self.finding
        return d


def float_tolerance(M: np.ndarray) -> float:
    """Round-off tolerance of an eigenvalue test on M: ``64 · dim · eps · ‖M‖₂``."""
    M = np.asarray(M, dtype=float)
    return 64.0 * M.shape[0] * np.finfo(float).eps * max(float(np.linalg.norm(M, 2)), np.finfo(float).tiny)


def definiteness_condition(name: str, M: np.ndarray, what: str, symmetric_required: bool = True) -> Condition:
    """``M`` symmetric positive definite: smallest eigenvalue above the round-off tolerance."""
    M = np.asarray(M, dtype=float)
    if not np.all(np.isfinite(M)):
        return Condition(name, False, float("nan"), 0.0, f"{what}: not finite", violation="not finite")
    asym = float(np.max(np.abs(M - M.T))) if M.size else 0.0
    tol = float_tolerance(M)
    if symmetric_required and asym > tol:
        return Condition(name, False, -asym, 0.0, f"{what}: not symmetric (max |M - Mᵀ| = {asym:.3g})",
                         violation=f"not symmetric: max |M − Mᵀ| = {asym:.3g}")
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    return Condition(name, lam > tol, lam, tol, f"{what}: smallest eigenvalue > {tol:.2g} (round-off tolerance)",
                     violation=f"smallest eigenvalue {lam:.6g} ≤ {tol:.2g}")
