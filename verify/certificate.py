"""The stability certificate: every condition of docs/theory.md §4 with its number and margin.

``certified`` is True only if every condition that is part of the verdict
holds; a solver status alone never certifies: the solver's P is re-checked in
float64 (tolerance scaled to the norms) and, for a certified verdict, in exact
rational arithmetic.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from flexcert.sim import (GainSet, InputError, RobotModel, SolverError, has_cascade_certificate, plain_data,
                          require_type, torque_loop_matrix)

from . import exact as ex
from .conditions import Condition, check, definiteness_condition, float_tolerance
from .coverage import CoverageResult, cover_box
from .lmi import BLOCK, MARGIN, LMIResult, gamma_at_rest, lemma2_lmi, per_sample, sample_margins, solve_lmi
from .region import Region, RegionSamples, evaluate_samples, lmi_blocks, rest_rates
from .sdp import SolverStatus, sdp_solver
from .spectra import smallest_eigenvalues
from .torque_loop import torque_loop_conditions

__all__ = ["CERTIFICATE_FORMAT", "Certificate", "CertifyOptions", "FloatRecheck", "certify", "claimed_set",
           "region_stage", "lmi_stage", "float_recheck_stage", "coverage_stage", "exact_stage"]

#: version 2 added ``verdict`` (certified | samples-only | not-certified) and ``scope``
CERTIFICATE_FORMAT = "flexcert-certificate/3"   # 3: inputs bound by hash, the cell tree

#: number of worst-margin samples re-checked exactly in addition to the critical ones
EXACT_WORST = 8


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify`.

    Attributes
    ----------
    certified : bool
    coverage : {"global", "box", "samples"}
        What the verdict covers: every configuration (joint-space task,
        constant D_d), every point of the box, or the samples.
    conditions : list of Condition
    gamma : float or None
        Certified torque-error gain ``sqrt(λ_max(P_zz)/λ_min(K_d))``: ‖e(t)‖ ≤ γ‖z₀‖ for a start on
        the target with ``w(0) = (z₀, 0)`` (ż(0) = 0; not a start at rest).
    gamma_at_rest : float or None
        The same bound for a start at rest on the target (``ż(0) = JᵀD_dJM⁻¹z₀``): the maximum of
        ``sqrt(λ_max(TᵀPT)/λ_min(K_d))``, ``T = [I; JᵀD_dJM⁻¹]``, over the configurations in
        ``margins["gamma_at_rest"]`` (which says whether that is every configuration or samples).
    margins : dict
        How far the certified P is from failing: γ against its infimum, the relative changes of
        K, B, K_s, K_t it tolerates, the tolerated change of J.
    attraction : dict or None
        The region of attraction of a box certificate (:class:`~flexcert.verify.attraction.AttractionResult`):
        ``c_star``, the target, the admitted position and torque errors.
    implemented : dict or None
        The loop as implemented (DESIGN §13): ``coverage`` (``box``, ``global``, ``samples`` or ``none``), the
        proven ``margin`` and its unit, ``cells``, ``controller``, ``time``, ``parameters``, the evidence and,
        for a parameter set with intervals, ``scaling`` (the largest widening still proven).
    A, P, Q : ndarray
    region : dict
        Samples, worst configurations, σ̲, λ₁, λ₂.
    lmi : dict
        Solver name, version, status, iterations, critical samples.
    rechecks : dict
        Float and exact re-check results.
    guarantees : list of str
    inputs : dict or None
        The files it is about with their SHA-256 (``flexcert.reports.config.input_files``), set by the
        config layer; ``flexcert check`` compares them with the files.
    """

    certified: bool
    coverage: str
    conditions: list
    gamma: float | None
    A: np.ndarray
    P: np.ndarray | None
    Q: np.ndarray | None
    region: dict
    lmi: dict
    rechecks: dict
    guarantees: list
    robot: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)
    input_sha256: str | None = None
    elapsed: float = 0.0
    scope: dict = field(default_factory=dict)
    verdict: str = "not-certified"
    gamma_at_rest: float | None = None
    margins: dict = field(default_factory=dict)
    attraction: dict | None = None
    implemented: dict | None = None
    inputs: dict | None = None

    @property
    def failed(self) -> list:
        return [c for c in self.conditions if c.in_verdict and not c.passed]

    def __repr__(self) -> str:
        gamma = "None" if self.gamma is None else f"{self.gamma:.4g}"
        return (f"Certificate({self.verdict}, coverage={self.coverage!r}, "
                f"gamma={gamma}, failed={[c.name for c in self.failed]})")

    def to_dict(self) -> dict:
        """The versioned JSON certificate (README)."""
        from flexcert._version import __version__ as tv

        mat = lambda M: None if M is None else np.asarray(M).tolist()  # noqa: E731
        return plain_data({"format": CERTIFICATE_FORMAT, "toolkit_version": tv, "input_sha256": self.input_sha256,
                "inputs": self.inputs, "verdict": self.verdict, "certified": self.certified, "coverage": self.coverage,
                "gamma": self.gamma,
                "gamma_at_rest": self.gamma_at_rest, "margins": self.margins, "attraction": self.attraction,
                "implemented": self.implemented,
                "conditions": [c.to_dict() for c in self.conditions],
                "failed": [c.name for c in self.failed],
                "matrices": {"A": mat(self.A), "P": mat(self.P), "Q": mat(self.Q)},
                "solver": self.lmi, "region": self.region, "rechecks": self.rechecks,
                "guarantees": self.guarantees, "scope": self.scope, "robot": self.robot, "gains": self.gains,
                "elapsed": self.elapsed})


def _input_conditions(robot: RobotModel, gains: GainSet, samples: RegionSamples | None) -> list[Condition]:
    conds = [
        Condition("joint_stiffness_K", float(np.min(robot.K)), 0.0, "K diagonal, every k_i > 0",
                  violation=f"smallest k_i = {float(np.min(robot.K)):.6g} ≤ 0"),
        Condition("motor_inertia_B", float(np.min(robot.B)), 0.0, "B diagonal, every b_i > 0",
                  violation=f"smallest b_i = {float(np.min(robot.B)):.6g} ≤ 0"),
        definiteness_condition("impedance_stiffness_Kd", gains.Kd, "K_d symmetric positive definite"),
    ]
    if gains.damping_of_q is None or samples is None:
        conds.append(definiteness_condition("impedance_damping_Dd", gains.Dd, "D_d symmetric positive definite"))
    else:
        worst = min((definiteness_condition("impedance_damping_Dd", gains.damping(q), "D_d(q) symmetric positive "
                                            "definite at every sample") for q in samples.q), key=lambda c: c.margin)
        conds.append(worst)
    asym = float(np.max(np.abs(gains.Kt - gains.Kt.T)))
    tol = float_tolerance(gains.Kt)
    conds.append(Condition("torque_stiffness_Kt_symmetric", -asym, -tol, "K_t symmetric", ">=",
                           violation=f"max |K_t − K_tᵀ| = {asym:.3g} > {tol:.2g}"))
    return conds


