"""The torque controllers as objects: the :class:`Controller` protocol and the ``CONTROLLERS`` registry.

A controller holds its own *model* of the robot (a :class:`~flexcert.sim.robots.FlexiblePlant`),
its gains and its timing. It reads a :class:`Measurement` of the true plant and
returns the motor torque ``τ_m`` of (6) with (10) or (11); everything it
computes (``τ_d``, its derivatives, ``q̈``) comes from its model, so a plant
that differs from the model is simulated as it is. ``linearize(q_eq)`` gives
the loop linearized at a rest pose (docs/theory.md §5).

A new torque law is a class with a ``name`` registered in :data:`CONTROLLERS`;
:func:`make_controller` builds one by name. Each law is written once, in its class's :meth:`law`, for every
number type: the numeric output here, the compiled closed loop (:mod:`flexcert.sim.closed_loop`, CasADi SX), the
linearized rows of :meth:`linearize` and the feedback of the implemented loop
(:func:`flexcert.tuning.feedback_matrix`, float and ball matrices) all call it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .control import compensation, desired_torque, desired_torque_jet, external_torque
from .errors import InputError
from .gains import GainSet
from .plant import RobotModel
from .timing import Timing

__all__ = ["Measurement", "ControlOutput", "Controller", "Decoupling", "SingularPerturbation", "CONTROLLERS",
           "BUILT_IN_CONTROLLERS",
           "make_controller", "output_is_law", "has_cascade_certificate",
           "singular_perturbation_torque_control", "decoupling_torque_control"]


@dataclass(frozen=True)
class Measurement:
    """What the controller reads at time t: link position and velocity, joint torque and its rate."""

    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    tau_dot: np.ndarray


@dataclass(frozen=True)
class ControlOutput:
    """The command and what the controller's model said on the way.

    Attributes
    ----------
    tau_m : ndarray (n,)
        Motor torque (6).
    tau_ext, F_ext : ndarray
        External torque and task force as the controller measured them.
    qddot : ndarray (n,)
        The model's link acceleration (used by the compensation).
    tau_d : ndarray (n,) or None
        The desired torque (21) of the law at the measured ``(q, q̇)``, when the law has it (the sampled-data
        simulator's divergence check reuses it instead of evaluating (21) again).
    """

    tau_m: np.ndarray
    tau_ext: np.ndarray
    F_ext: np.ndarray
    qddot: np.ndarray
    tau_d: np.ndarray | None = None


@runtime_checkable
class Controller(Protocol):
    """A torque controller after the compensation (6): ``model``, ``gains``, ``timing``, ``output``, ``linearize``."""

    name: str
    model: object
    gains: GainSet
    timing: Timing

    def output(self, t: float, measurement: Measurement, scenario) -> ControlOutput: ...

    def linearize(self, q_eq) -> np.ndarray: ...


class _TorqueController:
    """Shared part of (10) and (11): the model, the gains, the timing and the linearized link side.

    A subclass gives its ``name``, ``needs_jets`` (whether its law reads τ̇_d and τ̈_d) and :meth:`law`."""

    name = "controller"
    #: the law's equation in the paper, for the certificate's and the report's wording
    equation = ""
    needs_jets = False

    @staticmethod
    def law(tau_d, tau_d_dot, tau_d_ddot, tau, tau_dot, Ks, Kt, scale, mul):  # pragma: no cover - abstract
        """The new input ``u`` of the law, for any number type: ``scale(x)`` applies ``BK⁻¹`` (the model's motor
        inertia over its stiffness) and ``mul(G, x)`` a gain matrix; ``tau_d_dot``, ``tau_d_ddot`` are read only
        when ``needs_jets``."""
        raise NotImplementedError

    def __init__(self, model, gains: GainSet, timing: Timing | None = None):
        gains.check_dimensions(model.n, model.task_dim)
        self.model, self.gains, self.timing = model, gains, timing or Timing()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(model={self.model.name!r}, timing={self.timing})"

    def linearize(self, q_eq) -> np.ndarray:
        r"""System matrix (4n × 4n) of the loop linearized in ``(δq, δq̇, δτ, δτ̇)`` at the rest pose ``q_eq``.

        With ``G = ∂g/∂q``, ``H_q = G − JᵀK_dJ``, ``H_v = −JᵀD_dJ``: ``δq̈ = M⁻¹(δτ − Gδq)``,
        ``δτ_d = H_q δq + H_v δq̇``, ``δτ̇_d = H_q δq̇ + H_v δq̈``, ``δτ̈_d = H_q δq̈ + H_v M⁻¹(δτ̇ − Gδq̇)``;
        the torque row ``δτ̈`` is the controller's own (:meth:`_torque_row`).
        """
        model, gains = self.model, self.gains
        n = model.n
        q = np.asarray(q_eq, dtype=float)
        Minv = np.linalg.inv(model.mass_matrix(q))
        G = np.asarray(model.dynamics.gravity_jacobian(q), dtype=float)
        J = model.task_jacobian(q)
        Hq = G - J.T @ gains.Kd @ J
        Hv = -J.T @ gains.damping(q) @ J
        I, Z = np.eye(n), np.zeros((n, n))
        rows = {"qdd": np.hstack([-Minv @ G, Z, Minv, Z]), "tau_d": np.hstack([Hq, Hv, Z, Z]),
                "tau": np.hstack([Z, Z, I, Z]), "tau_dot": np.hstack([Z, Z, Z, I])}
        rows["tau_d_dot"] = np.hstack([Z, Hq, Z, Z]) + Hv @ rows["qdd"]
        rows["tau_d_ddot"] = Hq @ rows["qdd"] + Hv @ np.hstack([Z, -Minv @ G, Z, Minv])
        u = self.law(rows["tau_d"], rows["tau_d_dot"], rows["tau_d_ddot"], rows["tau"], rows["tau_dot"], gains.Ks,
                     gains.Kt, lambda x: np.diag(model.B / model.K) @ x, np.matmul)
        # the perfect model's compensation cancels the link coupling: τ̈ = KB⁻¹(u − τ)
        torque_row = np.diag(model.K / model.B) @ (u - rows["tau"])
        return np.vstack([np.hstack([Z, I, Z, Z]), rows["qdd"], rows["tau_dot"], torque_row])


class Decoupling(_TorqueController):
    """The decoupling torque controller (11): ``u = τ_d + BK⁻¹(τ̈_d − K_s ż − K_t z)``, which gives (13) exactly."""

    name = "decoupling"
    equation = "(11)"
    needs_jets = True

    @staticmethod
    def law(tau_d, tau_d_dot, tau_d_ddot, tau, tau_dot, Ks, Kt, scale, mul):
        """(11): ``u = τ_d + BK⁻¹(τ̈_d − K_s ż − K_t z)`` with ``z = τ − τ_d``, ``ż = τ̇ − τ̇_d``."""
        return tau_d + scale(tau_d_ddot - mul(Ks, tau_dot - tau_d_dot) - mul(Kt, tau - tau_d))

    def output(self, t, measurement: Measurement, scenario) -> ControlOutput:
        m, model, gains = measurement, self.model, self.gains
        jet = desired_torque_jet(model, gains, scenario.trajectory, scenario.force, t, m.q, m.v, m.tau, m.tau_dot)
        u = self.law(jet.tau_d, jet.tau_d_dot, jet.tau_d_ddot, m.tau, m.tau_dot, gains.Ks, gains.Kt,
                     lambda x: (model.B / model.K) * x, np.matmul)
        tau_m = u + compensation(model, m.q, m.v, m.tau, jet.tau_ext, qddot=jet.qddot)
        return ControlOutput(tau_m, jet.tau_ext, jet.F_ext, jet.qddot, jet.tau_d)

    output.from_law = True           # the output is the law with the compensation (6): the compiled paths match it


class SingularPerturbation(_TorqueController):
    """The singular-perturbation torque controller (10): ``u = τ_d + BK⁻¹(−K_s τ̇ − K_t z)`` (coupled to the links)."""

    name = "singular-perturbation"
    equation = "(10)"

    @staticmethod
    def law(tau_d, tau_d_dot, tau_d_ddot, tau, tau_dot, Ks, Kt, scale, mul):
        """(10): ``u = τ_d + BK⁻¹(−K_s τ̇ − K_t z)`` (no τ̇_d, τ̈_d: the torque loop stays coupled to the links)."""
        return tau_d + scale(-mul(Ks, tau_dot) - mul(Kt, tau - tau_d))

    def output(self, t, measurement: Measurement, scenario) -> ControlOutput:
        m, model, gains = measurement, self.model, self.gains
        traj = scenario.trajectory
        tau_ext, F = external_torque(model, scenario.force, t, m.q, m.v)
        qdd = model.forward_dynamics(m.q, m.v, m.tau + tau_ext)
        tau_d = desired_torque(model, gains, m.q, m.v, traj.jet(t), bool(getattr(traj, "constant", False)))
        u = self.law(tau_d, None, None, m.tau, m.tau_dot, gains.Ks, gains.Kt, lambda x: (model.B / model.K) * x,
                     np.matmul)
        return ControlOutput(u + compensation(model, m.q, m.v, m.tau, tau_ext, qddot=qdd), tau_ext, F, qdd, tau_d)

    output.from_law = True


#: torque laws by name; register a new one by adding its class
CONTROLLERS: dict = {cls.name: cls for cls in (Decoupling, SingularPerturbation)}

#: the paper's two laws, (11) and (10), as registered by flexcert itself (a config's ``both`` simulates these)
BUILT_IN_CONTROLLERS: tuple = tuple(CONTROLLERS)


def output_is_law(cls) -> bool:
    """Whether a controller class's ``output`` is its :meth:`law` with the compensation (6) (a built-in output, not
    overridden), so that the compiled paths, which are built from the law, compute what it computes."""
    return bool(getattr(getattr(cls, "output", None), "from_law", False)) and \
        getattr(cls, "law", None) is not _TorqueController.law


#: what a class may define and still be the decoupling controller (11) under another name
_NAMING = frozenset({"name", "equation", "__module__", "__qualname__", "__doc__", "__firstlineno__",
                     "__static_attributes__", "__dict__", "__weakref__", "__annotations__"})


def has_cascade_certificate(law) -> bool:
    """Whether a controller class, or the registered one of that name, is the decoupling controller (11) itself,
    whose continuous loop is the exact cascade (13) with the UGAS certificate of (28): :class:`Decoupling`, or a
    subclass that gives it only another name (one that changes anything else — its gains in ``__init__``, its
    output, its linearization — is not). Any other law (10), or one of a user's, is certified by its implemented
    loop alone; an unknown name: False."""
    cls = CONTROLLERS.get(law) if isinstance(law, str) else law
    if not (isinstance(cls, type) and issubclass(cls, Decoupling)) or not output_is_law(cls):
        return False
    own = cls.__mro__[:cls.__mro__.index(Decoupling)]
    return all(set(vars(k)) <= _NAMING for k in own)


def make_controller(name: str, model, gains: GainSet, timing: Timing | None = None):
    """The registered controller ``name`` for ``model`` with ``gains`` (and ``timing``)."""
    cls = CONTROLLERS.get(name)
    if cls is None:
        raise InputError("controller", f"expected one of {', '.join(CONTROLLERS)}, got {name!r}")
    return cls(model, gains, timing)


def singular_perturbation_torque_control(robot: RobotModel, gains: GainSet, tau_d, tau_dot, z) -> np.ndarray:
    """New input ``u`` of the singular-perturbation torque controller (10).

    ``u = τ_d + B K⁻¹(−K_s τ̇ − K_t z)``; the torque error then obeys
    ``z̈ + K_s ż + (K_t + K B⁻¹) z = −(τ̈_d + K_s τ̇_d)``, coupled to the link motion. The law is
    :meth:`flexcert.sim.SingularPerturbation.law` (written once there).
    """
    zero = np.zeros_like(np.asarray(z, dtype=float))       # u − τ_d is the law at τ_d = 0 with τ = z: exact
    return tau_d + SingularPerturbation.law(zero, None, None, z, tau_dot, gains.Ks, gains.Kt,
                                            lambda x: (robot.B / robot.K) * x, np.matmul)


def decoupling_torque_control(robot: RobotModel, gains: GainSet, tau_d, tau_d_ddot, z, z_dot) -> np.ndarray:
    """New input ``u`` of the decoupling torque controller (11).

    ``u = τ_d + B K⁻¹(τ̈_d − K_s ż − K_t z)``, which with (8) gives (13),
    ``z̈ + K_s ż + (K_t + K B⁻¹) z = 0``. The law is :meth:`flexcert.sim.Decoupling.law` (written once there).
    """
    zero = np.zeros_like(np.asarray(z, dtype=float))       # u − τ_d is the law at τ_d = τ̇_d = 0 with τ = z, τ̇ = ż
    return tau_d + Decoupling.law(zero, zero, tau_d_ddot, z, z_dot, gains.Ks, gains.Kt,
                                  lambda x: (robot.B / robot.K) * x, np.matmul)
