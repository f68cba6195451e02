"""Torque-loop gains from bandwidth and damping (the paper's §VI)."""

from __future__ import annotations

import math
import warnings

import numpy as np

from flexcert.sim import InputError, RobotModel, Timing, zero_order_hold

__all__ = ["TuningWarning", "torque_loop_gains", "sampled_torque_loop_radius"]


class TuningWarning(UserWarning):
    """A spec was realised, but something about it deserves attention."""


def _spec(values, n: int, field: str) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        raise InputError(field, f"expected 1 or {n} positive numbers, got {values!r}") from None
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.shape != (n,):
        raise InputError(field, f"expected 1 or {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(field, "expected positive finite numbers")
    return arr


def sampled_torque_loop_radius(robot: RobotModel, Ks: np.ndarray, Kt: np.ndarray, rate_hz: float) -> float:
    """Spectral radius of the sampled-data torque loop at ``rate_hz``.

    With the compensation (6), (8) reads ``BK⁻¹(z̈ + τ̈_d) + z + τ_d = u``; the
    decoupling law (11) evaluated at the sampling instants and held (zero-order
    hold), with exact feed-forward, leaves ``z̈ = −KB⁻¹ z + v`` with
    ``v = −K_t z_k − K_s ż_k``. Discretizing the plant ``(A_p, B_p)`` with
    :func:`~flexcert.sim.zero_order_hold` gives ``(Φ, Γ)`` and the loop ``w_{k+1} = (Φ − Γ[K_t, K_s]) w_k``,
    Schur stable iff the radius is < 1. (Discretizing the closed loop ``ẇ = Aw``
    instead would always look stable.)
    """
    n = robot.n
    Ap = np.block([[np.zeros((n, n)), np.eye(n)], [-np.diag(robot.K / robot.B), np.zeros((n, n))]])
    Bp = np.vstack([np.zeros((n, n)), np.eye(n)])
    Phi, Gamma = zero_order_hold(Ap, Bp, Timing(rate_hz).period)
    closed = Phi - Gamma @ np.hstack([np.atleast_2d(Kt), np.atleast_2d(Ks)])
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def torque_loop_gains(robot: RobotModel, bandwidth_hz, damping_ratio, rate_hz: float | None = None):
    """``K_s = 2ξ_zω_z``, ``K_t = ω_z² − k/b`` per joint (§VI; (13) becomes ``z̈ + 2ξω ż + ω² z = 0``).

    Parameters
    ----------
    robot : RobotModel
    bandwidth_hz, damping_ratio : float or sequence
        ω_z/2π and ξ_z, one value or one per joint.
    rate_hz : float, optional
        Controller rate: the spec is refused when the sampled loop is not Schur stable.

    Returns
    -------
    Ks, Kt : ndarray (n, n)

    Warns
    -----
    TuningWarning
        When ``K_t < 0`` (stability needs only ``K_t + KB⁻¹ ≻ 0``, docs/theory.md §2-4).
    """
    n = robot.n
    w = 2 * math.pi * _spec(bandwidth_hz, n, "bandwidth_hz")
    xi = _spec(damping_ratio, n, "damping_ratio")
    Ks = np.diag(2 * xi * w)
    Kt = np.diag(w ** 2 - robot.K / robot.B)
    if np.any(np.diag(Kt) < 0):
        joints = [int(i) + 1 for i in np.flatnonzero(np.diag(Kt) < 0)]
        warnings.warn(f"K_t < 0 for joint(s) {joints}: the torque bandwidth is below the joint's own frequency "
                      f"sqrt(k/b); this is fine, stability needs only K_t + K B⁻¹ > 0 (the paper's K_t > 0 is "
                      f"stricter than necessary)", TuningWarning, stacklevel=2)
    if rate_hz is not None:
        rho = sampled_torque_loop_radius(robot, Ks, Kt, rate_hz)
        if rho >= 1.0:
            raise InputError("bandwidth_hz", f"not realisable at the controller rate {rate_hz:g} Hz: the "
                                                    f"sampled torque loop is unstable (spectral radius {rho:.4g})")
    return Ks, Kt
