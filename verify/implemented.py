r"""The loop as implemented, proven over the box and the parameter set (DESIGN §13; docs/theory.md §4).

Claim: for every set point q in the box and every true plant in the parameter set (an interval per
``[plant]`` quantity; :class:`flexcert.sim.PlantError`), the linearization at q of the loop as
implemented (:func:`flexcert.tuning.implemented_loop`: the controller's law with the model, the true
plant, the rate and the delay) is exponentially stable — Hurwitz in continuous time, spectral radius
< 1 sampled. The proof is cell by cell, a cell being a box of set points times a box of parameters:

1. the model's M(q), G(q) = ∂g/∂q, ``H_q = G − JᵀK_dJ``, ``H_v = −JᵀD_dJ`` (and the payload's share of the
   true M and G) are enclosed over the cell with their derivatives, from the model's own CasADi
   expressions in ball arithmetic (:class:`LoopEnclosure`, :func:`flexcert.verify.balls.enclose`);
2. the law and the plant follow by the same code as the float linearization
   (:func:`flexcert.tuning.feedback_matrix`, :func:`flexcert.tuning.plant_matrices`) on ball matrices with
   derivatives; sampled, ``(Φ, Γ)`` and their derivatives come from the ball exponential of the augmented
   matrix (:func:`flexcert.verify.balls.zero_order_hold_jet`), T = 1/f_s a ball, and the delay adds the held
   command to the state: ``[[Φ, Γ], [F, 0]]``. By the mean-value theorem every loop matrix of the cell is
   ``A(c) + Σ_k δ_k D̄_k`` with |δ_k| ≤ h_k and D̄_k in the ball of ∂_kA over the cell;
3. one Lyapunov matrix P (from the centre, where the float loop has margin m: its eigenbasis, its Lyapunov
   equation, or an SDP over the cell's vertices) proves the margin ``m/4`` for all of them
   (:func:`_proof_bound`): the form ``[[r²P, AᵀP], [PA, P]]`` (sampled, r = 1 − m/4, so ρ(A) < r) or
   ``−(AᵀP + PA) − (m/2)P`` (continuous, so max Re λ < −m/4) is affine in A and checked positive definite at
   the vertices of the δ-box (:func:`flexcert.verify.balls.certainly_positive_definite`), P ≻ 0 likewise.

A cell that is not proven is halved along the dimension with the largest share of the change over it;
cells are taken weakest centre first, so a set point and plant at which the loop is unstable (the
centre's margin ≤ 0) is found and reported as a counterexample. The weakest proven margin is the
smallest ``m/4`` over the proven cells: a proven lower bound of ``1 − ρ`` (sampled) or of the decay rate
``−max Re λ`` in 1/s (continuous).

Before the proof, the margin is evaluated at the box's corners × the parameter set's vertices, at the
region's samples and by a local search from the weakest of them (:func:`implemented_samples`): evidence,
never the verdict, which the proof decides.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from flint import arb, arb_mat

from flexcert.sim import GainSet, RobotModel, Timing, counted

from . import balls
from .coverage import PARTS, share_in_parts
from .sdp import SDP_SOLVERS, SdpSolver, sdp_solver, solve_problem

__all__ = ["ImplementedCoverage", "ImplementedSamples", "LoopEnclosure", "loop_margin", "implemented_samples",
           "cover_implemented", "largest_parameter_scaling", "periodic_box", "PARAMETER_NAMES", "VERTEX_DIMENSIONS"]

#: the true-plant parameters, in the order of a parameter vector θ: K scales (n), B scales (n), link mass scale, payload
PARAMETER_NAMES = ("stiffness_scale", "motor_inertia_scale", "link_mass_scale", "payload_mass")

#: relative slack of the float centre loop inside its own enclosure (a self-check of the two implementations)
CONTAINMENT_SLACK = 1e-7

#: a float margin in [−this, 0] is reported as "at the stability boundary within rounding", not as unstable (the
#: verdict is the same: not proven)
ROUNDING_MARGIN = 1e-12


def _theta_ranges(error, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the parameter vector θ = (K scales, B scales, link mass scale, payload)."""
    r = error.ranges(n)
    return (np.concatenate([r[k][0] for k in PARAMETER_NAMES]), np.concatenate([r[k][1] for k in PARAMETER_NAMES]))


def _theta_error(error, theta: np.ndarray, n: int):
    return error.at({"stiffness_scale": theta[:n], "motor_inertia_scale": theta[n:2 * n],
                     "link_mass_scale": theta[2 * n], "payload_mass": theta[2 * n + 1]})


def _margin_of(matrix: np.ndarray, timing: Timing) -> float:
    ev = np.linalg.eigvals(matrix)
    if not np.all(np.isfinite(ev)):
        return float("-inf")
    return float(-ev.real.max()) if timing.continuous else float(1.0 - np.abs(ev).max())


