"""Numerical checks of the paper's claims along simulated trajectories.

- the exact cascade: with the decoupling controller (11) the torque error
  obeys (13) whatever the link motion does;
- Lyapunov decrease: ``V_c`` of (28) does not increase for ``F_ext = 0`` (Prop. 1);
- passivity: ``V_c(t) − V_c(0) ≤ ∫₀ᵗ ė_xᵀ F_ext dt`` for ``ẋ_d = 0`` (Prop. 2, (29));
- convergence of ``e_x`` and ``z``.

None of them reuses the controller's derivative estimates along the
trajectory: ``z`` is ``τ − τ_d(q, q̇, t)`` from the simulated states.
"""

from __future__ import annotations

from dataclasses import dataclass, asdict

import numpy as np
import scipy.linalg

from .control import torque_loop_matrix
from .gains import GainSet
from .robots import RobotModel
from .simulate import SimResult

__all__ = [
    "CascadeCheck",
    "LyapunovCheck",
    "PassivityCheck",
    "ConvergenceCheck",
    "predicted_torque_error",
    "cascade_residual",
    "lyapunov_matrix",
    "lyapunov_function",
    "lyapunov_decrease",
    "passivity_balance",
    "convergence",
]


@dataclass
class CascadeCheck:
    """Residual of (13) along a trajectory.

    Attributes
    ----------
    residual : float
        ``max_t ‖z_sim(t) − z_pred(t)‖ / max_t ‖z_pred(t)‖`` (relative to
        ``max ‖τ_d‖`` when the predicted error is identically zero).
    max_abs : float
        ``max_t ‖z_sim(t) − z_pred(t)‖``, N m.
    scale : float
        The denominator used.
    """

    residual: float
    max_abs: float
    scale: float

    def to_dict(self):
        return asdict(self)


def predicted_torque_error(robot: RobotModel, gains: GainSet, t: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """``z_pred(t) = [I 0] exp(A t) w(0)``, the solution of (13), at increasing times ``t``: from one output time
    to the next by the transition matrix ``exp(A Δt)`` of each step (``scipy.linalg.expm``, once for steps equal
    to 1e-12: a uniform grid with a terminal event's extra sample needs two).

    The sim package does not import python-control: its import (1 s, with matplotlib and scipy.signal) was
    a quarter of a ``flexcert simulate`` process, for two calls that scipy.linalg makes directly.
    """
    n = robot.n
    A = torque_loop_matrix(robot, gains)
    t = np.asarray(t, dtype=float).ravel()
    w = np.asarray(w0, dtype=float)
    if t.size and t[0] != 0.0:
        w = scipy.linalg.expm(A * t[0]) @ w
    states = np.empty((t.size, 2 * n))
    step, phi = None, None
    for k in range(t.size):
        if k:
            dt = float(t[k] - t[k - 1])
            if step is None or abs(dt - step) > 1e-12 * step:       # a new step (not linspace's rounding)
                step, phi = dt, scipy.linalg.expm(A * dt)
            w = phi @ w
        states[k] = w
    return states[:, :n]


def cascade_residual(result: SimResult, robot: RobotModel, gains: GainSet) -> CascadeCheck:
    """Check (13) along a simulated trajectory (meaningful for the decoupling controller).

    ``z_sim = τ − τ_d(q, q̇, t)`` comes from the states; ``z_pred`` solves
    (13) from ``w(0) = (z(0), ż(0))``.
    """
    w0 = np.concatenate([result.z[0], result.z_dot[0]])
    z_pred = predicted_torque_error(robot, gains, result.t, w0)
    diff = np.linalg.norm(result.z - z_pred, axis=1)
    scale = float(np.max(np.linalg.norm(z_pred, axis=1)))
    if not scale > 0:
        scale = float(np.max(np.linalg.norm(result.tau_d, axis=1)))
    max_abs = float(np.max(diff))
    return CascadeCheck(max_abs / scale, max_abs, scale)


def lyapunov_matrix(robot: RobotModel, gains: GainSet, Q: np.ndarray) -> np.ndarray:
    """P with ``AᵀP + PA = −Q`` (Lemma 2), symmetrized.

    ``scipy.linalg.solve_continuous_lyapunov(a, q)`` solves ``aX + Xaᴴ = q``; ``a = Aᵀ``, ``q = −Q`` gives the
    paper's form.
    """
    A = torque_loop_matrix(robot, gains)
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.asarray(Q, dtype=float))
    return 0.5 * (P + P.T)


def lyapunov_function(result: SimResult, P: np.ndarray) -> np.ndarray:
    """``V_c(t) = ½ ė_xᵀΛė_x + ½ e_xᵀK_d e_x + ½ wᵀPw`` (28), ``w = (z, ż)``."""
    w = np.hstack([result.z, result.z_dot])
    return result.kinetic_energy + result.potential_energy + 0.5 * np.einsum("ti,ij,tj->t", w, P, w)


