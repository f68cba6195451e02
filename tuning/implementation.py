r"""The loop as implemented, linearized: sampled data, delay and model error (DESIGN §7).

Reference semantics. The true plant (the model × the ``[plant]`` scales) is linearized at a rest
pose q_eq in ``x = (δq, δq̇, δτ, δτ̇)`` with the motor torque as input:

    δq̈ = M_t⁻¹(δτ − G_t δq),     δτ̈ = K_t B_t⁻¹(δτ_m − δτ) − K_t δq̈,

(``τ = K_t(θ − q)`` measured exactly, as is ``τ̇``). The controller computes ``τ_m`` with the
*model* (M, G = ∂g/∂q, K, B of the model; ``q̈`` and ``q⃛`` from the model's (1)), linearized as
``δτ_m = F x``:

- compensation (6): ``B M⁻¹(δτ − G δq)``;
- impedance (21): ``δτ_d = H_q δq + H_v δq̇`` with ``H_q = G − JᵀK_dJ``, ``H_v = −JᵀD_dJ``, and its
  derivatives through the model's ``δq̈ = M⁻¹(δτ − Gδq)``, ``δq⃛ = M⁻¹(δτ̇ − Gδq̇)``;
- decoupling (11): ``δu = δτ_d + BK⁻¹(δτ̈_d − K_s δż − K_t δz)``; SP (10):
  ``δu = δτ_d + BK⁻¹(−K_s δτ̇ − K_t δz)``.

Continuous time: ``ẋ = (A_p + B_pF)x``, stable iff Hurwitz. Sampled at ``f_s`` with a zero-order
hold: ``(Φ, Γ)`` of the true plant over ``T = 1/f_s``; no delay ``x_{k+1} = (Φ + ΓF)x_k``; one
sample of delay (command computed at t_k applied on ``[t_{k+1}, t_{k+2})``)
``[x_{k+1}; u_{k+1}] = [[Φ, Γ], [F, 0]] [x_k; u_k]``; stable iff the spectral radius is < 1.
With the true plant equal to the model and continuous time this is the loop of
:meth:`flexcert.sim.Decoupling.linearize` (a test pins it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexcert.sim import BUILT_IN_CONTROLLERS, CONTROLLERS, GainSet, InputError, Interval, PlantError, RobotModel, Timing, zero_order_hold

__all__ = ["Interval", "PlantError", "LoopStability", "controller_feedback", "impedance_terms", "feedback_matrix",
           "plant_matrices",
           "implemented_loop", "loop_stability",
           "stable_bands", "bandwidth_limit", "tolerated_plant_error", "PLANT_SCALES", "stability_maps"]


class _NumpyOps:
    """The array operations :func:`feedback_matrix` and :func:`plant_matrices` need, for float arrays; the proof
    of :mod:`flexcert.verify.implemented` passes its own for matrices of balls with derivatives."""

    inverse = staticmethod(np.linalg.inv)
    hstack = staticmethod(np.hstack)
    vstack = staticmethod(np.vstack)


def impedance_terms(G, J, Kd, Dd):
    """``(H_q, H_v) = (G − JᵀK_dJ, −JᵀD_dJ)``: the derivatives of the impedance law (21) at a set point."""
    return G - J.T @ Kd @ J, -(J.T @ Dd @ J)


def feedback_matrix(M, G, Hq, Hv, K, B, Ks, Kt, controller: str, ops=_NumpyOps):
    """``F`` (n × 4n) with ``δτ_m = F x`` from the model's M, G = ∂g/∂q and the impedance terms
    (:func:`impedance_terms`) at the set point (module docstring).

    Written once for every number type: float arrays, or (``ops`` given) the ball matrices with derivatives of
    :mod:`flexcert.verify.implemented`. K, B are the model's joint stiffness and motor inertia (n,), floats.
    """
    n = len(K)
    Minv = ops.inverse(M)
    I, Z = np.eye(n), np.zeros((n, n))
    MG = Minv @ G
    qdd = ops.hstack([-MG, Z, Minv, Z])                     # the model's δq̈
    qddd = ops.hstack([Z, -MG, Z, Minv])                    # the model's δq⃛
    tau, tau_dot = np.hstack([Z, Z, I, Z]), np.hstack([Z, Z, Z, I])
    tau_d = ops.hstack([Hq, Hv, Z, Z])
    tau_d_dot = ops.hstack([Z, Hq, Z, Z]) + Hv @ qdd
    tau_d_ddot = Hq @ qdd + Hv @ qddd
    law = CONTROLLERS.get(controller)
    if law is None:
        raise InputError("controller", f"expected one of {', '.join(CONTROLLERS)}, got {controller!r}")
    BKinv = np.diag(np.asarray(B, dtype=float) / np.asarray(K, dtype=float))
    u = law.law(tau_d, tau_d_dot, tau_d_ddot, tau, tau_dot, Ks, Kt, lambda x: BKinv @ x, lambda G, x: G @ x)
    return u + np.diag(np.asarray(B, dtype=float)) @ qdd    # + the compensation (6), linearized


def plant_matrices(M, G, K_over_B, K, ops=_NumpyOps):
    """``(A_p, B_p)`` of the true plant in (δq, δq̇, δτ, δτ̇) with input δτ_m, from its M, G (n × n) and the
    diagonal matrices ``diag(K/B)`` and ``diag(K)`` of its joint stiffness K and motor inertia B (as
    :func:`feedback_matrix`, for every number type)."""
    n = M.shape[0]
    Minv = ops.inverse(M)
    I, Z = np.eye(n), np.zeros((n, n))
    qdd = ops.hstack([-(Minv @ G), Z, Minv, Z])
    tau = np.hstack([Z, Z, I, Z])
    A = ops.vstack([np.hstack([Z, I, Z, Z]), qdd, np.hstack([Z, Z, Z, I]), -(K_over_B @ tau) - K @ qdd])
    return A, ops.vstack([Z, Z, Z, K_over_B])


def controller_feedback(model: RobotModel, gains: GainSet, controller: str, q_eq) -> np.ndarray:
    """``F`` (n × 4n) with ``δτ_m = F x``, the model-based law linearized at q_eq (module docstring)."""
    q = np.asarray(q_eq, dtype=float)
    M, G, J = model.mass_matrix(q), np.asarray(model.dynamics.gravity_jacobian(q), dtype=float), model.task_jacobian(q)
    Hq, Hv = impedance_terms(G, J, gains.Kd, gains.damping(q))
    return feedback_matrix(M, G, Hq, Hv, model.K, model.B, gains.Ks, gains.Kt, controller)


def _true_plant(model: RobotModel, q: np.ndarray, error: PlantError):
    """``(A_p, B_p)`` of the true plant in (δq, δq̇, δτ, δτ̇) with input δτ_m."""
    plant = error.plant(model)
    M, G = plant.mass_matrix(q), np.asarray(plant.dynamics.gravity_jacobian(q), dtype=float)
    return plant_matrices(M, G, np.diag(plant.K / plant.B), np.diag(plant.K))


def implemented_loop(model: RobotModel, gains: GainSet, controller: str, q_eq, timing: Timing | None = None,
                     error: PlantError | None = None) -> np.ndarray:
    """The linearized closed loop as implemented: continuous ``A_p + B_pF`` (4n) or the discrete map
    (4n without delay, 5n with one sample of delay)."""
    timing, error = timing or Timing(), error or PlantError()
    q = np.asarray(q_eq, dtype=float)
    F = controller_feedback(model, gains, controller, q)
    Ap, Bp = _true_plant(model, q, error)
    if timing.continuous:
        return Ap + Bp @ F
    Phi, Gamma = zero_order_hold(Ap, Bp, timing.period)
    if timing.delay_samples == 0:
        return Phi + Gamma @ F
    n = model.n
    return np.block([[Phi, Gamma], [F, np.zeros((n, n))]])


@dataclass(frozen=True)
class LoopStability:
    """Stability of a linearized implemented loop.

    ``margin`` is ``−max Re λ`` (continuous, 1/s) or ``1 − max |λ|`` (sampled); stable iff > 0.
    """

    stable: bool
    margin: float
    time: str

    def to_dict(self) -> dict:
        return {"stable": self.stable, "margin": self.margin, "time": self.time}


def loop_stability(model, gains, controller, q_eq, timing: Timing | None = None,
                   error: PlantError | None = None) -> LoopStability:
    """Hurwitz (continuous) or Schur (sampled) test of :func:`implemented_loop`, with its margin."""
    timing = timing or Timing()
    ev = np.linalg.eigvals(implemented_loop(model, gains, controller, q_eq, timing, error))
    if timing.continuous:
        margin = float(-ev.real.max())
        return LoopStability(margin > 0, margin, "continuous")
    margin = float(1.0 - np.abs(ev).max())
    return LoopStability(margin > 0, margin, f"{timing.rate_hz:g} Hz, delay {timing.delay_samples}")


def stable_bands(model, make_gains, bandwidths_hz, controller, q_eq, timing=None, error=None,
                 tol: float = 1e-5) -> list[tuple[float, float | None]]:
    """The stable band(s) of impedance bandwidth: intervals ``(lo, hi)`` of the scanned bandwidths
    (``make_gains(bw) -> GainSet``), each edge refined by bisection to ``tol`` relative; ``hi`` is None
    when the band reaches the end of the scan (no upper limit found)."""
    bws = np.asarray(bandwidths_hz, dtype=float)

    def stable(bw):
        return loop_stability(model, make_gains(bw), controller, q_eq, timing, error).stable

    flags = [stable(b) for b in bws]
    bands, start = [], None
    for i, ok in enumerate(flags):
        if ok and start is None:
            start = float(bws[0]) if i == 0 else _edge(stable, bws[i - 1], bws[i], tol)
        if not ok and start is not None:
            bands.append((start, _edge(stable, bws[i - 1], bws[i], tol)))
            start = None
    if start is not None:
        bands.append((start, None))
    return bands


def _edge(stable, a: float, b: float, tol: float) -> float:
    """Bisection between a and b (stability differs there) to the crossing."""
    sa = stable(a)
    a, b = float(a), float(b)
    while b - a > tol * b:
        mid = 0.5 * (a + b)
        if stable(mid) == sa:
            a = mid
        else:
            b = mid
    return 0.5 * (a + b)


#: the top of the impedance bandwidth scans (Hz): a limit "none" means stable up to here
BANDWIDTH_SCAN_HZ = 500.0


def bandwidth_limit(model, make_gains, controller, q_eq, timing=None, error=None, start_hz: float = 0.5,
                    stop_hz: float = BANDWIDTH_SCAN_HZ, points: int = 200) -> float | None:
    """The upper end of the stable band containing ``start_hz`` (None: stable up to ``stop_hz``)."""
    bws = np.geomspace(start_hz, stop_hz, points)
    for lo, hi in stable_bands(model, make_gains, bws, controller, q_eq, timing, error):
        if lo <= start_hz * (1 + 1e-9):
            return hi
    return 0.0


#: the [plant] scales whose stable range :func:`tolerated_plant_error` reports
PLANT_SCALES = ("stiffness_scale", "motor_inertia_scale", "link_mass_scale")


def tolerated_plant_error(model, gains, controller, q_eq, timing=None, low: float = 0.2, high: float = 5.0,
                          tol: float = 1e-4) -> dict:
    """For each ``[plant]`` scale (all joints together), the range around 1 over which the given gains
    keep the linearized implemented loop stable: ``{"low": lo, "high": hi, "stable_at_model": bool}``
    (bisection; an end is None when the loop is still stable at ``low`` or ``high``; both None when the
    loop is unstable with the model itself)."""
    def stable(name, s):
        return loop_stability(model, gains, controller, q_eq, timing, PlantError(**{name: s})).stable

    out = {}
    for name in PLANT_SCALES:
        if not stable(name, 1.0):
            out[name] = {"low": None, "high": None, "stable_at_model": False}
            continue
        ends = []
        for far in (low, high):
            if stable(name, far):
                ends.append(None)
                continue
            a, b = 1.0, far
            while abs(b - a) > tol * max(abs(a), abs(b)):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if stable(name, mid) else (a, mid)
            ends.append(a)
        out[name] = {"low": ends[0], "high": ends[1], "stable_at_model": True}
    return out


def stability_maps(model, make_gains, q_eq, bandwidths_hz, rates_hz, stiffness_scales, timing=None,
                   delay_samples: int = 1) -> dict:
    """Stability margins of both controllers on two grids (DESIGN §7 maps):
    impedance bandwidth × control rate (with ``delay_samples``), and impedance bandwidth × stiffness
    error (``true K = model K × scale``, at ``timing``). Margins as :class:`LoopStability` (> 0 stable;
    1 − spectral radius when sampled, −max Re λ in 1/s when continuous)."""
    bws = np.asarray(bandwidths_hz, dtype=float)
    out = {"bandwidth_hz": bws.tolist(), "rate_hz": np.asarray(rates_hz, float).tolist(),
           "stiffness_scale": np.asarray(stiffness_scales, float).tolist(), "delay_samples": int(delay_samples),
           "timing": "continuous" if (timing is None or timing.continuous) else
           f"{timing.rate_hz:g} Hz, delay {timing.delay_samples}", "maps": {}}
    for controller in BUILT_IN_CONTROLLERS:             # the paper's two laws
        by_rate = [[loop_stability(model, make_gains(b), controller, q_eq, Timing(float(r), delay_samples)).margin
                    for b in bws] for r in out["rate_hz"]]
        by_k = [[loop_stability(model, make_gains(b), controller, q_eq, timing, PlantError(stiffness_scale=float(s))).margin
                 for b in bws] for s in out["stiffness_scale"]]
        out["maps"][controller] = {"by_rate": by_rate, "by_stiffness": by_k}
    return out