def loop_margin(model: RobotModel, gains: GainSet, controller: str, timing: Timing, error, q, theta) -> float:
    """The float margin of the implemented loop at set point q and parameters θ (1 − ρ, or −max Re λ)."""
    return _margin_of(_float_loop(model, gains, controller, timing, error, q, theta), timing)


def _float_loop(model, gains, controller, timing, error, q, theta) -> np.ndarray:
    from flexcert.tuning import implemented_loop

    return implemented_loop(model, gains, controller, q, timing, _theta_error(error, np.asarray(theta, float), model.n))


def periodic_box(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A box that contains a whole period [−π, π] in every joint (the ends just outside ±π in float)."""
    top = float(np.nextafter(np.pi, 4.0))
    return np.full(n, -top), np.full(n, top)


# -- evidence: corners, vertices, samples, local search --------------------------------------------------------

@dataclass
class ImplementedSamples:
    """The margin at the evidence points (:func:`implemented_samples`).

    Attributes
    ----------
    points : int
        Evaluations (corners × vertices, samples, local search).
    margin : float
        The smallest margin found.
    worst_q, worst_theta : list of float
    worst_plant : str
        The plant at the worst point, in words.
    """

    points: int
    margin: float
    worst_q: list
    worst_theta: list
    worst_plant: str = ""


def _vertices(lo: np.ndarray, hi: np.ndarray, limit: int) -> np.ndarray:
    """The centre and the vertices of the box [lo, hi] over its dimensions of positive width (the first
    ``limit`` vertices when there are more; the centre first)."""
    free = np.flatnonzero(hi > lo)
    pts = [0.5 * (lo + hi)]
    for bits in itertools.islice(itertools.product((0, 1), repeat=free.size), limit):
        v = lo.copy()
        v[free] = np.where(np.array(bits, dtype=bool), hi[free], lo[free])
        pts.append(v)
    return np.unique(np.array(pts), axis=0)


def _local_search(f, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, evaluations: int) -> tuple[float, np.ndarray, int]:
    """Pattern search for the smallest f inside the box from x0: steps of a quarter of the width along each
    free coordinate, halved when no step improves (deterministic)."""
    x, fx, used = x0.copy(), f(x0), 1
    step = 0.25 * (hi - lo)
    free = np.flatnonzero(hi > lo)
    while used < evaluations and np.any(step[free] > 1e-4 * (hi - lo)[free]):
        improved = False
        for k in free:
            for sign in (1.0, -1.0):
                y = x.copy()
                y[k] = np.clip(y[k] + sign * step[k], lo[k], hi[k])
                fy = f(y)
                used += 1
                if fy < fx:
                    x, fx, improved = y, fy, True
                    break
        if not improved:
            step = 0.5 * step
    return fx, x, used


def implemented_samples(model, gains, controller: str, timing: Timing, error, q_lo, q_hi, qs=None,
                        vertex_limit: int = 64, starts: int = 3, evaluations: int = 120) -> ImplementedSamples:
    """The margin at the box's corners × the parameter set's vertices (and centres), at the configurations
    ``qs`` with the parameter centre, and by a local search from the ``starts`` weakest of them (evidence)."""
    n = model.n
    t_lo, t_hi = _theta_ranges(error, n)
    q_lo, q_hi = np.asarray(q_lo, float), np.asarray(q_hi, float)
    corners, vertices = _vertices(q_lo, q_hi, 1024), _vertices(t_lo, t_hi, vertex_limit)
    pts = [np.concatenate([q, t]) for q in corners for t in vertices]
    if qs is not None:
        pts += [np.concatenate([q, 0.5 * (t_lo + t_hi)]) for q in np.asarray(qs, float)]
    lo, hi = np.concatenate([q_lo, t_lo]), np.concatenate([q_hi, t_hi])

    def f(x):
        return loop_margin(model, gains, controller, timing, error, x[:n], x[n:])

    values = np.array([f(x) for x in pts])
    used = len(pts)
    best, arg = float(values.min()), pts[int(np.argmin(values))]
    for i in np.argsort(values)[:starts]:
        if best <= 0:
            break
        fx, x, k = _local_search(f, pts[i], lo, hi, evaluations)
        used += k
        if fx < best:
            best, arg = fx, x
    return ImplementedSamples(used, best, arg[:n].tolist(), arg[n:].tolist(), _theta_error(error, arg[n:], n).describe())


# -- the enclosure of the loop over a cell ---------------------------------------------------------------------

#: above this many instructions the derivatives over a cell are evaluated directly on the cell's balls instead of
#: in the mean-value form from the second derivatives (whose expressions grow with the square of the joints)
SECOND_DERIVATIVE_INSTRUCTIONS = 400000


class LoopEnclosure:
    """The implemented loop over cells: ball matrices containing the linearization at every (q, θ) of a cell,
    with enclosures over the cell of its derivatives along the cell's dimensions (forward mode on balls).

    The model's M(q), G(q) = ∂g/∂q and the impedance terms ``H_q = G − JᵀK_dJ``, ``H_v = −JᵀD_dJ``
    (:func:`flexcert.tuning.impedance_terms`; the payload's share of the true M and G, per kg) are CasADi
    expressions of q from the model's own (:func:`flexcert.sim.autodiff.symbolic_model`), enclosed over a cell
    with their derivatives in the mean-value form (:func:`flexcert.verify.balls.enclose`; the derivatives from
    the second derivatives), so that dependencies between entries (an impedance invariant under a joint's
    rotation) cost second order only. The law (:func:`flexcert.tuning.feedback_matrix`) and the true plant
    (:func:`flexcert.tuning.plant_matrices`) follow on ball matrices with derivatives — the same code as the
    float linearization — with the parameters as further coordinates, the inverses by ball LU; sampled, the
    zero-order hold and its derivatives (:func:`flexcert.verify.balls.zero_order_hold_jet`).

    Parameters
    ----------
    model : RobotModel
        The model the controller uses.
    gains, controller, timing, error
        As :func:`flexcert.tuning.implemented_loop`; ``error`` may hold intervals.

    Raises
    ------
    NotImplementedError
        The model has no expressions, or they use an operation without ball arithmetic, or the damping
        depends on q (no expression for D_d(q)).
    """

    def __init__(self, model: RobotModel, gains: GainSet, controller: str, timing: Timing, error):
        import casadi as ca

        from flexcert.sim.autodiff import symbolic_model
        from flexcert.tuning import impedance_terms

        if gains.damping_of_q is not None:
            raise NotImplementedError("configuration-dependent D_d has no expression for the enclosure")
        self.model, self.gains, self.controller, self.timing, self.error = model, gains, controller, timing, error
        n = model.n
        self.n = n
        sym = symbolic_model(model)
        q = ca.SX.sym("q", n)
        M, G = sym.mass(q), ca.jacobian(sym.gravity(q), q)
        Hq, Hv = impedance_terms(G, sym.task_jacobian(q), ca.DM(gains.Kd), ca.DM(gains.Dd))
        parts = [("M", M), ("G", G), ("Hq", Hq), ("Hv", Hv)]
        self.payload = bool(_theta_ranges(error, n)[1][-1] > 0)
        if self.payload:
            from flexcert.sim import true_plant

            carrying = symbolic_model(true_plant(model, payload_mass=1.0))
            parts += [("M_p", carrying.mass(q) - M), ("G_p", ca.jacobian(carrying.gravity(q), q) - G)]
        self.names = [name for name, _ in parts]
        expr = ca.densify(ca.vertcat(*[ca.vec(P) for _, P in parts]))
        jac = ca.densify(ca.jacobian(expr, q))
        self._value = balls.BallProgram(ca.Function("terms", [q], [expr]))
        self._derivative = balls.BallProgram(ca.Function("dterms", [q], [jac]))
        second = ca.Function("d2terms", [q], [ca.densify(ca.jacobian(ca.vec(jac), q))])
        self._second = balls.BallProgram(second) if second.n_instructions() <= SECOND_DERIVATIVE_INSTRUCTIONS else None
        self.period = None if timing.continuous else arb(1) / arb(float(timing.rate_hz))

    def _terms(self, q_lo, q_hi, slots: dict) -> dict:
        """BallJets of the model terms over the set points [q_lo, q_hi], with the derivatives along the q
        dimensions in ``slots`` (dimension → slot)."""
        n, K = self.n, len(slots)
        q_slots = [(k, s) for k, s in slots.items() if k < n]
        if np.all(q_lo == q_hi):
            vals, D = self._value([arb(float(v)) for v in q_lo]), None
        else:
            D = balls.enclose(self._derivative, self._second, q_lo, q_hi) if self._second is not None else \
                self._derivative([balls.interval_ball(a, b) for a, b in zip(q_lo, q_hi)])
            vals = balls.enclose(self._value, self._derivative, q_lo, q_hi, D)
        rows = self._derivative.shape[0]
        out, start = {}, 0
        for name in self.names:
            size = n * n
            derivs = [None] * K
            for k, slot in q_slots:
                derivs[slot] = balls.to_arb_mat(balls.ball_matrix(D[k * rows + start:k * rows + start + size], (n, n)))
            out[name] = balls.BallJet(balls.to_arb_mat(balls.ball_matrix(vals[start:start + size], (n, n))), derivs)
            start += size
        return out

    def loop(self, lo: np.ndarray, hi: np.ndarray, derivatives: bool = True) -> balls.BallJet:
        """The implemented loop over the cell [lo, hi] of (q, θ) (continuous 4n, sampled 4n or 5n with delay), with
        derivative enclosures along the cell's dimensions of positive width (``derivatives``; their slots follow
        the order of those dimensions). A point cell (lo = hi) gives the loop there."""
        from flexcert.tuning import feedback_matrix, plant_matrices

        n = self.n
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        free = [int(k) for k in np.flatnonzero(hi > lo)] if derivatives else []
        slots = {k: i for i, k in enumerate(free)}
        K = len(free)
        T = self._terms(lo[:n], hi[:n], slots)
        theta = [balls.ScalarJet.variable(lo[n + i], hi[n + i], slots.get(n + i), K) for i in range(2 * n + 2)]
        ks, bs, lm, pm = theta[:n], theta[n:2 * n], theta[2 * n], theta[2 * n + 1]
        g = self.gains
        F = feedback_matrix(T["M"], T["G"], T["Hq"], T["Hv"], self.model.K, self.model.B, g.Ks, g.Kt,
                            self.controller, ops=balls.JetOps)
        M_t, G_t = T["M"].scale(lm), T["G"].scale(lm)
        if self.payload:
            M_t, G_t = M_t + T["M_p"].scale(pm), G_t + T["G_p"].scale(pm)
        K_t = [float(k) * s for k, s in zip(self.model.K, ks)]
        B_t = [float(b) * s for b, s in zip(self.model.B, bs)]
        Ap, Bp = plant_matrices(M_t, G_t, balls.diagonal_jet([k / b for k, b in zip(K_t, B_t)]),
                                balls.diagonal_jet(K_t), ops=balls.JetOps)
        if self.timing.continuous:
            return Ap + Bp @ F
        Phi, Gamma = balls.zero_order_hold_jet(Ap, Bp, self.period)
        if self.timing.delay_samples == 0:
            return Phi + Gamma @ F
        return balls.JetOps.vstack([balls.JetOps.hstack([Phi, Gamma]), balls.JetOps.hstack([F, np.zeros((n, n))])])


@dataclass
class ImplementedCoverage:
    """Outcome of :func:`cover_implemented`.

    Attributes
    ----------
    coverage : {"box", "global", "samples", "none"}
        ``box``: every set point of the box and every plant of the set proven; ``global``: the box spans a
        whole period of every (revolute) joint, so every set point; ``samples``: not proven (the cell
        budget ran out, or a counterexample, or no enclosure for this model); ``none``: not run.
    margin : float
        Weakest proven margin over the proven cells (nan when not proven).
    cells, evaluated, open_cells : int
        Proven cells, cells whose enclosure was evaluated, cells left when the budget ran out.
    violation : dict or None
        A set point and plant at which the float loop is unstable: ``q``, ``theta``, ``margin``, ``plant``.
    """

    coverage: str
    controller: str
    time: str
    parameters: dict
    parameter_text: str
    margin: float = float("nan")
    margin_unit: str = ""
    cells: int = 0
    evaluated: int = 0
    open_cells: int = 0
    violation: dict | None = None
    elapsed: float = 0.0
    reason: str = ""
    open_examples: list = field(default_factory=list)

    @property
    def proven(self) -> bool:
        return self.coverage in ("box", "global")

    def to_dict(self) -> dict:
        return {"coverage": self.coverage, "controller": self.controller, "time": self.time,
                "parameters": self.parameters, "parameter_text": self.parameter_text, "margin": self.margin,
                "margin_unit": self.margin_unit, "cells": self.cells, "evaluated_cells": self.evaluated,
                "open_cells": self.open_cells, "violation": self.violation, "elapsed": self.elapsed,
                "reason": self.reason, "open_examples": self.open_examples}


def _time_text(timing: Timing) -> str:
    return "continuous" if timing.continuous else f"{timing.rate_hz:g} Hz, delay {timing.delay_samples}"


def _unit(timing: Timing) -> str:
    return "1/s, −max Re λ" if timing.continuous else "1 − spectral radius"


class _Cell:
    __slots__ = ("lo", "hi", "margin")

    def __init__(self, lo, hi, margin):
        self.lo, self.hi, self.margin = lo, hi, margin


def cover_implemented(model: RobotModel, gains: GainSet, controller: str, timing: Timing, error, q_lo, q_hi,
                      max_cells: int = 20000, progress=None, solver: str = "clarabel") -> ImplementedCoverage:
    """Prove the implemented loop exponentially stable at every set point of [q_lo, q_hi] for every plant of
    ``error`` by branch and bound (module docstring). ``progress("implemented", evaluated, max_cells)`` and
    ``progress("implemented-proven", ppm, 1_000_000)`` (the proven share of the volume of set points ×
    parameters, in parts per million) after each cell. ``solver``: the SDP solver that proposes a cell's common
    Lyapunov matrix (:data:`flexcert.verify.sdp.SDP_SOLVERS`; the proof checks it in ball arithmetic)."""
    sdp = sdp_solver(solver)

    start = time.perf_counter()
    n = model.n
    q_lo, q_hi = np.asarray(q_lo, float), np.asarray(q_hi, float)
    t_lo, t_hi = _theta_ranges(error, n)
    lo0, hi0 = np.concatenate([q_lo, t_lo]), np.concatenate([q_hi, t_hi])
    width0 = np.where(hi0 > lo0, hi0 - lo0, 1.0)
    periodic = bool(np.all(q_hi - q_lo >= 2 * np.pi))
    base = dict(controller=controller, time=_time_text(timing), parameters=error.to_dict(),
                parameter_text=error.describe(), margin_unit=_unit(timing))
    try:
        enclosure = LoopEnclosure(model, gains, controller, timing, error)
    except NotImplementedError as exc:
        return ImplementedCoverage("samples", reason=f"no enclosure of the loop for {model.name}: {exc}", **base)

    def centre_margin(lo, hi):
        c = 0.5 * (lo + hi)
        return loop_margin(model, gains, controller, timing, error, c[:n], c[n:])

    heap, counter = [], itertools.count()
    evaluated, proven_cells, weakest, proven_volume = 0, 0, float("inf"), 0.0
    wide = hi0 > lo0

    def result(coverage, reason, violation=None):
        examples = [{"lo": c.lo.tolist(), "hi": c.hi.tolist(), "margin": c.margin} for _, _, c in
                    heapq.nsmallest(5, heap)]
        return ImplementedCoverage(coverage, cells=proven_cells, evaluated=evaluated, open_cells=len(heap),
                                   violation=violation, elapsed=time.perf_counter() - start, reason=reason,
                                   margin=weakest if coverage in ("box", "global") else float("nan"),
                                   open_examples=examples, **base)

    def push(cell):
        heapq.heappush(heap, (cell.margin, next(counter), cell))

    push(_Cell(lo0, hi0, centre_margin(lo0, hi0)))
    while heap:
        _, _, cell = heapq.heappop(heap)
        c = 0.5 * (cell.lo + cell.hi)
        if not cell.margin > 0:
            violation = {"q": c[:n].tolist(), "theta": c[n:].tolist(), "margin": cell.margin,
                         "plant": _theta_error(error, c[n:], n).describe()}
            push(cell)
            what = "unstable" if cell.margin < -ROUNDING_MARGIN else "at the stability boundary (within rounding)"
            return result("samples", f"the implemented loop is {what} at the set point q = "
                                     f"{np.round(c[:n], 6).tolist()} with {violation['plant']} (margin "
                                     f"{cell.margin:.4g}, {_unit(timing)})", violation)
        if evaluated >= max_cells:
            push(cell)
            return result("samples", f"cell budget of {max_cells} reached with {counted(len(heap), 'cell')} of the set points × "
                                     f"parameters not proven ({proven_cells} proven)")
        evaluated += 1
        ok, bound, shares = _prove_cell(enclosure, cell, n, timing, sdp)
        if ok:
            proven_cells += 1
            weakest = min(weakest, bound)
            proven_volume += float(np.prod((cell.hi - cell.lo)[wide] / width0[wide]))
        if progress:
            progress("implemented", evaluated, max_cells)
            progress("implemented-proven", share_in_parts(proven_volume), PARTS)
        if ok:
            continue
        if not np.any(cell.hi > cell.lo):           # a point that is not proven cannot be split further
            push(cell)
            return result("samples", f"the set point q = {np.round(c[:n], 6).tolist()} with "
                                     f"{_theta_error(error, c[n:], n).describe()} is not proven (margin "
                                     f"{cell.margin:.3g}, {_unit(timing)}, too close to the stability boundary)")
        for child in _split(cell, shares, width0, centre_margin):
            push(child)
    where = "joint space (a whole period of every joint)" if periodic else "box"
    return result("global" if periodic else "box",
                  f"every set point of the {where} and every plant of the set proven by {counted(proven_cells, 'cell')} "
                  f"({evaluated} evaluated, {time.perf_counter() - start:.2f} s); weakest proven margin "
                  f"{weakest:.4g} ({_unit(timing)})")


#: largest number of free dimensions of a cell for which the proof checks every vertex of the enclosing zonotope
#: (2^K matrices); above, the triangle inequality over the dimensions
VERTEX_DIMENSIONS = 6


def _centre_lyapunov(Ac: np.ndarray, margin: float, timing: Timing) -> np.ndarray:
    """P from the (balanced) centre loop alone: the Lyapunov equation of the loop shifted by half its margin."""
    from scipy.linalg import solve_continuous_lyapunov, solve_discrete_lyapunov

    k = Ac.shape[0]
    if timing.continuous:
        return solve_continuous_lyapunov((Ac + 0.5 * margin * np.eye(k)).T, -np.eye(k))
    return solve_discrete_lyapunov((Ac / (1.0 - 0.5 * margin)).T, np.eye(k))


def _eigenbasis_lyapunov(Ac: np.ndarray) -> np.ndarray | None:
    """``P = Re(V⁻ᴴV⁻¹)`` for the eigenvectors V of the (balanced) centre loop: in its eigenbasis the decrease of
    every mode is its own distance to the stability boundary, which a Lyapunov equation's P spreads unevenly
    (25-50 times smaller changes over a cell on a lightly damped loop). None when V is numerically singular."""
    _, V = np.linalg.eig(Ac)
    if np.linalg.cond(V) > 1e10:
        return None
    Vi = np.linalg.inv(V)
    return np.real(Vi.conj().T @ Vi)


_SDP_CACHE: dict = {}


def _robust_lyapunov_problem(k: int, count: int, continuous: bool):
    """The SDP of :func:`_robust_lyapunov` with the loops and the decay as cvxpy parameters, built once per shape
    (DPP: cvxpy canonicalizes it once and re-solves with new numbers)."""
    import cvxpy as cp

    key = (k, count, continuous)
    if key not in _SDP_CACHE:
        P, kappa = cp.Variable((k, k), symmetric=True), cp.Variable()
        # continuous: A_i; sampled: A_iᵀ ⊗ A_iᵀ, so that AᵀPA = mat((Aᵀ ⊗ Aᵀ) vec P) is parameter × variable (DPP)
        # and the LMI is k × k, not the 2k × 2k Schur form (4–5 times faster with Clarabel, the same P)
        A = [cp.Parameter((k, k) if continuous else (k * k, k * k)) for _ in range(count)]
        scale = cp.Parameter(nonneg=True)             # 2·bound (continuous) or ρ² (sampled)
        eye = np.eye(k)
        cons = [P >> eye, kappa * eye - P >> 0]
        for Ai in A:
            if continuous:
                cons.append(-(Ai.T @ P + P @ Ai) - scale * P - eye >> 0)
            else:
                S = scale * P - cp.reshape(Ai @ cp.vec(P, order="F"), (k, k), order="F") - eye
                cons.append(0.5 * (S + S.T) >> 0)
        _SDP_CACHE[key] = (cp.Problem(cp.Minimize(kappa), cons), P, A, scale)
    return _SDP_CACHE[key]


def _robust_lyapunov(points: list, bound: float, timing: Timing, solver: SdpSolver = SDP_SOLVERS["clarabel"]
                     ) -> np.ndarray | None:
    """P common to the (balanced) loops ``points`` with the decay ``bound`` and the smallest condition number:
    minimise κ with ``I ⪯ P ⪯ κI`` and ``ρ²P − AᵀP A ⪰ I`` (sampled, ρ = 1 − bound; AᵀPA through the Kronecker
    product, linear in P) or
    ``−(AᵀP + PA) − 2·bound·P ⪰ I`` (continuous) at each point (by ``solver``). Only a choice of P: the proof
    checks it. None when the SDP is not solved (an inaccurate P is only a worse choice: it is checked too)."""
    from flexcert.sim import SolverError

    prob, P, A, scale = _robust_lyapunov_problem(points[0].shape[0], len(points), timing.continuous)
    for Ai, value in zip(A, points):
        Ai.value = value if timing.continuous else np.kron(value.T, value.T)
    scale.value = 2.0 * bound if timing.continuous else (1.0 - bound) ** 2
    try:
        solve_problem(prob, solver, proposal=True)
    except SolverError:
        return None
    if P.value is None or not np.all(np.isfinite(P.value)):
        return None
    return np.asarray(P.value, dtype=float)


def _lyapunov_form(A, P, bound: float, timing: Timing, linear: bool = False):
    """The matrix that must be positive definite, affine in A: sampled the Schur form ``[[r²P, AᵀP], [PA, P]]``
    (⇔ ``r²P − AᵀPA ≻ 0`` for P ≻ 0, r = 1 − bound), continuous ``−(AᵀP + PA) − 2·bound·P``; with ``linear``
    only the part linear in A (for a direction D of A)."""
    k = P.nrows()
    if timing.continuous:
        out = -(A.transpose() * P + P * A)
        return out if linear else out - P * arb(2.0 * bound)
    r = arb(1.0 - bound)
    top = arb_mat(k, k) if linear else P * (r * r)
    return balls._grid([[top, A.transpose() * P], [P * A, arb_mat(k, k) if linear else P]])


def _proof_bound(A_c, D: list, h: list, P: np.ndarray, d: np.ndarray, bound: float,
                 timing: Timing) -> tuple[bool, list]:
    """Whether every matrix ``A_c + Σ_k δ_k D_k`` (|δ_k| ≤ h_k, each D_k anywhere in its ball) has the margin
    ``bound``, proven with the Lyapunov matrix P (module docstring, step 3); and each direction's share
    ``h_k‖Z_k‖`` of the change of the form over the cell (empty when the check stopped before).

    In the coordinates balanced by the similarity d, the form S(A) of :func:`_lyapunov_form` is affine in A, so
    ``S = S_c + Σ_k δ_k Y_k``; with W = L⁻¹ for the Cholesky factor L of the midpoint of S_c, write
    ``W Y_k Wᵀ = Z_k + F_k`` (Z_k its float midpoint, |F_k| ≤ its radius). The smallest eigenvalue of
    ``W S_c Wᵀ + Σ_k δ_k Z_k`` is concave in δ, so its minimum over the box is at a vertex: every vertex
    ``W S_c Wᵀ + Σ_k ±h_k Z_k − (Σ_k h_k‖F_k‖)I`` is checked positive definite (K ≤ :data:`VERTEX_DIMENSIONS`), or
    else ``g − Σ_k h_k‖W Y_k Wᵀ‖ > 0`` with g the Gershgorin lower bound of ``W S_c Wᵀ``. And P ≻ 0 itself.
    """
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)) or not balls.certainly_positive_definite(np.array(P, dtype=object))[0]:
        return False, []
    Pm = balls.to_arb_mat(P)
    S_c = _lyapunov_form(balls.similarity(A_c, d), Pm, bound, timing)
    mid = balls.midpoints(balls.from_arb_mat(S_c))
    try:
        W = np.linalg.inv(np.linalg.cholesky(0.5 * (mid + mid.T)))
    except np.linalg.LinAlgError:
        return False, []
    if not np.all(np.isfinite(W)):
        return False, []
    Wm = balls.to_arb_mat(W)
    Wt = Wm.transpose()
    Zc = Wm * S_c * Wt
    Z = [Wm * _lyapunov_form(balls.similarity(Dk, d), Pm, bound, timing, linear=True) * Wt for Dk in D]
    shares = [hk * balls.symmetric_norm_upper(Zk) for Zk, hk in zip(Z, h)]
    floats = [float(x.mid()) if x.is_finite() else float("inf") for x in shares]
    if len(Z) > VERTEX_DIMENSIONS:
        slack = balls.gershgorin_lower(Zc)
        for share in shares:
            slack = slack - share
        return bool(slack > 0), floats
    mids = [balls.to_arb_mat(balls.midpoints(balls.from_arb_mat(Zk))) for Zk in Z]
    spread = arb(0)
    for Zk, hk in zip(Z, h):
        spread = spread + hk * balls.norm_upper(balls.to_arb_mat(balls.radii(balls.from_arb_mat(Zk))))
    eye = balls.to_arb_mat(np.eye(Zc.nrows()))
    for signs in itertools.product((1.0, -1.0), repeat=len(Z)):
        V = Zc - eye * arb(spread.upper())
        for s, Zk, hk in zip(signs, mids, h):
            V = V + Zk * (hk * arb(s))
        if not balls.certainly_positive_definite(balls.from_arb_mat(V))[0]:
            return False, floats
    return True, floats


def _prove_cell(enclosure: LoopEnclosure, cell: _Cell, n: int, timing: Timing,
                solver: SdpSolver = SDP_SOLVERS["clarabel"]) -> tuple[bool, float, dict]:
    """Whether the cell is proven, the margin it proves (module docstring, step 3), and each dimension's share of
    the change over the cell (for the split). P from the centre first (its eigenbasis, then its Lyapunov
    equation); for a cell with parameter intervals, then
    P common to the vertices of the zonotope ``A_c + Σ_k ±h_k D_k`` (their midpoints; the axis points
    c ± h_k e_k when there are more than :data:`VERTEX_DIMENSIONS` dimensions) when a parameter's direction has the
    largest share."""
    c = 0.5 * (cell.lo + cell.hi)
    try:
        centre = enclosure.loop(c, c, derivatives=False).value
        jet = enclosure.loop(cell.lo, cell.hi)
    except ZeroDivisionError:          # a ball that may hold a singular M: split
        return False, float("nan"), {}
    model, gains, controller, error = enclosure.model, enclosure.gains, enclosure.controller, enclosure.error
    A_c = _float_loop(model, gains, controller, timing, error, c[:n], c[n:])
    if not balls.contains(balls.from_arb_mat(centre), A_c, CONTAINMENT_SLACK):
        raise AssertionError("the float loop at a cell centre lies outside its ball enclosure: the two "
                             "implementations of the linearization disagree (a bug)")
    free = np.flatnonzero(cell.hi > cell.lo)
    pairs = [(Dk, (balls.interval_ball(cell.lo[k], cell.hi[k]) - arb(float(c[k]))).abs_upper(), int(k))
             for Dk, k in zip(jet.derivs, free) if Dk is not None]
    if not balls.is_finite(centre) or not all(balls.is_finite(p[0]) for p in pairs):
        return False, float("nan"), {}
    D, h, dims = [p[0] for p in pairs], [p[1] for p in pairs], [p[2] for p in pairs]
    d = balls.balancing_scales(A_c)
    balanced = lambda A: A * (d[None, :] / d[:, None])        # noqa: E731
    bound = 0.25 * cell.margin
    ok, shares = False, []
    for P in (_eigenbasis_lyapunov(balanced(A_c)), _centre_lyapunov(balanced(A_c), cell.margin, timing)):
        if P is None:
            continue
        ok, these = _proof_bound(centre, D, h, P, d, bound, timing)
        if ok:
            return True, bound, dict(zip(dims, these))
        if these and (not shares or max(these) < max(shares)):
            shares = these
    if not shares or dims[int(np.argmax(shares))] < n:
        # a common P for the cell's plants helps where a parameter interval dominates the change; where a set
        # point's direction does, halving the cell is cheaper than the SDP
        return ok, bound, dict(zip(dims, shares))
    if len(pairs) <= VERTEX_DIMENSIONS:
        Dm = [balls.midpoints(balls.from_arb_mat(Dk)) for Dk in D]
        hf = [float(hk) for hk in h]
        points = [balanced(A_c + sum(s * hk * Dk for s, hk, Dk in zip(signs, hf, Dm)))
                  for signs in itertools.product((1.0, -1.0), repeat=len(pairs))]
    else:
        points = [balanced(A_c)]
        for k in dims:
            for end in (cell.lo[k], cell.hi[k]):
                x = c.copy()
                x[k] = end
                points.append(balanced(_float_loop(model, gains, controller, timing, error, x[:n], x[n:])))
    margins = [_margin_of(A, timing) for A in points]
    if min(margins) <= 0:
        return False, bound, dict(zip(dims, shares))
    bound = min(bound, 0.25 * min(margins))
    P = _robust_lyapunov(points, bound, timing, solver)
    if P is None:
        return False, bound, dict(zip(dims, shares))
    ok, robust_shares = _proof_bound(centre, D, h, P, d, bound, timing)
    return ok, bound, dict(zip(dims, robust_shares or shares))


def _split(cell: _Cell, shares: dict, width0: np.ndarray, centre_margin) -> list[_Cell]:
    """The two halves along the dimension with the largest share of the change over the cell (the proof's own
    ``h_k‖Z_k‖``; the widest relative to the root cell when there are none), with their centres' margins."""
    free = [int(k) for k in np.flatnonzero(cell.hi > cell.lo)]
    if shares and any(math.isfinite(v) for v in shares.values()):
        k = max(shares, key=lambda j: (shares[j] if math.isfinite(shares[j]) else -1.0))
        if not math.isfinite(shares[k]) or shares[k] <= 0:
            k = max(free, key=lambda j: (cell.hi[j] - cell.lo[j]) / width0[j])
    else:
        k = max(free, key=lambda j: (cell.hi[j] - cell.lo[j]) / width0[j])
    mid = 0.5 * (cell.lo[k] + cell.hi[k])
    halves = []
    for a, b in ((cell.lo[k], mid), (mid, cell.hi[k])):
        lo, hi = cell.lo.copy(), cell.hi.copy()
        lo[k], hi[k] = a, b
        halves.append(_Cell(lo, hi, centre_margin(lo, hi)))
    return halves


def largest_parameter_scaling(model, gains, controller, timing, error, q_lo, q_hi, upper: float = 4.0,
                              steps: int = 6, max_cells: int = 5000, solver: str = "clarabel") -> dict:
    """The largest factor s in [1, upper] (bisection, ``steps`` halvings) such that the parameter set scaled by s
    about the model's values (:meth:`flexcert.sim.PlantError.scaled`) is still proven; a proven lower end
    and an upper end that was not proven (None when ``upper`` itself is proven)."""
    lo, hi = 1.0, upper
    top = cover_implemented(model, gains, controller, timing, error.scaled(upper, model.n), q_lo, q_hi, max_cells,
                            solver=solver)
    if top.proven:
        return {"proven_factor": upper, "refuted_or_open_factor": None, "steps": 0,
                "meaning": f"the parameter set scaled by {upper:g} about the model's values is proven (the search "
                           f"stops there)"}
    used = 0
    for used in range(1, steps + 1):
        mid = 0.5 * (lo + hi)
        res = cover_implemented(model, gains, controller, timing, error.scaled(mid, model.n), q_lo, q_hi, max_cells,
                                solver=solver)
        lo, hi = (mid, hi) if res.proven else (lo, mid)
    return {"proven_factor": lo, "refuted_or_open_factor": hi, "steps": used,
            "meaning": f"the parameter set scaled by {lo:.4g} about the model's values (1, 0 kg) is proven; at "
                       f"{hi:.4g} it was not (unstable somewhere or not proven within {max_cells} cells)"}
