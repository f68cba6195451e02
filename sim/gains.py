"""The gain set of the controller: impedance (K_d, D_d) and torque loop (K_s, K_t)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .errors import InputError

__all__ = ["GainSet", "as_matrix"]


def as_matrix(value, n: int, field_name: str) -> np.ndarray:
    """A gain as an (n, n) matrix: a scalar or list is a diagonal, a list of lists a matrix."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field_name, "expected numbers: a list (diagonal) or a list of lists (matrix)") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1:
        if arr.shape != (n,):
            raise InputError(field_name, f"expected {n} numbers (a diagonal), got {arr.shape[0]}")
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise InputError(field_name, f"expected an {n}x{n} matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(field_name, "expected finite numbers")
    return arr


@dataclass
class GainSet:
    """Controller gains of (10), (11) and (21).

    Parameters
    ----------
    Kd, Dd : ndarray (m, m)
        Task stiffness and damping of the impedance law (21).
    Ks, Kt : ndarray (n, n)
        Torque-loop gains of (10)/(11); the torque error obeys
        ``z̈ + K_s ż + (K_t + K B⁻¹) z = 0`` (13) with the decoupling controller.
    damping_of_q : callable, optional
        Configuration-dependent damping ``D_d(q)``; when given it replaces
        ``Dd`` in the impedance law and ``Dd`` is its value at the nominal pose.
    spec : dict, optional
        The tuning spec these gains came from (for reports).

    Notes
    -----
    Shapes and finiteness are validated here; definiteness is a condition
    of the certificate, not an input error.
    """

    Kd: np.ndarray
    Dd: np.ndarray
    Ks: np.ndarray
    Kt: np.ndarray
    damping_of_q: Callable[[np.ndarray], np.ndarray] | None = None
    spec: dict | None = field(default=None)

    def __post_init__(self):
        m = np.asarray(self.Kd).shape[0] if np.ndim(self.Kd) else 1
        n = np.asarray(self.Ks).shape[0] if np.ndim(self.Ks) else 1
        self.Kd = as_matrix(self.Kd, m, "Kd")
        self.Dd = as_matrix(self.Dd, m, "Dd")
        self.Ks = as_matrix(self.Ks, n, "Ks")
        self.Kt = as_matrix(self.Kt, n, "Kt")

    @property
    def n(self) -> int:
        return self.Ks.shape[0]

    def damping(self, q: np.ndarray) -> np.ndarray:
        """``D_d`` at configuration ``q``."""
        if self.damping_of_q is None:
            return self.Dd
        return np.asarray(self.damping_of_q(q), dtype=float)

    def damping_batch(self, qs: np.ndarray) -> np.ndarray:
        """``D_d`` at many configurations: (m, m) when constant, else (N, m, m)."""
        if self.damping_of_q is None:
            return self.Dd
        return np.array([self.damping(q) for q in qs])

    def check_dimensions(self, n: int, m: int) -> None:
        """Raise :class:`InputError` unless the gains fit a robot with n joints and task dimension m."""
        for name, mat, size in (("Kd", self.Kd, m), ("Dd", self.Dd, m), ("Ks", self.Ks, n), ("Kt", self.Kt, n)):
            if mat.shape != (size, size):
                raise InputError(name, f"expected {size} values (one per {'task coordinate' if size == m else 'joint'}), got {mat.shape[0]}")

    def to_dict(self) -> dict:
        return {"Kd": self.Kd.tolist(), "Dd": self.Dd.tolist(), "Ks": self.Ks.tolist(), "Kt": self.Kt.tolist(),
                "configuration_dependent_damping": self.damping_of_q is not None, "spec": self.spec}
