"""The controller of the paper: impedance law (21) and the torque controllers (10), (11).

Equations (paper numbering; docs/theory.md gives the corrected forms):

- compensation (6): ``τ_m = u + B M⁻¹(τ + τ_ext − C q̇ − g)``, which turns the
  torque dynamics (5) into ``B K⁻¹ τ̈ + τ = u`` (8, corrected: second derivative);
- singular perturbation (10): ``u = τ_d + B K⁻¹(−K_s τ̇ − K_t z)``;
- decoupling (11): ``u = τ_d + B K⁻¹(τ̈_d − K_s ż − K_t z)``, giving (13)
  ``z̈ + K_s ż + (K_t + K B⁻¹) z = 0`` exactly;
- impedance law (21): ``τ_d = g + Jᵀ(Λ ẍ_d + μ ẋ_d − D_d ė − K_d e)``, computed
  as ``g + M q̈_r + C q̇_r − Jᵀ(D_d ė + K_d e)`` with ``q̇_r = J⁻¹ẋ_d`` and
  ``q̈_r = J⁻¹(ẍ_d − J̇ q̇_r)``, which is the same by (18).

The decoupling controller needs ``τ̇_d`` and ``τ̈_d``. They are the first two
time derivatives of ``τ_d(q(t), q̇(t), t)`` and need ``q̈`` (from (1)) and
``q⃛`` (its time derivative, which uses ``τ̇`` and ``τ̇_ext``). flexcert
computes them with fourth-order central differences of smooth functions of
one variable along the Taylor arc of the motion (:func:`desired_torque_jet`);
:func:`desired_torque_jet_error` measures their error.
"""

from __future__ import annotations

import numpy as np

from . import autodiff
from .gains import GainSet
from .robots import RobotModel
from .errors import InputError
from .settings import JET_METHODS, current_settings
from .task import solve_jacobian
from .torque_jet import TorqueJet

__all__ = [
    "desired_torque",
    "desired_torque_batch",
    "external_torque",
    "compensation",
    "torque_loop_matrix",
    "desired_torque_jet",
    "desired_torque_jet_error",
    "JET_METHODS",
    "jet_method",
]

#: steps of the central differences, in units of the motion's time scale
_STEP_ACCEL = 1e-3
_STEP_TORQUE = 4e-3


def desired_torque(robot: RobotModel, gains: GainSet, q: np.ndarray, v: np.ndarray, xd_jet: np.ndarray,
                   constant_target: bool = False) -> np.ndarray:
    """Desired torque ``τ_d`` of the impedance law (21).

    Parameters
    ----------
    robot : RobotModel
    gains : GainSet
    q, v : ndarray
        Link position and velocity.
    xd_jet : ndarray (≥3, m)
        ``x_d, ẋ_d, ẍ_d`` (rows).
    constant_target : bool
        Skip the tracking terms (``ẋ_d = ẍ_d = 0``).

    Returns
    -------
    ndarray (n,)
    """
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    return desired_torque_batch(robot, gains, q[None], v[None], np.asarray(xd_jet)[None, :3], constant_target)[0]


def desired_torque_batch(robot: RobotModel, gains: GainSet, qs: np.ndarray, vs: np.ndarray, xd_jets: np.ndarray,
                         constant_target: bool = False) -> np.ndarray:
    """:func:`desired_torque` (21) at many states at once: ``qs, vs`` (P, n), ``xd_jets`` (P, 3, m)."""
    tracking = not constant_target
    terms = robot.dynamics_terms_batch(qs, vs, full=tracking)
    J = terms.J
    e = robot.task_error(terms.x, xd_jets[:, 0])
    edot = np.einsum("pij,pj->pi", J, vs) - xd_jets[:, 1]
    D = gains.damping_batch(qs)
    wrench = (edot @ D.T if D.ndim == 2 else np.einsum("pij,pj->pi", D, edot)) + e @ gains.Kd.T
    tau_d = terms.g - np.einsum("pji,pj->pi", J, wrench)
    if tracking:
        qr_dot = solve_jacobian(J, xd_jets[:, 1][..., None])[..., 0]
        qr_ddot = solve_jacobian(J, (xd_jets[:, 2] - np.einsum("pij,pj->pi", terms.Jdot, qr_dot))[..., None])[..., 0]
        tau_d = tau_d + np.einsum("pij,pj->pi", terms.M, qr_ddot) + np.einsum("pij,pj->pi", terms.C, qr_dot)
    return tau_d