def _region_conditions(robot, samples: RegionSamples, sigma_floor: float, chart_floor: float) -> list[Condition]:
    i = int(np.argmin(samples.sigma_min))
    worst_q = np.round(samples.q[i], 6).tolist()
    conds = [Condition("jacobian_nonsingular", float(samples.sigma_min[i]), sigma_floor,
                       f"σ_min(J(q)) ≥ σ̲ floor at every sample; worst q = {worst_q}", ">=",
                       violation=f"σ_min(J) = {samples.sigma_min[i]:.4g} < floor {sigma_floor:.4g} at q = {worst_q}")]
    lam1, lam2 = float(np.min(samples.lam_min)), float(np.max(samples.lam_max))
    ok = bool(lam1 > 0 and math.isfinite(lam2))
    conds.append(Condition("task_inertia_bounded", lam1 if ok else 0.0, 0.0,
                           f"0 < λ₁ ≤ eig Λ(q) ≤ λ₂ < ∞ at the samples: λ₁ = {lam1:.6g}, λ₂ = {lam2:.6g}",
                           violation=f"Λ(q) unbounded at a sample (J singular): λ₁ = {lam1:.6g}, λ₂ = {lam2:.6g}"))
    if robot.task_map.chart is not None:      # a task chart with its own singularity (ZYX Euler angles)
        j = int(np.argmin(samples.chart_margin))
        qj = np.round(samples.q[j], 6).tolist()
        conds.append(Condition("euler_chart_nonsingular", float(samples.chart_margin[j]), chart_floor,
                               f"|cos β| of the ZYX Euler angles away from 0 (Euler singularity); worst q = {qj}", ">=",
                               violation=f"|cos β| = {samples.chart_margin[j]:.4g} < {chart_floor:.4g} at q = {qj} "
                                         f"(near the Euler singularity)"))
    return conds


def _worst_configurations(samples: RegionSamples, margins: np.ndarray | None, k: int = 5) -> list[dict]:
    out = []
    for i in np.argsort(samples.sigma_min)[:k]:
        out.append({"q": samples.q[i].tolist(), "sigma_min": float(samples.sigma_min[i]),
                    "lmi_margin": None if margins is None else float(margins[i]), "why": "smallest σ_min(J)"})
    if margins is not None:
        for i in np.argsort(margins)[:k]:
            out.append({"q": samples.q[i].tolist(), "sigma_min": float(samples.sigma_min[i]),
                        "lmi_margin": float(margins[i]), "why": "smallest LMI margin"})
    return out


def _exact_recheck(A, P, Q, samples: RegionSamples, indices, Dd=None, weights: dict | None = None) -> dict:
    """Exact rational re-check: P ≻ 0, Q = −(AᵀP + PA) ≻ 0, the LMI blocks at ``indices`` and, for a box
    coverage, its float weights W_L, W_R."""
    Pr = ex.to_rational(0.5 * (P + P.T))
    Ar = ex.to_rational(A)
    Qr = ex.exact_lyapunov_Q(Ar, Pr)
    p_ok, p_piv = ex.exact_positive_definite(Pr)
    q_ok, q_piv = ex.exact_positive_definite(Qr)
    blocks = []
    for i in indices:
        S = samples.S[i]
        ok, piv = ex.exact_positive_definite(ex.exact_lmi_block(ex.to_rational(0.5 * (S + S.T)), Qr))
        blocks.append({"sample": int(i), "q": samples.q[i].tolist(), "positive_definite": bool(ok),
                       "smallest_pivot": float(piv)})
    cover = None if weights is None else ex.exact_coverage_weights(weights["W_L"], weights["W_R"], Dd, Qr,
                                                                    weights["eta"])
    return {"P_positive_definite": bool(p_ok), "P_smallest_pivot": float(p_piv),
            "Q_positive_definite": bool(q_ok), "Q_smallest_pivot": float(q_piv),
            "blocks": blocks, "coverage_weights": cover,
            "all_passed": bool(p_ok and q_ok and all(b["positive_definite"] for b in blocks)
                               and (cover is None or cover["passed"])),
            "method": "P rounded to its exact binary rational value; Q = −(AᵀP + PA) and the LMI blocks "
                      "[[2JᵀD_dJ, E₁ᵀ], [E₁, Q]] in exact rationals (python-flint), LDLᵀ pivots"}


def _exact_violation(exact: dict) -> str:
    bad = [name for name in ("P", "Q") if not exact[f"{name}_positive_definite"]]
    bad += [f"the LMI block at q = {np.round(b['q'], 6).tolist()}" for b in exact["blocks"] if not b["positive_definite"]]
    if exact.get("coverage_weights") and not exact["coverage_weights"]["passed"]:
        bad.append("the weights W_L, W_R of the box coverage")
    return "exact LDLᵀ found a pivot ≤ 0 in " + ", ".join(bad) if bad else ""


def _proven(implemented: dict) -> bool:
    """Whether the implemented loop's claim is proven for every set point and plant (not evidence only)."""
    return implemented.get("coverage") in ("box", "global")


def _implemented_claim(imp: dict) -> str:
    """What the implemented-loop proof established, in words (or that it is evidence only)."""
    if not _proven(imp):
        return (f"its linearization was evaluated at {imp['configurations']} evidence points only (smallest margin "
                f"{imp['margin_min']:.4g}, {imp['margin_unit']}): evidence, not a proof ({imp['reason']})")
    bound = (f"every eigenvalue has real part ≤ −{imp['margin']:.4g} 1/s" if imp["time"] == "continuous" else
             f"spectral radius ≤ 1 − {imp['margin']:.4g}")
    return (f"its linearization at {imp['set_points']} is exponentially stable for every true plant with "
            f"{imp['plant_text']}: {bound}, proven in ball arithmetic over {imp['cells']} cells (a local statement "
            f"about the linearization at each set point: it holds for initial states close enough to that equilibrium, "
            f"no region of attraction is claimed; not UGAS)")


def _scope(coverage: str, rate_hz, samples: int, n: int, implemented: dict | None = None) -> dict:
    """What the verdict is about: controller, time model, plant model and configurations."""
    configurations = {
        "global": "every configuration (joint-space task: J ≡ I, constant D_d)",
        "box": f"every configuration of the joint-space box q_min ≤ q ≤ q_max ({n} joints)",
        "samples": f"the {samples} sampled configurations of the box only: evidence, not a proof between samples",
        "none": "none: a condition before the LMI failed, so no configuration was certified",
    }[coverage]
    time_model = "continuous time"
    if rate_hz is not None:
        time_model += f"; the torque loop alone is also checked as sampled data at {rate_hz:g} Hz (zero-order hold)"
    model = "perfect model: the plant is the model the controller uses (no model error, no delay)"
    if implemented is not None:
        time_model = (f"UGAS, passivity and the bounds: continuous time, perfect model; the loop as implemented "
                      f"({implemented['time']}) only locally (not UGAS): {_implemented_claim(implemented)}")
        model = f"the guarantees: perfect model; the implemented loop: true plant with {implemented['plant_text']}"
    return {"controller": "decoupling torque controller (11) with the impedance law (21) after the compensation (6)",
            "time": time_model, "model": model, "configurations": configurations}


