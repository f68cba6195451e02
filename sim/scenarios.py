"""Desired trajectories, external forces and simulation scenarios.

The decoupling controller (11) needs ``τ̈_d``, and ``τ_d`` (21) contains
``ẍ_d``, so a desired trajectory must be C⁴ (docs/theory.md, errata); every
trajectory here gives ``x_d`` and its first four derivatives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

__all__ = [
    "ConstantTarget",
    "RestToRest",
    "Sinusoid",
    "NoForce",
    "ConstantForce",
    "SmoothRandomForce",
    "PassiveWall",
    "ForcePulse",
    "Scenario",
    "own_twin",
]


def own_twin(trajectory, name: str):
    """The trajectory's ``name`` (``expression``, ``jets``) when it is the twin of its own ``jet``: defined by the
    class that defines ``jet`` or by one below it; None otherwise (a subclass that overrides ``jet`` alone would
    inherit its parent's twin, of another trajectory)."""
    mro = type(trajectory).__mro__
    defines = lambda attr: next((k for k, c in enumerate(mro) if attr in vars(c)), None)     # noqa: E731
    twin, jet = defines(name), defines("jet")
    if twin is None or (jet is not None and twin > jet):
        return None
    return getattr(trajectory, name, None)


class ConstantTarget:
    """Constant ``x_d`` (a step when it differs from the initial pose)."""

    constant = True
    rate = 0.0

    def __init__(self, target):
        self.target = np.asarray(target, dtype=float).reshape(-1)

    def jet(self, t: float) -> np.ndarray:
        """``x_d`` and its derivatives at ``t``: shape (5, m)."""
        out = np.zeros((5, self.target.size))
        out[0] = self.target
        return out

    def expression(self, ca, t):
        """:meth:`jet` as a CasADi expression of ``t``: the (5, m) jet by rows, as ``jet(t).ravel()``."""
        return ca.vertcat(ca.DM(self.target), ca.DM.zeros(4 * self.target.size))

    def jets(self, times) -> np.ndarray:
        """:meth:`jet` at each of ``times``: shape (P, 5, m)."""
        out = np.zeros((len(times), 5, self.target.size))
        out[:, 0] = self.target
        return out


class RestToRest:
    """Rest-to-rest motion from ``start`` to ``goal`` in ``duration`` seconds.

    Uses the degree-9 polynomial ``s(τ) = 126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹``
    whose first four derivatives vanish at both ends, so ``x_d ∈ C⁴``.
    """

    constant = False
    _c = np.array([126.0, -420.0, 540.0, -315.0, 70.0])
    _p = np.array([5, 6, 7, 8, 9])

    def __init__(self, start, goal, duration: float, t0: float = 0.0):
        self.start = np.asarray(start, dtype=float).reshape(-1)
        self.goal = np.asarray(goal, dtype=float).reshape(-1)
        if not duration > 0:
            raise InputError("duration", "expected a positive duration")
        self.T, self.t0 = float(duration), float(t0)
        self.rate = 1.0 / self.T
        # coefficients and powers of the k-th derivative of s, scaled by 1/T^k
        coef, pw = self._c.copy(), self._p.astype(float)
        rows = []
        for k in range(5):
            rows.append((coef / self.T ** k, pw.copy()))
            coef, pw = coef * pw, pw - 1
        self._coef = np.array([c for c, _ in rows])          # (5, 5): derivative k, term j
        self._pow = np.array([p for _, p in rows])
        self._step = self.goal - self.start

    def _s(self, tau):
        if tau <= 0.0:
            return np.zeros(5)
        if tau >= 1.0:
            out = np.zeros(5)
            out[0] = 1.0
            return out
        return (self._coef * tau ** self._pow).sum(axis=1)

    def jet(self, t):
        out = self._s((t - self.t0) / self.T)[:, None] * self._step
        out[0] += self.start
        return out

    def expression(self, ca, t):
        """:meth:`jet` as a CasADi expression of ``t`` (the same polynomial, held at 0 before the start and at the
        goal after the end): the (5, m) jet by rows, as ``jet(t).ravel()``."""
        tau = (t - self.t0) / self.T
        rows = []
        for k in range(5):
            powers, coefficients = self._pow[k].astype(int), self._coef[k]
            s = 0.0                                     # Horner: Σ_j c_j τ^p_j, p_j = p_0 + j
            for c in coefficients[::-1]:
                s = s * tau + float(c)
            s = s * tau ** int(powers[0])
            rows.append(ca.if_else(tau <= 0, 0.0, ca.if_else(tau >= 1, 1.0 if k == 0 else 0.0, s)))
        step = ca.DM(self._step)
        return ca.vertcat(ca.DM(self.start) + rows[0] * step, *[r * step for r in rows[1:]])

    def jets(self, times) -> np.ndarray:
        """:meth:`jet` at each of ``times``: shape (P, 5, m)."""
        tau = (np.asarray(times, dtype=float) - self.t0) / self.T
        inside = np.clip(tau, 0.0, 1.0)
        s = (self._coef[None] * inside[:, None, None] ** self._pow[None]).sum(axis=2)              # (P, 5)
        s[tau <= 0.0] = 0.0
        s[tau >= 1.0] = 0.0
        s[tau >= 1.0, 0] = 1.0
        out = s[:, :, None] * self._step
        out[:, 0] += self.start
        return out


class Sinusoid:
    """``x_d(t) = center + amplitude ⊙ sin(ω t + phase)`` (C^∞)."""

    constant = False

    def __init__(self, center, amplitude, frequency_hz, phase=0.0):
        self.center = np.asarray(center, dtype=float).reshape(-1)
        self.amplitude = np.broadcast_to(np.asarray(amplitude, dtype=float), self.center.shape).copy()
        self.omega = 2 * math.pi * np.broadcast_to(np.asarray(frequency_hz, dtype=float), self.center.shape)
        self.phase = np.broadcast_to(np.asarray(phase, dtype=float), self.center.shape)
        self.rate = float(np.max(self.omega))

    def jet(self, t):
        arg = self.omega * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        w, a = self.omega, self.amplitude
        return np.array([self.center + a * s, a * w * c, -a * w ** 2 * s, -a * w ** 3 * c, a * w ** 4 * s])

    def expression(self, ca, t):
        """:meth:`jet` as a CasADi expression of ``t``: the (5, m) jet by rows, as ``jet(t).ravel()``."""
        arg = ca.DM(self.omega) * t + ca.DM(self.phase)
        s, c = ca.sin(arg), ca.cos(arg)
        w, a = ca.DM(self.omega), ca.DM(self.amplitude)
        return ca.vertcat(ca.DM(self.center) + a * s, a * w * c, -a * w ** 2 * s, -a * w ** 3 * c, a * w ** 4 * s)

    def jets(self, times) -> np.ndarray:
        """:meth:`jet` at each of ``times``: shape (P, 5, m)."""
        arg = self.omega * np.asarray(times, dtype=float)[:, None] + self.phase
        s, c = np.sin(arg), np.cos(arg)
        w, a = self.omega, self.amplitude
        return np.stack([self.center + a * s, a * w * c, -a * w ** 2 * s, -a * w ** 3 * c, a * w ** 4 * s], axis=1)


class NoForce:
    """``F_ext = 0``."""

    present = False
    expression_kind = "none"
    rate = 0.0

    def force(self, t, x, xdot):
        return np.zeros_like(x)

    def energy(self, x):
        return 0.0


class ConstantForce:
    """A constant task-space force (for example a payload)."""

    present = True
    expression_kind = "time"           # its symbolic twin: F given at each time (DESIGN §17)
    rate = 0.0

    def __init__(self, value):
        self.value = np.asarray(value, dtype=float).reshape(-1)

    def force(self, t, x, xdot):
        return self.value.copy()

    def energy(self, x):
        return 0.0


class SmoothRandomForce:
    """A smooth random task-space force: a sum of sinusoids with random amplitudes and phases.

    ``F_i(t) = Σ_k a_ik sin(2π f_ik t + φ_ik)``, C^∞ with known derivatives.

    Parameters
    ----------
    dim : int
        Task dimension.
    amplitude : float
        Scale of each component (N or N m).
    max_frequency_hz : float
    seed : int
    components : int
    """

    present = True
    expression_kind = "time"

    def __init__(self, dim: int, amplitude: float = 5.0, max_frequency_hz: float = 2.0, seed: int = 0, components: int = 3):
        rng = np.random.default_rng(seed)
        self.a = amplitude * rng.uniform(-1, 1, size=(dim, components)) / math.sqrt(components)
        self.w = 2 * math.pi * rng.uniform(0.1, max_frequency_hz, size=(dim, components))
        self.phi = rng.uniform(0, 2 * math.pi, size=(dim, components))
        self.rate = float(self.w.max())

    def force(self, t, x, xdot):
        return np.sum(self.a * np.sin(self.w * t + self.phi), axis=1)

    def derivative(self, t):
        """``Ḟ_ext(t)``."""
        return np.sum(self.a * self.w * np.cos(self.w * t + self.phi), axis=1)

    def energy(self, x):
        return 0.0


class PassiveWall:
    """A task-space wall that pushes back only when penetrated.

    With unit normal ``n`` and the wall at ``n·x = offset``, the penetration is
    ``δ = offset − n·x``. The force on the robot is the Hunt–Crossley law on a
    smoothed penetration ``s(δ)``: ``F = n · max(0, s(δ) (k + λ δ̇))``, with
    ``s = δ²/(2δ₀)`` for ``0 < δ < δ₀`` and ``δ − δ₀/2`` beyond, zero for ``δ ≤ 0``.
    The onset is C¹ in the state (``s(0) = s'(0) = 0``), so the difference stencils of
    τ̇_d, τ̈_d see a smooth force; with ``onset = 0`` it is the plain ``δ(k + λδ̇)``
    (C⁰). Passive with storage ``E(δ) = ∫₀^δ k s``: the power the robot puts into the
    wall, ``−ẋ·F = δ̇ s (k + λδ̇)``, is at least ``dE/dt = k s δ̇``.

    Parameters
    ----------
    normal : sequence of float
        Wall normal, pointing out of the wall (task coordinates).
    offset : float
        Wall position along the normal.
    stiffness : float
        k, N/m.
    damping : float
        λ, N s/m² (Hunt–Crossley damping per unit penetration).
    onset : float
        δ₀, m: the penetration over which the contact force is blended in (C¹ onset).
    """

    present = True
    expression_kind = "wall"           # a force of the state: its expression below
    rate = 0.0

    def __init__(self, normal, offset: float, stiffness: float, damping: float = 0.0, onset: float = 1e-4):
        nrm = np.asarray(normal, dtype=float).reshape(-1)
        if not np.linalg.norm(nrm) > 0:
            raise InputError("normal", "expected a non-zero vector")
        if not stiffness > 0:
            raise InputError("stiffness", "expected a positive number")
        if not damping >= 0:
            raise InputError("damping", "expected a number >= 0")
        if not onset >= 0:
            raise InputError("onset", "expected a number >= 0")
        self.normal = nrm / np.linalg.norm(nrm)
        self.offset, self.k, self.lam, self.onset = float(offset), float(stiffness), float(damping), float(onset)

    def _smoothed(self, delta: float) -> float:
        d0 = self.onset
        return delta ** 2 / (2 * d0) if delta < d0 else delta - 0.5 * d0

    def penetration(self, x):
        return self.offset - float(self.normal @ x)

    def expression_parameters(self) -> np.ndarray:
        """The numbers :meth:`force_expression` takes: ``(normal, offset, k, λ, δ₀)``."""
        return np.concatenate([self.normal, [self.offset, self.k, self.lam, self.onset]])

    @staticmethod
    def force_expression(ca, x, xdot, parameters):
        """:meth:`force` as a CasADi expression of x, ẋ and :meth:`expression_parameters` (piecewise by
        ``if_else``): the wall's symbolic twin, in the compiled loops and the exact jets."""
        m = parameters.numel() - 4
        normal, offset, k, lam, onset = (parameters[:m], parameters[m], parameters[m + 1], parameters[m + 2],
                                         parameters[m + 3])
        delta = offset - ca.dot(normal, x)
        ddelta = -ca.dot(normal, xdot)
        smooth = ca.if_else(delta < onset, delta ** 2 / (2 * ca.fmax(onset, 1e-300)), delta - 0.5 * onset)
        smooth = ca.if_else(delta > 0, smooth, 0)
        return normal * ca.fmax(0, smooth * (k + lam * ddelta))

    def force(self, t, x, xdot):
        delta = self.penetration(x)
        if delta <= 0:
            return np.zeros_like(x, dtype=float)
        ddelta = -float(self.normal @ xdot)
        return self.normal * max(0.0, self._smoothed(delta) * (self.k + self.lam * ddelta))

    def energy(self, x):
        """Energy stored in the wall, ``E(δ) = ∫₀^δ k s``: ``kδ³/(6δ₀)`` below δ₀, then
        ``k((δ − δ₀/2)²/2 + δ₀²/24)`` (``½kδ²`` for ``onset = 0``)."""
        delta, d0 = self.penetration(x), self.onset
        if delta <= 0:
            return 0.0
        if delta < d0:
            return self.k * delta ** 3 / (6 * d0)
        return self.k * (0.5 * (delta - 0.5 * d0) ** 2 + d0 ** 2 / 24)


class ForcePulse:
    """A task-space force pulse: ``F(t) = value · s(t)``, zero outside ``[start, start + duration]``.

    ``s`` rises from 0 to 1 over ``ramp`` seconds with the degree-9 polynomial of
    :class:`RestToRest` and falls back the same way at the end, so ``F`` is C⁴ in time
    (the decoupling controller's τ̈_d sees a smooth force). ``ramp`` is at most half the
    duration.

    Parameters
    ----------
    value : sequence of float
        The force at the plateau (task coordinates, N or N m).
    start, duration, ramp : float
        Seconds.
    """

    present = True
    expression_kind = "time"

    def __init__(self, value, start: float, duration: float, ramp: float = 0.02):
        self.value = np.asarray(value, dtype=float).reshape(-1)
        if not np.all(np.isfinite(self.value)):
            raise InputError("value", "expected finite numbers")
        for name, val in (("start", start), ("duration", duration), ("ramp", ramp)):
            if not (math.isfinite(val) and val >= 0):
                raise InputError(name, f"expected a finite number >= 0, got {val!r}")
        if not duration > 0 or not ramp > 0:
            raise InputError("duration" if not duration > 0 else "ramp", "expected a positive number of seconds")
        self.start, self.duration = float(start), float(duration)
        self.ramp = min(float(ramp), 0.5 * self.duration)
        self._rise = RestToRest([0.0], [1.0], self.ramp, self.start)
        self._fall = RestToRest([0.0], [1.0], self.ramp, self.start + self.duration - self.ramp)
        self.rate = 1.0 / self.ramp

    def profile(self, t: float) -> float:
        """``s(t)`` ∈ [0, 1]."""
        return float(self._rise.jet(t)[0, 0] - self._fall.jet(t)[0, 0])

    def force(self, t, x, xdot):
        return self.value * self.profile(t)

    def derivative(self, t):
        """``Ḟ_ext(t)``."""
        return self.value * float(self._rise.jet(t)[1, 0] - self._fall.jet(t)[1, 0])

    def energy(self, x):
        return 0.0


@dataclass
class Scenario:
    """What to simulate.

    Parameters
    ----------
    trajectory : ConstantTarget, RestToRest or Sinusoid
        The desired task trajectory ``x_d(t)``.
    q0 : ndarray
        Initial link position.
    duration : float
        Simulated time, s.
    force : object, optional
        External force model (``NoForce`` by default).
    v0 : ndarray, optional
        Initial link velocity (default 0).
    theta0, theta_dot0 : ndarray, optional
        Initial motor position and velocity. By default the joint torque is
        at static equilibrium, ``τ(0) = g(q0)`` (``θ0 = q0 + K⁻¹ g(q0)``),
        and ``θ̇0 = q̇0``.
    samples : int
        Number of output samples (uniform in time).
    torque_offset : ndarray, optional
        Initial joint torque offset: ``τ(0) = g(q0) + torque_offset`` (with the plant's g and K,
        ``θ0 = q0 + K⁻¹(g(q0) + torque_offset)``). At rest on a set-point target this is the
        initial torque error z(0). Not used when ``theta0`` is given.
    """

    trajectory: object
    q0: np.ndarray
    duration: float
    force: object = field(default_factory=NoForce)
    v0: np.ndarray | None = None
    theta0: np.ndarray | None = None
    theta_dot0: np.ndarray | None = None
    samples: int = 601
    torque_offset: np.ndarray | None = None

    def __post_init__(self):
        self.q0 = np.asarray(self.q0, dtype=float).reshape(-1)
        if not np.all(np.isfinite(self.q0)):
            raise InputError("q0", "expected finite numbers")
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise InputError("duration", "expected a positive number of seconds")
        if int(self.samples) < 2:
            raise InputError("samples", "expected at least 2 output samples")
        self.samples = int(self.samples)
        if self.torque_offset is not None:
            self.torque_offset = np.asarray(self.torque_offset, dtype=float).reshape(-1)
            if not np.all(np.isfinite(self.torque_offset)):
                raise InputError("torque_offset", "expected finite numbers")