def external_torque(robot: RobotModel, force, t: float, q: np.ndarray, v: np.ndarray):
    """``τ_ext = Jᵀ F_ext`` (16) and ``F_ext`` for a task-space force model."""
    if not getattr(force, "present", False):
        zero = np.zeros(robot.n)
        return zero, np.zeros(robot.task_dim)
    x, J, _ = robot.kinematics(q)
    F = np.asarray(force.force(t, x, J @ v), dtype=float)
    return J.T @ F, F


def compensation(robot: RobotModel, q, v, tau, tau_ext, qddot=None) -> np.ndarray:
    """Compensation term of (6): ``B M⁻¹(τ + τ_ext − C q̇ − g) = B q̈``."""
    if qddot is None:
        qddot = robot.forward_dynamics(q, v, tau + tau_ext)
    return robot.B * qddot


def torque_loop_matrix(robot: RobotModel, gains: GainSet) -> np.ndarray:
    """System matrix A of the torque-error dynamics (13) in ``w = (z, ż)``.

    ``A = [[0, I], [−(K_t + K B⁻¹), −K_s]]`` (docs/theory.md §2-4; the paper's §V-A prints
    the two lower blocks swapped).
    """
    n = robot.n
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -(gains.Kt + np.diag(robot.K / robot.B))
    A[n:, n:] = -gains.Ks
    return A


def jet_method() -> str:
    """The jet method in force (:func:`flexcert.sim.settings`; ``auto`` unless configured): ``auto`` (exact where
    :func:`flexcert.sim.autodiff.jet_support` allows, else differences), ``exact`` or ``differences``."""
    return current_settings().jets


def _time_scale(*rates: float) -> float:
    return 1.0 / max(1.0, *rates)