@dataclass
class LyapunovCheck:
    """``V_c`` along a trajectory, where ``F_ext = 0`` (Prop. 1 says nothing while a force acts).

    Attributes
    ----------
    max_increase : float
        Largest rise ``V_c(t₂) − V_c(t₁)``, t₁ < t₂ within one stretch with ``F_ext = 0``, relative to
        the energy that V_c spends over the run (``max V_c − V_c(T)``): ≤ 0 up to integration error.
    initial, final : float
        ``V_c(0)`` and ``V_c(T)``.
    max_increase_joules : float
        The same rise in joules.
    checked_fraction : float
        Fraction of the samples with ``F_ext = 0``.
    """

    max_increase: float
    initial: float
    final: float
    max_increase_joules: float = 0.0
    checked_fraction: float = 1.0

    def to_dict(self):
        return asdict(self)


def lyapunov_decrease(result: SimResult, P: np.ndarray) -> LyapunovCheck:
    """How much ``V_c`` (28) ever rises along the trajectory where ``F_ext = 0`` (Prop. 1: it must not).

    Use the certificate's P: the rise is measured on every interval inside a stretch without
    external force, against the energy V_c spends over the run (not against V_c(0), which ½wᵀPw
    dominates)."""
    V = lyapunov_function(result, P)
    free = np.all(np.asarray(result.F_ext, dtype=float) == 0.0, axis=1)
    rise = 0.0
    start = None
    for k in range(V.size + 1):                    # stretches of consecutive force-free samples
        if k < V.size and free[k]:
            start = k if start is None else start
            continue
        if start is not None:
            seg = V[start:k]
            rise = max(rise, float(np.max(seg - np.minimum.accumulate(seg))))
            start = None
    spent = max(float(np.max(V) - V[-1]), 1e-300)
    return LyapunovCheck(rise / spent, float(V[0]), float(V[-1]), rise, float(np.mean(free)))


@dataclass
class PassivityCheck:
    """The passivity inequality (29) on every interval: ``V_c(t₂) − V_c(t₁) ≤ ∫_{t₁}^{t₂} ė_xᵀF_ext`` (DESIGN §8).

    Attributes
    ----------
    max_violation : float
        ``max over t₁ < t₂ of [V_c(t₂) − V_c(t₁) − ∫_{t₁}^{t₂} ė_xᵀF_ext]`` in joules: ≤ 0 up to
        integration error when the map F_ext → ė_x is passive with storage V_c. Against t = 0 only,
        a large V_c(0) (mostly ½wᵀPw) would hide any later violation.
    interval : tuple of float
        The (t₁, t₂) of that maximum.
    relative : float
        ``max_violation / scale``.
    dissipated : float
        ``∫ ė_xᵀF_ext − (V_c(T) − V_c(0))`` at the end, J.
    supplied : float
        ``∫₀ᵀ ė_xᵀF_ext``, J.
    scale : float
        The energy scale, J: the largest change of V_c plus the largest supplied energy.
    """

    max_violation: float
    dissipated: float
    supplied: float
    scale: float
    interval: tuple = (0.0, 0.0)
    relative: float = 0.0

    def to_dict(self):
        return asdict(self)


def passivity_balance(result: SimResult, P: np.ndarray) -> PassivityCheck:
    """Energy balance of Prop. 2 along a trajectory with ``ẋ_d = 0``, on every interval [t₁, t₂]:
    with ``g = V_c − ∫ė_xᵀF_ext`` the violation is ``max_{t₂} [g(t₂) − min_{t₁ ≤ t₂} g(t₁)]`` (O(N))."""
    V = lyapunov_function(result, P)
    S = result.supplied_energy
    g = V - S
    running_min = np.minimum.accumulate(g)
    argmins = np.zeros(g.size, dtype=int)
    best = 0
    for k in range(1, g.size):              # index of the running minimum, for the interval reported
        if g[k] < g[best]:
            best = k
        argmins[k] = best
    rise = g - running_min
    k2 = int(np.argmax(rise))
    scale = max(float(np.ptp(V)) + float(np.max(np.abs(S))), 1e-300)
    t = result.t
    return PassivityCheck(float(rise[k2]), float(-(g[-1] - g[0])), float(S[-1]), scale,
                          (float(t[argmins[k2]]), float(t[k2])), float(rise[k2]) / scale)


@dataclass
class ConvergenceCheck:
    """Final errors relative to their peaks."""

    final_error: float
    max_error: float
    final_torque_error: float
    max_torque_error: float
    error_ratio: float
    torque_error_ratio: float

    def to_dict(self):
        return asdict(self)


def convergence(result: SimResult) -> ConvergenceCheck:
    """How far ``e_x`` and ``z`` have decayed at the end of a simulation."""
    en = np.linalg.norm(result.e, axis=1)
    zn = np.linalg.norm(result.z, axis=1)
    return ConvergenceCheck(float(en[-1]), float(en.max()), float(zn[-1]), float(zn.max()),
                            float(en[-1] / max(en.max(), 1e-300)), float(zn[-1] / max(zn.max(), 1e-300)))