def _implemented_only_certificate(robot, gains, region, samples, sigma_floor, global_case, A, opts,
                                  input_sha256, start, progress) -> Certificate:
    """The certificate that exists for the singular-perturbation controller (10), or any law but (11) (DESIGN §13):
    no LMI and no UGAS, only the implemented loop — its linearization at every set point of the box is
    exponentially stable for every plant of the set (continuous or sampled, with the delay), proven cell by cell."""
    law = _law_text(opts.controller)
    conds = _input_conditions(robot, gains, samples) + torque_loop_conditions(robot, gains, opts.rate_hz)
    implemented, imp_conds = implementation_stage(robot, gains, samples, region, global_case, opts, progress,
                                                  prove=_holds(conds))
    conds += imp_conds
    verdict = ("certified" if _proven(implemented) else "samples-only") if _holds(conds) else "not-certified"
    coverage = implemented["coverage"] if implemented["coverage"] != "none" else "none"
    lmi = {"status": SolverStatus.NOT_RUN, "solver": None, "message": f"not run: the {law} controller has no UGAS "
           "certificate (no Lyapunov function V_c of (28)); its certificate is the implemented loop's"}
    lam1, lam2 = float(np.min(samples.lam_min)), float(np.max(samples.lam_max))
    region_summary = {"box": region.to_dict(), "samples": int(samples.count), "sigma_floor": sigma_floor,
                      "samples_data": _figure_samples(robot, gains, samples, None),
                      "sigma_lower": float(np.min(samples.sigma_min)), "lambda_1": lam1, "lambda_2": lam2,
                      "worst": _worst_configurations(samples, None), "coverage": {"coverage": coverage}}
    guarantees = [f"Implemented loop (local, linearized): the {law} loop as implemented "
                  f"({implemented['time']}): {_implemented_claim(implemented)}. No UGAS, passivity or error bound is "
                  f"claimed for this controller."] if verdict == "certified" else \
        [f"Evidence only: the implemented loop passed at {implemented['configurations']} points; this is not a "
         f"proof for the set points and plants between them, and no stability guarantee is given."] \
        if verdict == "samples-only" else []
    from flexcert.sim import CONTROLLERS

    equation = CONTROLLERS[opts.controller].equation
    scope = {"controller": f"{opts.controller} torque controller {equation}".rstrip()
                           + " with the impedance law (21) after the compensation (6)",
             "time": f"the loop as implemented ({implemented['time']}), locally: {_implemented_claim(implemented)}",
             "model": f"true plant with {implemented['plant_text']} (the controller uses the model)",
             "configurations": implemented["set_points"] if _proven(implemented) else
             f"{implemented['configurations']} evidence points only: not a proof between them"}
    margins = {"gamma_at_rest": None, "implemented_loop": implemented, "gamma_to_infimum": None}
    return Certificate(verdict == "certified", coverage, conds, None, A, None, None, region_summary, lmi,
                       {"float": None, "exact": None}, guarantees, robot.describe(), gains.to_dict(), input_sha256,
                       time.perf_counter() - start, scope, verdict, None, margins, None, implemented)


def _guarantees(gamma, lam1, lam2, coverage, joint_space, rest: dict, attraction=None) -> list[str]:
    if coverage == "global":
        stability = ("UGAS: the closed loop (22)-(23) with F_ext = 0 is uniformly globally asymptotically stable, for "
                     "every configuration (Prop. 1, Lyapunov function V_c of (28) with the certified P).")
    else:
        stability = ("Lyapunov decrease: with F_ext = 0, V_c of (28) with the certified P decreases at every state "
                     "with q in the box R (N(q) ≻ 0 at every point of R) away from the equilibrium (Prop. 1); "
                     "which initial states provably stay in R is the region of attraction below.")
    lines = [stability]
    if attraction is not None:
        lines.append(_attraction_text(attraction))
    return lines + [
        "Passivity: for ẋ_d = 0 the map F_ext → ė_x is passive with storage V_c (Prop. 2): "
        "V_c(t) − V_c(0) ≤ ∫ ė_xᵀF_ext dt" + ("." if coverage == "global" else ", while q stays in R."),
        "Error bound: ‖e_x(t)‖ ≤ sqrt(2 V_c(0) / λ_min(K_d)) for all t ≥ 0" +
        ("." if coverage == "global" else " while q stays in R (in particular inside the region of attraction)."),
        f"Torque-error gain: starting on the target with ė_x(0) = 0 and w(0) = (z₀, 0), i.e. torque error z₀ and "
        f"ż(0) = 0, ‖e_x(t)‖ ≤ γ ‖z₀‖ with γ = {gamma:.6g} (m or rad per N m). This is not a start at rest: "
        f"at rest ż(0) = JᵀD_dJM⁻¹z₀ ≠ 0." if gamma is not None else "Torque-error gain: not available.",
    ] + ([rest["statement"]] if rest.get("statement") else []) + _implemented_text(rest) + [
        f"Task inertia bounds used by V_c: λ₁ = {lam1:.6g}, λ₂ = {lam2:.6g} (measured at the samples; over a "
        f"compact region with J nonsingular Λ is bounded above and below by continuity).",
    ]


def _implemented_text(rest) -> list[str]:
    imp = rest.get("implemented")
    if not imp:
        return []
    return [f"Implemented loop (local, linearized): the {_law_text(imp['controller'])} loop as implemented ({imp['time']}): "
            f"{_implemented_claim(imp)}. The guarantees above are for the continuous loop with the perfect model."]