def desired_torque_jet(robot: RobotModel, gains: GainSet, trajectory, force, t: float, q: np.ndarray,
                       v: np.ndarray, tau: np.ndarray, tau_dot: np.ndarray, step_scale: float = 1.0,
                       method: str | None = None) -> TorqueJet:
    """``τ_d``, ``τ̇_d`` and ``τ̈_d`` of (21) along the motion, for the decoupling controller (11).

    Exact jets (``method`` ``auto`` or ``exact``, the default from :func:`jet_method`) come from
    automatic differentiation, :func:`flexcert.sim.autodiff.exact_torque_jet`, wherever
    :func:`~flexcert.sim.autodiff.jet_support` allows; ``exact`` raises where it does not, ``auto``
    falls back to the differences below (``TorqueJet.backend`` says which ran).

    Differences: with ``q̈`` from (1), ``q⃛`` comes from the model's analytic ABA
    derivatives when it has them (URDF, no external force), else it is the
    derivative at ``s = 0`` of ``s ↦ q̈(q + q̇s + q̈s²/2, q̇ + q̈s, τ + τ̇s, t + s)``; then ``τ̇_d`` and
    ``τ̈_d`` are the first two derivatives at ``s = 0`` of
    ``s ↦ τ_d(q(s), q̇(s), x_d(s))`` on the cubic Taylor arc
    ``q(s) = q + q̇s + q̈s²/2 + q⃛s³/6`` and the quartic Taylor polynomial
    ``x_d(s)`` of the trajectory at t (from its exact jet). The arcs agree with the true motion
    to the order that the derivative needs, so the results are exact up to
    the difference error: fourth-order central differences with a step
    proportional to the time scale of the motion (see
    :func:`desired_torque_jet_error` for the measured error).

    Parameters
    ----------
    robot, gains
    trajectory : object with ``jet(t)`` and ``constant``
    force : external force model
    t : float
    q, v, tau, tau_dot : ndarray
        Link position and velocity, joint torque and its rate (``τ̇ = K(θ̇ − q̇)``).
    step_scale : float
        Multiplies the difference steps (used to measure the error).

    A dynamics backend with exact jets (``robot.dynamics.torque_jet`` returning a
    :class:`TorqueJet`) is used instead of the differences (``step`` is then 0).
    """
    method = jet_method() if method is None else method
    if method != "differences" and step_scale == 1.0:
        exact = robot.dynamics.torque_jet(gains, trajectory, force, t, q, v, tau, tau_dot)
        if exact is not None:
            return exact
        jet = autodiff.exact_torque_jet(robot, gains, trajectory, force, t, q, v, tau, tau_dot)
        if jet is not None:
            return jet
        if method == "exact":
            raise InputError("jets", "no exact jets here: " + str(autodiff.jet_support(robot, gains, force)))
    constant = bool(getattr(trajectory, "constant", False))
    has_force = bool(getattr(force, "present", False))
    tau_ext, F_ext = external_torque(robot, force, t, q, v)
    qdd = robot.forward_dynamics(q, v, tau + tau_ext)

    rate_force = float(getattr(force, "rate", 0.0))
    rate_traj = float(getattr(trajectory, "rate", 0.0))
    vmax = float(np.max(np.abs(v))) if v.size else 0.0
    accel_rate = float(np.sqrt(np.max(np.abs(qdd))))
    qddd = None if has_force else robot.forward_dynamics_rate(q, v, tau + tau_ext, qdd, tau_dot)
    if qddd is None:
        # q⃛ as the derivative of q̈ along the quadratic arc (the force may depend on the state)
        def accel(s):
            qs = q + v * s + 0.5 * qdd * s * s
            vs = v + qdd * s
            ext = external_torque(robot, force, t + s, qs, vs)[0] if has_force else tau_ext
            return robot.forward_dynamics(qs, vs, tau + tau_dot * s + ext)

        h = step_scale * _STEP_ACCEL * _time_scale(vmax, accel_rate, rate_force, rate_traj)
        qddd = (accel(-2 * h) - 8 * accel(-h) + 8 * accel(h) - accel(2 * h)) / (12 * h)

    xd = trajectory.jet(t)  # x_d, ẋ_d, ẍ_d, x_d⁽³⁾, x_d⁽⁴⁾ (exact)
    H = step_scale * _STEP_TORQUE * _time_scale(vmax, accel_rate, float(np.cbrt(np.max(np.abs(qddd)))),
                                                rate_force, rate_traj)
    # the five stencil points s = 0, H, −H, 2H, −2H in one batch; the desired trajectory enters through its
    # Taylor polynomial at t, exact to the order that τ̈_d needs (this is why x_d must be C⁴), and smooth even
    # where x_d⁽⁵⁾ jumps
    s = np.array([0.0, H, -H, 2 * H, -2 * H])[:, None]
    qs = q + s * (v + s * (0.5 * qdd + s * qddd / 6.0))
    vs = v + s * (qdd + 0.5 * s * qddd)
    xs = np.stack([xd[0] + s * (xd[1] + s * (xd[2] / 2 + s * (xd[3] / 6 + s * xd[4] / 24))),
                   xd[1] + s * (xd[2] + s * (xd[3] / 2 + s * xd[4] / 6)),
                   xd[2] + s * (xd[3] + s * xd[4] / 2)], axis=1)
    f0, fp1, fm1, fp2, fm2 = desired_torque_batch(robot, gains, qs, vs, xs, constant)
    d1 = (fm2 - 8 * fm1 + 8 * fp1 - fp2) / (12 * H)
    d2 = (-fm2 + 16 * fm1 - 30 * f0 + 16 * fp1 - fp2) / (12 * H * H)
    return TorqueJet(f0, d1, d2, qdd, qddd, tau_ext, F_ext, H)


def desired_torque_jet_error(robot: RobotModel, gains: GainSet, trajectory, force, t, q, v, tau, tau_dot) -> dict:
    """Measured error of :func:`desired_torque_jet` at one state.

    Compares the jet at the default steps with the jet at half the steps; for
    fourth-order differences the error at the default step is about
    ``16/15`` of that difference (Richardson), plus round-off.

    Returns
    -------
    dict
        ``tau_d_dot`` and ``tau_d_ddot``: estimated absolute errors (max norm),
        and ``relative_*``: the same divided by the size of the derivative.
    """
    a = desired_torque_jet(robot, gains, trajectory, force, t, q, v, tau, tau_dot, method="differences")
    b = desired_torque_jet(robot, gains, trajectory, force, t, q, v, tau, tau_dot, step_scale=0.5,
                           method="differences")
    err1 = 16 / 15 * float(np.max(np.abs(a.tau_d_dot - b.tau_d_dot)))
    err2 = 16 / 15 * float(np.max(np.abs(a.tau_d_ddot - b.tau_d_ddot)))
    s1 = max(float(np.max(np.abs(b.tau_d_dot))), 1e-300)
    s2 = max(float(np.max(np.abs(b.tau_d_ddot))), 1e-300)
    return {"tau_d_dot": err1, "tau_d_ddot": err2, "relative_tau_d_dot": err1 / s1, "relative_tau_d_ddot": err2 / s2}
