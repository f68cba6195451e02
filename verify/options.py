"""The options of :func:`flexcert.verify.certify`, validated once (:class:`CertifyOptions`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcert.sim import CONTROLLERS, InputError, PlantError, Timing, has_cascade_certificate

from .lmi import MARGIN
from .sdp import sdp_solver

__all__ = ["CertifyOptions"]


@dataclass(frozen=True)
class CertifyOptions:
    """Options of :func:`certify`, validated once.

    Parameters
    ----------
    rate_hz : float, optional
        Controller rate: adds the Schur-stability condition of the sampled torque loop.
    sigma_floor : float, optional
        Lower bound σ̲ that σ_min(J) must keep (default 1e-3 · the median ‖J‖).
    chart_floor : float
        Lower bound of |cos β| for a ZYX Euler task.
    margin : float
        Relative margin of the strict LMIs.
    max_cells : int
        Cell budget of the continuous-region check.
    exact : bool
        Run the exact rational re-check (needed for a certified verdict).
    max_iters : int, optional
        The SDP solver's iteration limit (for tests of the inaccurate path).
    solver : str
        The SDP solver that proposes P (the LMI) and the implemented proof's Lyapunov matrices: a key of
        :data:`flexcert.verify.sdp.SDP_SOLVERS` (``clarabel``, the default, or ``scs``). Whatever it returns is
        re-checked; an inaccurate end refuses.
    region_backoff : float
        κ: outside the global case the certified P satisfies ``2JᵀD_dJ ⪰ (1 + κ)(Q⁻¹)_zz``
        at the samples, a margin the continuous-region check carries to the whole box
        (``gamma_samples_infimum`` in the JSON is γ without it).
    accept_samples : bool
        "certified" needs every point of the claimed set proven (coverage ``global`` or
        ``box``). Passing at the samples only is "not-certified" (condition
        ``region_coverage``); with True it is "samples-only": evidence, no guarantee.
    delay_samples : {0, 1}
        With ``rate_hz``: the controller's delay (DESIGN §7).
    plant : flexcert.sim.PlantError, optional
        How the true robot differs from the model: numbers, or intervals of possible true values
        (DESIGN §13). With a rate or a plant error, certify adds the loop as implemented: its
        linearization at every set point of the box is exponentially stable for every plant of the
        set, proven by :func:`flexcert.verify.implemented.cover_implemented` (conditions
        ``implemented_loop_stable`` and ``implemented_loop_coverage``; local, not UGAS).
    controller : {"decoupling", "singular-perturbation"}
        The torque controller certified. The singular-perturbation controller (10) has no UGAS
        certificate: its certificate is the implemented loop's alone (local exponential stability
        at every set point of the box, for every plant of the set).
    implemented_cells : int
        Cell budget of the implemented loop's proof.
    parameter_scaling : bool
        After a proof over a parameter set with intervals, search for the largest factor by which the
        intervals can be widened about the model's values and still be proven (``implemented.scaling``).
    gamma_slack : float
        The certified P is backed off from the γ-optimal boundary by up to this relative
        increase of γ (default 1 %): more slack, more tolerance to parameter changes
        (``margins.tolerated_relative_change``).
    workers : int
        Worker processes of a local Dask cluster that evaluate the box coverage's cells (1: in this process). The
        verdict, the cells and the margins are the same (:mod:`flexcert.verify.distributed`).
    scheduler : str, optional
        The address of a running Dask scheduler to evaluate them on instead.
    client : distributed.Client, optional
        A client the caller holds, to evaluate them on instead.
    target_q : sequence of float, optional
        Configuration of the set point ``x_d = f(q_d)`` of the region of attraction (box
        coverage); default the centre of the box. It must lie inside the box.

    Raises
    ------
    InputError
        Naming the parameter: a rate ≤ 0, a NaN or infinite option, a cell budget < 1.
    """

    rate_hz: float | None = None
    sigma_floor: float | None = None
    chart_floor: float = 0.05
    margin: float = MARGIN
    max_cells: int = 50000
    exact: bool = True
    max_iters: int | None = None
    region_backoff: float = 0.2
    accept_samples: bool = False
    target_q: tuple | None = None
    gamma_slack: float = 0.01
    delay_samples: int = 0
    plant: object = None
    controller: str = "decoupling"
    implemented_cells: int = 5000
    parameter_scaling: bool = False
    solver: str = "clarabel"
    workers: int = 1
    scheduler: str | None = None
    client: object = None

    def __post_init__(self):
        for name, low, strict in (("rate_hz", 0.0, True), ("sigma_floor", 0.0, True), ("chart_floor", 0.0, False),
                                  ("margin", 0.0, True), ("max_cells", 1, False), ("max_iters", 1, False),
                                  ("region_backoff", 0.0, False), ("gamma_slack", 0.0, True),
                                  ("implemented_cells", 1, False), ("workers", 1, False)):
            val = getattr(self, name)
            if val is None and name in ("rate_hz", "sigma_floor", "max_iters"):
                continue
            if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)) or \
                    not math.isfinite(val) or (val <= low if strict else val < low):
                raise InputError(name, f"expected a finite number {'>' if strict else '>='} {low:g}, got {val!r}")
        sdp_solver(self.solver)                       # InputError("solver", ...) naming the choices
        if not isinstance(self.workers, (int, np.integer)) or isinstance(self.workers, bool):
            raise InputError("workers", f"expected a whole number >= 1, got {self.workers!r}")
        if self.scheduler is not None and (not isinstance(self.scheduler, str) or not self.scheduler):
            raise InputError("scheduler", f"expected an address such as tcp://host:8786, got {self.scheduler!r}")
        if self.controller not in CONTROLLERS:
            raise InputError("controller", f"expected one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if not isinstance(self.parameter_scaling, bool):
            raise InputError("parameter_scaling", f"expected True or False, got {self.parameter_scaling!r}")
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise InputError("delay_samples", f"expected 0 or 1, got {self.delay_samples!r}")
        if self.delay_samples and self.rate_hz is None:
            raise InputError("delay_samples", "a delay needs a controller rate (rate_hz)")
        if self.plant is not None:
            if not isinstance(self.plant, PlantError):
                raise InputError("plant", f"expected a flexcert.sim.PlantError, got {type(self.plant).__name__}")
        if self.target_q is not None:
            try:
                q = np.asarray(self.target_q, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise InputError("target_q", f"expected a list of numbers, got {self.target_q!r}") from None
            if not np.all(np.isfinite(q)):
                raise InputError("target_q", "expected finite numbers")
            object.__setattr__(self, "target_q", tuple(q.tolist()))

    @property
    def implemented_loop(self):
        """``(timing, plant error)`` of the loop as implemented that the verdict includes, or None when there is
        none (the continuous decoupling loop with the perfect model: the continuous certificate alone)."""
        if self.rate_hz is None and self.plant is None and has_cascade_certificate(self.controller):
            return None
        timing = Timing(self.rate_hz, self.delay_samples) if self.rate_hz is not None else Timing()
        return timing, self.plant or PlantError()