def _attraction_text(att) -> str:
    q = np.round(att.target_q, 6).tolist()
    if att.c_star is None:
        return f"Region of attraction: none claimed for the set point at q_d = {q}: {att.reason}."
    limit = ("the target q_d (f is one-to-one on R)" if att.one_to_one else
             "an equilibrium with f(q) = x_d, ė = 0, z = ż = 0 in R (f is not proven one-to-one on R, so it may be "
             "another configuration with the same task coordinates)")
    torque = ("" if att.max_torque_error is None else
              f" — for example a start at rest on the target with torque error ‖z₀‖ < {att.max_torque_error:.6g} N m")
    return (f"Region of attraction: for the set point x_d = f(q_d), q_d = {q}, every initial state with q(0) in R and "
            f"V_c(0) < c* = {att.c_star:.6g} J stays in R and converges to {limit}{torque}, or a start with ė = 0, "
            f"w = 0 and ‖e_x(0)‖ < {att.max_position_error:.6g} (m or rad). c* is a rigorous lower bound of the "
            f"minimum of ½eᵀK_de over the boundary of R (≤ {att.c_upper:.6g}).")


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

    def __post_init__(self):
        for name, low, strict in (("rate_hz", 0.0, True), ("sigma_floor", 0.0, True), ("chart_floor", 0.0, False),
                                  ("margin", 0.0, True), ("max_cells", 1, False), ("max_iters", 1, False),
                                  ("region_backoff", 0.0, False), ("gamma_slack", 0.0, True),
                                  ("implemented_cells", 1, False)):
            val = getattr(self, name)
            if val is None and name in ("rate_hz", "sigma_floor", "max_iters"):
                continue
            if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)) or \
                    not math.isfinite(val) or (val <= low if strict else val < low):
                raise InputError(name, f"expected a finite number {'>' if strict else '>='} {low:g}, got {val!r}")
        sdp_solver(self.solver)                       # InputError("solver", ...) naming the choices
        from flexcert.sim import CONTROLLERS

        if self.controller not in CONTROLLERS:
            raise InputError("controller", f"expected one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if not isinstance(self.parameter_scaling, bool):
            raise InputError("parameter_scaling", f"expected True or False, got {self.parameter_scaling!r}")
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise InputError("delay_samples", f"expected 0 or 1, got {self.delay_samples!r}")
        if self.delay_samples and self.rate_hz is None:
            raise InputError("delay_samples", "a delay needs a controller rate (rate_hz)")
        if self.plant is not None:
            from flexcert.sim import PlantError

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
        from flexcert.sim import Timing
        from flexcert.sim import PlantError

        if self.rate_hz is None and self.plant is None and has_cascade_certificate(self.controller):
            return None
        timing = Timing(self.rate_hz, self.delay_samples) if self.rate_hz is not None else Timing()
        return timing, self.plant or PlantError()


def certify(robot: RobotModel, gains: GainSet, region: Region | None = None, *, progress=None,
            input_sha256: str | None = None, **options) -> Certificate:
    """Certify a gain set (docs/theory.md §4): the stages inputs → torque loop → region → LMI →
    float re-checks → coverage → exact, each returning its conditions and data.

    ``region`` is the joint-space box (optional for a joint-space task with constant
    D_d, whose certificate is global); ``options`` are those of :class:`CertifyOptions`;
    ``progress(stage, done, total)`` is called as the stages advance (the library
    never prints). Returns a :class:`Certificate` whose ``verdict`` is ``certified``,
    ``samples-only`` or ``not-certified`` (``certified`` is True only for the first).
    """
    start = time.perf_counter()
    require_type(robot, RobotModel, "robot")
    require_type(gains, GainSet, "gains")
    if region is not None:
        require_type(region, Region, "region")
    opts = CertifyOptions(**options)
    region, global_case = claimed_set(robot, gains, region)
    _check_target(opts.target_q, region, robot.n)
    samples, sigma_floor = region_stage(robot, gains, region, global_case, opts, progress)
    A = torque_loop_matrix(robot, gains)
    if not has_cascade_certificate(opts.controller):        # (10), or a user's law: the implemented loop's certificate
        return _implemented_only_certificate(robot, gains, region, samples, sigma_floor, global_case, A, opts,
                                             input_sha256, start, progress)
    conds = (_input_conditions(robot, gains, samples) + torque_loop_conditions(robot, gains, opts.rate_hz)
             + _region_conditions(robot, samples, sigma_floor, opts.chart_floor))
    lmi, gamma_inf = lmi_stage(A, samples, gains, conds, global_case, opts, progress)
    conds.append(_solver_condition(lmi))
    conds += _cross_check_condition(lmi)
    floats = float_recheck_stage(robot, gains, samples, lmi)
    conds += floats.conditions
    coverage = coverage_stage(robot, gains, region, lmi, sigma_floor, global_case, opts, progress) if floats.ran else \
        CoverageResult("none", reason="not checked: the LMI was not solved")
    conds += _coverage_conditions(coverage, sigma_floor, global_case, opts)
    implemented, implemented_conds = implementation_stage(robot, gains, samples, region, global_case, opts, progress,
                                                          prove=_holds(conds))
    conds += implemented_conds
    exact, exact_condition = exact_stage(A, lmi, samples, floats.worst, opts, gains.Dd, coverage) \
        if floats.ran and _holds(conds) \
        else (None, None)
    conds += [exact_condition] if exact_condition else []
    rest = rest_gain_stage(robot, gains, lmi, samples, global_case)
    rest = dict(rest or {}, implemented=implemented)       # the implemented loop is reported even without a P
    attraction = attraction_stage(robot, gains, region, lmi, coverage, conds, exact, opts)
    conds += _continuity_condition(attraction)
    return _assemble(robot, gains, region, samples, sigma_floor, A, lmi, gamma_inf, conds, floats, coverage,
                     exact, opts, input_sha256, time.perf_counter() - start, rest, attraction)


def attraction_stage(robot, gains, region: Region, lmi: LMIResult, coverage: CoverageResult, conds, exact,
                     opts: CertifyOptions):
    """The region of attraction inside a covered box (:mod:`.attraction`), or None."""
    from .attraction import region_of_attraction

    if coverage.coverage != "box" or exact is None or not _holds(conds):
        return None
    return region_of_attraction(robot, gains, region, lmi.P, opts.target_q, max_cells=opts.max_cells)


def _continuity_condition(attraction) -> list[Condition]:
    """A box on which the wrapped angle error can jump is refused: V_c (and the control law) jump there."""
    if attraction is None or attraction.error_continuous is None:
        return []
    return [check("task_error_continuous", attraction.error_continuous,
                  "the wrapped angle errors stay below π on the box (e(q), V_c continuous on R)",
                  violation=attraction.reason)]


def rest_gain_stage(robot, gains: GainSet, lmi: LMIResult, samples: RegionSamples, global_case: bool) -> dict | None:
    """γ for a start at rest on the target (DESIGN §6): the maximum of ``sqrt(λ_max(TᵀPT)/λ_min(K_d))``,
    ``T = [I; JᵀD_dJM⁻¹]``, over the configurations it is evaluated at, and a statement of which."""
    if lmi.P is None or lmi.status != SolverStatus.OPTIMAL:
        return None
    qs, where, proven = samples.q, f"at any of the {samples.count} sampled configurations of the region", False
    if global_case and getattr(robot.dynamics, "mass_matrix_is_constant", False):
        where, proven = "for every configuration (M constant)", True
    elif global_case:
        torus = Region(np.full(robot.n, -np.pi), np.full(robot.n, np.pi), samples=REST_SAMPLES)
        qs = evaluate_samples(robot, gains, torus).q
        where = f"at any of {qs.shape[0]} sampled configurations of [−π, π]ⁿ"
    if qs is samples.q and samples.rest_rate is not None:
        value = gamma_at_rest(lmi.P, samples.rest_rate, gains.Kd)[0]
    else:   # X = JᵀD_dJM⁻¹ again, block by block (the samples keep S only): the largest value over all blocks
        value = max(gamma_at_rest(lmi.P, rest_rates(robot, gains, qs[i:i + BLOCK]), gains.Kd)[0]
                    for i in range(0, qs.shape[0], BLOCK))
    tail = "." if proven else " (the maximum over those configurations; between them it is evidence, not a proof)."
    return {"value": value, "proven_everywhere": proven, "configurations": int(qs.shape[0]), "where": where,
            "statement": f"Torque-error gain from rest: starting at rest (q̇ = θ̇ = 0) on the target with torque error "
                         f"z₀, ‖e_x(t)‖ ≤ γ_rest ‖z₀‖ with γ_rest = {value:.6g} (m or rad per N m), {where}{tail}"}


#: the samples keep X = JᵀD_dJM⁻¹ for γ at rest when it takes at most this many bytes (10⁵ samples of six joints:
#: 29 MB); above, γ at rest evaluates X again block by block, so that S stays the only per-sample matrix
REST_RATE_BYTES = 64 * 2 ** 20

#: configurations of the torus at which γ at rest is evaluated for a global certificate with M(q) varying
REST_SAMPLES = 4096


#: configurations of the region's samples at which the implemented loop is evaluated as evidence (evenly thinned;
#: the box's corners × the parameter set's vertices and a local search come in addition)
IMPLEMENTED_SAMPLES = 400


def _implemented_box(robot, region: Region, global_case: bool) -> tuple[np.ndarray, np.ndarray]:
    """The set points of the implemented-loop claim: the region's box, or (joint space without a box) a whole
    period of every joint."""
    from .implemented import periodic_box

    if global_case and not np.any(region.q_max > region.q_min):
        return periodic_box(robot.n)
    return region.q_min, region.q_max


def implementation_stage(robot, gains, samples: RegionSamples, region: Region, global_case: bool,
                         opts: CertifyOptions, progress=None, prove: bool = True):
    """The loop as implemented (rate, delay, plant error or parameter set; DESIGN §13): (data, conditions).

    Evidence first (:func:`flexcert.verify.implemented.implemented_samples`: corners × vertices, the region's
    samples, a local search), then the proof over the box × the parameter set
    (:func:`flexcert.verify.implemented.cover_implemented`), which alone decides: condition
    ``implemented_loop_stable`` fails where any point is unstable, ``implemented_loop_coverage`` unless the
    proof covers every set point and plant (with ``accept_samples`` it is noted instead, and the verdict is
    samples-only). Without ``prove`` (an earlier condition failed) only the evidence is evaluated. None, [] for
    the decoupling controller in continuous time with the perfect model (the certificate of the paper covers
    that loop).
    """
    from .implemented import ImplementedCoverage, cover_implemented, implemented_samples, largest_parameter_scaling

    controller = opts.controller
    if opts.implemented_loop is None:
        return None, []
    timing, error = opts.implemented_loop
    q_lo, q_hi = _implemented_box(robot, region, global_case)
    qs = samples.q if not global_case else evaluate_samples(robot, gains, Region(q_lo, q_hi, samples=IMPLEMENTED_SAMPLES)).q
    if qs.shape[0] > IMPLEMENTED_SAMPLES:
        qs = qs[np.linspace(0, qs.shape[0] - 1, IMPLEMENTED_SAMPLES).astype(int)]
    evidence = implemented_samples(robot, gains, controller, timing, error, q_lo, q_hi, qs)
    if evidence.margin > 0 and prove:
        cov = cover_implemented(robot, gains, controller, timing, error, q_lo, q_hi, opts.implemented_cells, progress,
                                solver=opts.solver)
    else:
        cov = ImplementedCoverage("none", controller, "", {}, "", reason="not run: " + (
            "the loop is unstable at an evidence point" if evidence.margin <= 0 else "an earlier condition failed"))
    unit = "1/s, −max Re λ" if timing.continuous else "1 − spectral radius"
    time_text = "continuous" if timing.continuous else f"{timing.rate_hz:g} Hz, delay {timing.delay_samples}"
    worst_q, worst_margin, worst_plant = evidence.worst_q, evidence.margin, evidence.worst_plant
    if cov.violation is not None and cov.violation["margin"] < worst_margin:
        worst_q, worst_margin, worst_plant = cov.violation["q"], cov.violation["margin"], cov.violation["plant"]
    data = {"coverage": cov.coverage, "controller": controller, "time": time_text, "parameters": error.to_dict(),
            "plant_text": error.describe(), "margin": cov.margin if cov.proven else None, "margin_unit": unit,
            "cells": cov.cells, "evaluated_cells": cov.evaluated, "open_cells": cov.open_cells,
            "elapsed": cov.elapsed, "reason": cov.reason, "violation": cov.violation,
            "set_points": _set_point_text(robot, q_lo, q_hi, cov.coverage),
            "configurations": int(evidence.points), "margin_min": float(worst_margin), "worst_q": list(worst_q),
            "worst_plant": worst_plant, "scaling": None}
    if cov.proven and not error.is_point and opts.parameter_scaling:
        data["scaling"] = largest_parameter_scaling(robot, gains, controller, timing, error, q_lo, q_hi,
                                                    max_cells=max(1, opts.implemented_cells // 4), solver=opts.solver)
    law = _law_text(controller)
    stable = Condition("implemented_loop_stable", float(worst_margin), 0.0,
                       f"the {law} loop as implemented ({time_text}; true plant: {data['plant_text']}), linearized: "
                       f"exponentially stable at every point tried ({evidence.points} evidence points: the box's "
                       f"corners × the parameter set's vertices, region samples, a local search; and the proof's cell "
                       f"centres): smallest margin {worst_margin:.4g} ({unit})",
                       violation=f"the implemented loop's linearization is unstable at the set point q = "
                                 f"{np.round(worst_q, 6).tolist()} with {worst_plant} (margin {worst_margin:.4g}, "
                                 f"{unit})")
    proof = check("implemented_loop_coverage", cov.proven,
                  f"proven for every set point and every plant of the set ({cov.reason})",
                  violation=f"not proven for every set point and plant: {cov.reason}",
                  in_verdict=not opts.accept_samples)
    return data, [stable, proof]


def _law_text(name: str) -> str:
    """A registered torque law as the certificate names it: ``decoupling (11)``."""
    from flexcert.sim import CONTROLLERS

    return f"{name} {CONTROLLERS[name].equation}".strip()


def _set_point_text(robot, q_lo, q_hi, coverage: str) -> str:
    if coverage == "global":
        return "every set point (the box spans a whole period of every joint)"
    return (f"every set point q of the joint-space box q_min ≤ q ≤ q_max ({robot.n} joints)"
            if np.any(np.asarray(q_hi) > np.asarray(q_lo)) else f"the set point q = {np.asarray(q_lo).tolist()}")


def _check_finite(robot, gains: GainSet) -> None:
    """Re-check, at certify time, that the robot's and the gains' numbers are finite (an object built
    elsewhere, or changed after construction, cannot smuggle a NaN past the conditions)."""
    arrays = {"stiffness": robot.K, "motor_inertia": robot.B, "Kd": gains.Kd, "Dd": gains.Dd, "Ks": gains.Ks,
              "Kt": gains.Kt}
    for name, value in arrays.items():
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise InputError(name, "expected finite numbers")
    q = np.zeros(robot.n)
    for name, value in (("mass_matrix", robot.mass_matrix(q)), ("gravity", robot.gravity(q))):
        if not np.all(np.isfinite(value)):
            raise InputError(f"robot.{name}", "expected finite numbers from the dynamics model at q = 0")


def _check_target(target_q, region: Region, n: int) -> None:
    if target_q is None:
        return
    if len(target_q) != n:
        raise InputError("target_q", f"expected {n} numbers (one per joint), got {len(target_q)}")
    q = np.asarray(target_q)
    if np.any(q < region.q_min) or np.any(q > region.q_max):
        raise InputError("target_q", "expected a configuration inside the region box q_min ≤ q ≤ q_max")


def _holds(conds) -> bool:
    return all(c.passed for c in conds if c.in_verdict)


def claimed_set(robot: RobotModel, gains: GainSet, region: Region | None) -> tuple[Region, bool]:
    """The set the verdict claims: the box, or every configuration (joint space, constant D_d)."""
    gains.check_dimensions(robot.n, robot.task_dim)
    _check_finite(robot, gains)
    global_case = robot.task == "joint" and gains.damping_of_q is None
    if region is None:
        if not global_case:
            raise InputError("region", "a Cartesian task (or configuration-dependent D_d) needs a region box")
        region = Region(np.zeros(robot.n), np.zeros(robot.n), samples=1)
    return region, global_case


def region_stage(robot, gains, region: Region, global_case: bool, opts: CertifyOptions, progress=None):
    """Samples of the region (one block when J ≡ I and D_d is constant) and the σ̲ floor."""
    keep_rest = (region.samples + 2 ** min(region.n, 10) + 1) * robot.n ** 2 * 8 <= REST_RATE_BYTES
    samples = evaluate_samples(robot, gains, region, progress=progress, rest_rate=keep_rest)
    if global_case:  # J ≡ I and constant D_d: one block for every configuration
        samples = samples.subset([0])
    floor = 1e-3 * float(np.median(samples.J_norm)) if opts.sigma_floor is None else float(opts.sigma_floor)
    return samples, floor


def lmi_stage(A, samples: RegionSamples, gains: GainSet, conds, global_case: bool, opts: CertifyOptions,
              progress=None) -> tuple[LMIResult, float | None]:
    """The SDP by constraint generation, once the earlier conditions hold; and γ without the back-off."""
    failed = [c.name for c in conds if c.in_verdict and not c.passed]
    if failed:
        return LMIResult(SolverStatus.NOT_RUN, None, None, None,
                         message="not run: the LMI needs " + ", ".join(failed) + " to hold first"), None
    if global_case:
        return _lemma2_stage(A, samples, gains, opts), None
    backoff = float(opts.region_backoff)

    def report_round(rounds, blocks, status):
        if progress:
            progress("lmi", rounds, blocks)

    lmi = solve_lmi(A, samples.S, gains.Kd, margin=opts.margin, max_iters=opts.max_iters, backoff=backoff,
                    solver=opts.solver, progress=report_round, slack=opts.gamma_slack)
    lmi = replace(lmi, backoff=backoff)
    if backoff > 0 and lmi.status == SolverStatus.OPTIMAL and lmi.gamma_infimum is not None:
        # no second SDP: the problem is homogeneous in P (P ⪰ 0, Q = −(AᵀP + PA) ⪰ c·E₁S_i⁻¹E₁ᵀ, minimise
        # λ_max(P_zz)), so its optimum for c = 1 + κ is (1 + κ) times the one for c = 1, and γ* scales by √(1 + κ)
        return lmi, lmi.gamma_infimum / math.sqrt(1.0 + backoff)
    return lmi, lmi.gamma_infimum


def _lemma2_stage(A, samples: RegionSamples, gains: GainSet, opts: CertifyOptions) -> LMIResult:
    """Joint space, constant D_d: the closed-form P (Lemma 2) with its margin, cross-checked by the SDP.

    The SDP cannot refuse here (the closed form is re-checked in float and exactly like any P);
    its γ must not be below the infimum γ* (beyond the solver's tolerance) — a test of both.
    """
    lmi = lemma2_lmi(A, samples.S[0], gains.Kd, opts.gamma_slack)
    try:
        sdp = solve_lmi(A, samples.S, gains.Kd, margin=opts.margin, max_iters=opts.max_iters, slack=0.0,
                        solver=opts.solver)
        check_sdp = {"status": sdp.status, "gamma": sdp.gamma,
                     "ratio_to_infimum": None if sdp.gamma is None else sdp.gamma / lmi.gamma_infimum}
    except SolverError as exc:
        check_sdp = {"status": "solver_error", "gamma": None, "ratio_to_infimum": None, "message": str(exc)}
    return replace(lmi, cross_check=check_sdp, gamma_infimum=lmi.gamma_infimum)


def _solver_condition(lmi: LMIResult) -> Condition:
    if lmi.solver == "lemma-2 closed form":
        return check("lmi_solver_status", True, f"P in closed form, no solver: {lmi.message}")
    return check("lmi_solver_status", lmi.status == SolverStatus.OPTIMAL,
                 f"SDP solved by constraint generation: {lmi.message} after {lmi.iterations} round(s), "
                 f"{len(lmi.critical)} critical sample(s)",
                 violation=lmi.message if lmi.status == SolverStatus.NOT_RUN else
                 f"the SDP was not solved to optimality: {lmi.message} after {lmi.iterations} round(s)")


def _cross_check_condition(lmi: LMIResult) -> list[Condition]:
    """The SDP against the closed-form infimum (Lemma 2): its γ may not be below γ* (solver tolerance 1e-3)."""
    cc = lmi.cross_check
    if not cc or cc.get("ratio_to_infimum") is None or cc["status"] != SolverStatus.OPTIMAL:
        return []
    ratio = float(cc["ratio_to_infimum"])
    return [Condition("lemma2_sdp_cross_check", ratio, 1.0 - 1e-3,
                      f"the SDP's γ is not below the closed-form infimum γ*: γ_SDP/γ* = {ratio:.6f}", ">=",
                      in_verdict=False, violation=f"the SDP's γ is {ratio:.6f} × the closed-form infimum: one of "
                                                  f"them is wrong (the certified P is checked independently)")]


@dataclass(frozen=True)
class FloatRecheck:
    """The float64 re-check of the solver's P, Q and of N at every sample."""

    ran: bool
    conditions: list
    data: dict | None = None
    margins: np.ndarray | None = None
    worst: np.ndarray | None = None


def float_recheck_stage(robot, gains, samples: RegionSamples, lmi: LMIResult) -> FloatRecheck:
    """P ≻ 0, Q ≻ 0 and N(q) ≻ 0 at every sample, in float64 with tolerances scaled to the norms."""
    P, Q = lmi.P, lmi.Q
    if P is None or lmi.status != SolverStatus.OPTIMAL:
        return FloatRecheck(False, [])
    margins = sample_margins(samples.S, Q)
    worst = np.argsort(margins)[:EXACT_WORST]
    tol = max(float_tolerance(S) for S in samples.S[worst])
    n_eigs = _N_min_eigs(robot, gains, samples.q[worst], Q).tolist()
    conds = [definiteness_condition("lyapunov_P_positive", P, "P ≻ 0 (float64 re-check)"),
             definiteness_condition("lyapunov_Q_positive", Q, "Q = −(AᵀP + PA) ≻ 0 (float64 re-check)"),
             Condition("N_positive_on_samples", float(margins.min()), tol,
                       f"N(q) ≻ 0 at all {samples.count} samples: min λ_min(2JᵀD_dJ − (Q⁻¹)_zz) (Schur "
                       f"complement of the LMI block); smallest eig N at the worst samples = {min(n_eigs):.6g}",
                       violation=f"N(q) not positive definite: λ_min(2JᵀD_dJ − (Q⁻¹)_zz) = {margins.min():.4g} "
                                 f"≤ {tol:.2g} at q = {np.round(samples.q[worst[0]], 6).tolist()}")]
    conds.append(_kinematics_cross_check(robot, gains, samples, worst))
    data = {"P_min_eig": float(np.linalg.eigvalsh(P).min()), "Q_min_eig": float(np.linalg.eigvalsh(Q).min()),
            "N_min_eig_worst_samples": min(n_eigs), "lmi_margin_min": float(margins.min()),
            "samples_checked": int(samples.count), "tolerance": tol}
    return FloatRecheck(True, conds, data, margins, worst)


#: largest relative difference allowed between the per-sample pass's S and the backend's at the worst samples
KINEMATICS_TOLERANCE = 1e-9


def _kinematics_cross_check(robot, gains, samples: RegionSamples, worst) -> Condition:
    """``S = 2JᵀD_dJ`` at the worst samples from the robot's own backend (Pinocchio for a URDF) against the per-sample
    pass, which may have used the compiled expressions (:meth:`~flexcert.sim.FlexiblePlant.kinematics_mass_batch`)."""
    qs = samples.q[worst]
    _, Js = robot.kinematics_batch(qs)
    S_ref = lmi_blocks(Js, gains.damping_batch(qs))
    dev = float(np.max(np.abs(S_ref - samples.S[worst])) / max(float(np.max(np.abs(S_ref))), 1e-300))
    return Condition("sample_kinematics_cross_check", -dev, -KINEMATICS_TOLERANCE,
                     f"S = 2JᵀD_dJ at the {len(worst)} worst samples from the robot's own backend agrees with the "
                     f"per-sample pass: relative difference {dev:.1e} ≤ {KINEMATICS_TOLERANCE:g} (value is −difference)",
                     ">=", violation=f"the per-sample pass's S differs from the backend's by {dev:.3g} (relative) at "
                                     f"the worst samples: the kinematics disagree")


def coverage_stage(robot, gains, region: Region, lmi: LMIResult, sigma_floor: float, global_case: bool,
                   opts: CertifyOptions, progress=None) -> CoverageResult:
    """From samples to the claimed set: global, the whole box by bisection, or the samples only."""
    if global_case:
        return CoverageResult("global", reason="joint-space task with constant D_d: J ≡ I everywhere")
    if gains.damping_of_q is not None:
        return CoverageResult("samples", reason="configuration-dependent D_d: no Lipschitz bound on D_d(q), samples only")
    return cover_box(robot, gains.Dd, lmi.Q, region.q_min, region.q_max, sigma_floor, opts.max_cells,
                     chart_floor=opts.chart_floor, progress=progress)


def _coverage_conditions(coverage: CoverageResult, sigma_floor: float, global_case: bool,
                         opts: CertifyOptions) -> list[Condition]:
    if global_case or coverage.reason.startswith("not checked"):
        return []
    if coverage.violation is not None:
        v = coverage.violation
        sigma = v["what"].startswith("σ")
        return [Condition("region_between_samples", float(v["sigma_min"] if sigma else v["margin"]),
                          float(sigma_floor if sigma else 0.0),
                          "every configuration between the samples passes (bisection of the box)",
                          ">=" if sigma else ">", violation=coverage.reason)]
    if coverage.coverage != "box":
        return [check("region_coverage", False, "every point of the box covered by the cell bounds (Taylor models, bisection)",
                      violation=coverage.reason, in_verdict=not opts.accept_samples)]
    return [check("region_coverage", True, coverage.reason)]


def exact_stage(A, lmi: LMIResult, samples: RegionSamples, worst, opts: CertifyOptions, Dd=None,
                coverage: CoverageResult | None = None):
    """Exact rational re-check at the critical and worst samples: (data, condition); data None when not run."""
    if not opts.exact:
        return None, check("exact_recheck", False, "exact rational re-check of P, Q and the LMI blocks",
                           violation="exact re-check not run (exact=False)")
    idx = sorted(set(lmi.critical) | set(int(i) for i in worst))
    weights = coverage.weights if coverage is not None and coverage.coverage == "box" else None
    data = _exact_recheck(A, lmi.P, lmi.Q, samples, idx, Dd, weights)
    return data, check("exact_recheck", data["all_passed"],
                       f"exact rational LDLᵀ of P, Q and the LMI blocks at {len(idx)} critical/worst samples"
                       + (", and the box coverage's weights" if weights else ""),
                       violation=_exact_violation(data))


def _assemble(robot, gains, region, samples, sigma_floor, A, lmi, gamma_inf, conds, floats, coverage, exact, opts,
              input_sha256, elapsed, rest=None, attraction=None) -> Certificate:
    """The verdict from the conditions and the coverage, and the certificate built once."""
    passed = _holds(conds) and lmi.status == SolverStatus.OPTIMAL and exact is not None
    implemented = rest.get("implemented")
    proven = coverage.coverage in ("global", "box") and (implemented is None or _proven(implemented))
    verdict = ("certified" if proven else "samples-only") if passed else "not-certified"
    lam1, lam2 = float(np.min(samples.lam_min)), float(np.max(samples.lam_max))
    region_summary = {"box": region.to_dict(), "samples": int(samples.count), "sigma_floor": sigma_floor,
                      "samples_data": _figure_samples(robot, gains, samples, lmi.Q if floats.ran else None),
                      "sigma_lower": float(np.min(samples.sigma_min)), "lambda_1": lam1, "lambda_2": lam2,
                      "worst": _worst_configurations(samples, floats.margins), "coverage": coverage.to_dict()}
    solver = lmi.to_dict()
    solver.pop("P"), solver.pop("Q")
    solver["gamma_samples_infimum"] = gamma_inf
    guarantees = (_guarantees(lmi.gamma, lam1, lam2, coverage.coverage, robot.task == "joint", rest, attraction)
                  if verdict == "certified" else
                  [f"Evidence only: every condition passed at the {samples.count} sampled configurations"
                   + ("" if implemented is None or _proven(implemented) else
                      " (and the implemented loop at its evidence points only)") + "; this is not a "
                   "proof for the configurations between them, and no stability guarantee is given."]
                  if verdict == "samples-only" else [])
    return Certificate(verdict == "certified", coverage.coverage, conds, lmi.gamma, A, lmi.P, lmi.Q, region_summary,
                       solver, {"float": floats.data, "exact": exact}, guarantees, robot.describe(), gains.to_dict(),
                       input_sha256, elapsed, _scope(coverage.coverage, opts.rate_hz, int(samples.count), robot.n,
                                                     rest.get("implemented")),
                       verdict, rest.get("value"),
                       _margins(robot, gains, samples, lmi, coverage, rest, verdict),
                       None if attraction is None else attraction.to_dict(), implemented)


def _proven_ratio(samples: RegionSamples, lmi: LMIResult, coverage: CoverageResult) -> tuple[float, str]:
    """c with ``S(q) ⪰ c (Q⁻¹)_zz`` on the claimed set (global: the one block; otherwise the samples), and where
    it comes from (a box coverage reports no tolerated changes, :func:`_margins`)."""
    from .coverage import coverage_weights

    _, W_R = coverage_weights(np.eye(samples.S.shape[1]), lmi.Q)
    c = float(per_sample(lambda Sb: smallest_eigenvalues(W_R.T @ Sb @ W_R), samples.S).min())
    return c, ("every configuration (one block)" if coverage.coverage == "global" else "at the samples only")


def _margins(robot, gains, samples, lmi, coverage, rest, verdict) -> dict:
    """γ against its infimum, γ at rest, and the parameter changes the certified P tolerates."""
    from .coverage import coverage_weights
    from .margins import tolerated_changes

    out = {"gamma_at_rest": None if "value" not in rest else {k: v for k, v in rest.items()
                                                                if k not in ("statement", "implemented")},
           "implemented_loop": rest.get("implemented"),
           "gamma_to_infimum": None if not lmi.gamma or not lmi.gamma_infimum else lmi.gamma / lmi.gamma_infimum}
    if verdict == "not-certified" or lmi.Q is None:
        return out
    if coverage.coverage == "box":
        # the box coverage's lower bound of σ_min(G) − 1 is where its bisection stopped (≈ 1e-5 on the UR5), not a
        # margin: changes derived from it (±0.0008 % for K) would be true but meaningless (DESIGN §13)
        out["tolerated_relative_change"] = out["tolerated_jacobian_change"] = None
        out["tolerated_changes_note"] = ("not reported for a box coverage: its lower bound of σ_min(G) − 1 is the "
                                         "bisection's stopping value, not a margin; a model error that is proven is "
                                         "the implemented loop's parameter set ([plant] intervals, implemented.scaling)")
        return out
    c, where = _proven_ratio(samples, lmi, coverage)
    out["tolerated_relative_change"] = tolerated_changes(robot.K, robot.B, gains.Ks, gains.Kt, lmi.P, lmi.Q, c,
                                                         blocks=[samples.S[0]] if coverage.coverage == "global" else None)
    W_L, W_R = coverage_weights(gains.Dd, lmi.Q)
    dJ = max(math.sqrt(max(c, 0.0)) - 1.0, 0.0) / (float(np.linalg.norm(W_L, 2)) * float(np.linalg.norm(W_R, 2)))
    out["tolerated_jacobian_change"] = {
        "absolute": dJ, "relative_to_largest_sampled_norm": dJ / float(np.max(samples.J_norm)),
        "condition_ratio": c, "ratio_from": where,
        "meaning": "N ≻ 0 still holds with the same P if J(q) is replaced by any J(q) + ΔJ with ‖ΔJ‖₂ below "
                   "'absolute' (σ_min(√2D_d^½ J R^−½) ≥ √c, minus ‖W_L‖‖W_R‖‖ΔJ‖₂)"}
    return out


#: configurations kept in the JSON for the region figures
FIGURE_SAMPLES = 2000


def _figure_samples(robot, gains, samples: RegionSamples, Q) -> dict:
    """A subsample (the worst first, then evenly spread) with σ_min(J) and λ_min(N) for the report's figures."""
    N = samples.count
    order = np.argsort(samples.sigma_min)
    keep = np.unique(np.concatenate([order[:50], np.linspace(0, N - 1, min(N, FIGURE_SAMPLES)).astype(int)]))
    n_min = None
    if Q is not None:
        n_min = _N_min_eigs(robot, gains, samples.q[keep], Q).tolist()
    margin = None if Q is None else sample_margins(samples.S[keep], Q).tolist()
    return {"q": samples.q[keep].tolist(), "sigma_min": samples.sigma_min[keep].tolist(), "N_min_eig": n_min,
            "lmi_margin": margin}


def _N_min_eigs(robot, gains, qs, Q) -> np.ndarray:
    """Smallest eigenvalue of N(J(q)) (:func:`~flexcert.verify.lmi.N_matrix`) at each configuration of qs (K, n)
    for the certified Q (float64, one batch)."""
    _, Js = robot.kinematics_batch(qs)
    n = Js.shape[2]
    Ds = gains.damping_batch(qs)
    upper = np.zeros((len(qs), n, 2 * n))
    upper[:, :, :n] = -0.5 * np.linalg.inv(np.swapaxes(Js, 1, 2))          # −½ J⁻ᵀ E₁ᵀ
    N = np.zeros((len(qs), 3 * n, 3 * n))
    N[:, :n, :n] = Ds
    N[:, :n, n:] = upper
    N[:, n:, :n] = np.swapaxes(upper, 1, 2)
    N[:, n:, n:] = 0.5 * Q
    return smallest_eigenvalues(N)
