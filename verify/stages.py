"""The stages of :func:`flexcert.verify.certify` (docs/theory.md §4; docs/architecture.md, "verify"): each takes
what the earlier ones gave and returns its data and its conditions.

inputs → torque loop → region (samples) → LMI → float re-checks → coverage of the box → the loop as implemented →
exact re-check → γ at rest → region of attraction. A stage never decides the verdict: the conditions do
(:func:`holds`), and :mod:`flexcert.verify.certificate` assembles them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flexcert.sim import GainSet, InputError, RobotModel, SolverError

from . import exact as ex
from .attraction import region_of_attraction
from .conditions import Condition, check, definiteness_condition, float_tolerance
from .coverage import CoverageResult, cover_box
from .distributed import cell_map
from .implemented import (ImplementedCoverage, cover_implemented, implemented_samples, largest_parameter_scaling,
                          periodic_box)
from .lmi import LMIResult, lemma2_lmi, lowest_sample_margins, rest_values, solve_lmi
from .options import CertifyOptions
from .region import Box, Region, RegionSamples, evaluate_samples, lmi_blocks, region_bounds, rest_rates
from .sdp import SolverStatus
from .spectra import smallest_eigenvalues
from .statements import law_text, set_point_text

__all__ = ["EXACT_WORST", "REST_BATCH", "REST_SAMPLES", "largest_rest_value", "IMPLEMENTED_SAMPLES", "KINEMATICS_TOLERANCE",
           "FloatRecheck", "claimed_set", "check_target", "holds", "input_conditions", "region_conditions",
           "region_stage", "lmi_stage", "solver_condition", "cross_check_conditions", "float_recheck_stage",
           "kinematics_cross_check", "N_min_eigenvalues", "coverage_stage", "coverage_conditions", "rest_gain_stage",
           "implemented_box", "implementation_stage", "exact_stage", "attraction_stage", "continuity_conditions"]


#: number of worst-margin samples re-checked exactly in addition to the critical ones
EXACT_WORST = 8


def input_conditions(robot: RobotModel, gains: GainSet, samples: RegionSamples | None) -> list[Condition]:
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


def region_conditions(robot, samples: RegionSamples, sigma_floor: float, chart_floor: float) -> list[Condition]:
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


def _exact_recheck(A, P, Q, samples: RegionSamples, indices, Dd=None, weights: dict | None = None) -> dict:
    """Exact rational re-check: P ≻ 0, Q = −(AᵀP + PA) ≻ 0, the LMI blocks at ``indices`` and, for a box
    coverage, its float weights W_L, W_R."""
    Pr = ex.to_rational(0.5 * (P + P.T))
    Ar = ex.to_rational(A)
    Qr = ex.exact_lyapunov_Q(Ar, Pr)
    p_ok, p_piv = ex.exact_positive_definite(Pr)
    q_ok, q_piv = ex.exact_positive_definite(Qr)
    blocks = []
    R = ex.exact_zz_inverse(Qr) if q_ok else None       # the blocks by their Schur complement S − (Q⁻¹)_zz
    for i in indices:
        S = samples.S[i]
        ok, piv = ex.exact_lmi_block_definite(ex.to_rational(S), R, q_ok, q_piv)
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
                      "[[2JᵀD_dJ, E₁ᵀ], [E₁, Q]] in exact rationals (python-flint), LDLᵀ pivots with Q's rows "
                      "first: Q's (Q_smallest_pivot), then those of the Schur complement 2JᵀD_dJ − (Q⁻¹)_zz with Q⁻¹ "
                      "exact (each block's smallest_pivot)"}


def _exact_violation(exact: dict) -> str:
    bad = [name for name in ("P", "Q") if not exact[f"{name}_positive_definite"]]
    bad += [f"the LMI block at q = {np.round(b['q'], 6).tolist()}" for b in exact["blocks"] if not b["positive_definite"]]
    if exact.get("coverage_weights") and not exact["coverage_weights"]["passed"]:
        bad.append("the weights W_L, W_R of the box coverage")
    return "exact LDLᵀ found a pivot ≤ 0 in " + ", ".join(bad) if bad else ""


def claimed_set(robot: RobotModel, gains: GainSet, region: Region | None) -> tuple[Region, bool]:
    """The set the verdict claims: the box, or every configuration (joint space, constant D_d)."""
    gains.check_dimensions(robot.n, robot.task_dim)
    _check_finite(robot, gains)
    global_case = robot.task == "joint" and gains.damping_of_q is None
    if region is None:
        if not global_case:
            raise InputError("region", "a Cartesian task (or configuration-dependent D_d) needs a region box")
        region = Box(np.zeros(robot.n), np.zeros(robot.n), samples=1)
    region_bounds(region, robot.n)
    return region, global_case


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


def check_target(target_q, region: Region, n: int) -> None:
    if target_q is None:
        return
    if len(target_q) != n:
        raise InputError("target_q", f"expected {n} numbers (one per joint), got {len(target_q)}")
    q = np.asarray(target_q)
    lo, hi = region.bounds()
    if not (region.contains(q) and np.all(q >= lo) and np.all(q <= hi)):
        raise InputError("target_q", "expected a configuration inside the region box q_min ≤ q ≤ q_max")


def holds(conds) -> bool:
    return all(c.passed for c in conds if c.in_verdict)


def region_stage(robot, gains, region: Region, global_case: bool, opts: CertifyOptions, progress=None):
    """Samples of the region (one block when J ≡ I and D_d is constant) and the σ̲ floor."""
    samples = evaluate_samples(robot, gains, region, progress=progress)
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


def solver_condition(lmi: LMIResult) -> Condition:
    if lmi.solver == "lemma-2 closed form":
        return check("lmi_solver_status", True, f"P in closed form, no solver: {lmi.message}")
    return check("lmi_solver_status", lmi.status == SolverStatus.OPTIMAL,
                 f"SDP solved by constraint generation: {lmi.message} after {lmi.iterations} round(s), "
                 f"{len(lmi.critical)} critical sample(s)",
                 violation=lmi.message if lmi.status == SolverStatus.NOT_RUN else
                 f"the SDP was not solved to optimality: {lmi.message} after {lmi.iterations} round(s)")


def cross_check_conditions(lmi: LMIResult) -> list[Condition]:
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
    #: the smallest margins λ_min(2JᵀD_dJ − (Q⁻¹)_zz), ascending, at the samples ``worst`` (:data:`EXACT_WORST`)
    margins: np.ndarray | None = None
    worst: np.ndarray | None = None


def float_recheck_stage(robot, gains, samples: RegionSamples, lmi: LMIResult) -> FloatRecheck:
    """P ≻ 0, Q ≻ 0 and N(q) ≻ 0 at every sample, in float64 with tolerances scaled to the norms."""
    P, Q = lmi.P, lmi.Q
    if P is None or lmi.status != SolverStatus.OPTIMAL:
        return FloatRecheck(False, [])
    worst, margins = lowest_sample_margins(samples.S, Q, EXACT_WORST)   # the worst samples, screened
    tol = max(float_tolerance(S) for S in samples.S[worst])
    n_eigs = N_min_eigenvalues(robot, gains, samples.q[worst], Q).tolist()
    conds = [definiteness_condition("lyapunov_P_positive", P, "P ≻ 0 (float64 re-check)"),
             definiteness_condition("lyapunov_Q_positive", Q, "Q = −(AᵀP + PA) ≻ 0 (float64 re-check)"),
             Condition("N_positive_on_samples", float(margins.min()), tol,
                       f"N(q) ≻ 0 at all {samples.count} samples: min λ_min(2JᵀD_dJ − (Q⁻¹)_zz) (Schur "
                       f"complement of the LMI block); smallest eig N at the worst samples = {min(n_eigs):.6g}",
                       violation=f"N(q) not positive definite: λ_min(2JᵀD_dJ − (Q⁻¹)_zz) = {margins.min():.4g} "
                                 f"≤ {tol:.2g} at q = {np.round(samples.q[worst[0]], 6).tolist()}")]
    conds.append(kinematics_cross_check(robot, gains, samples, worst))
    data = {"P_min_eig": float(np.linalg.eigvalsh(P).min()), "Q_min_eig": float(np.linalg.eigvalsh(Q).min()),
            "N_min_eig_worst_samples": min(n_eigs), "lmi_margin_min": float(margins.min()),
            "samples_checked": int(samples.count), "tolerance": tol}
    return FloatRecheck(True, conds, data, margins, worst)


#: largest relative difference allowed between the per-sample pass's S and the backend's at the worst samples
KINEMATICS_TOLERANCE = 1e-9


def kinematics_cross_check(robot, gains, samples: RegionSamples, worst) -> Condition:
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


def N_min_eigenvalues(robot, gains, qs, Q) -> np.ndarray:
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


def coverage_stage(robot, gains, region: Region, lmi: LMIResult, sigma_floor: float, global_case: bool,
                   opts: CertifyOptions, progress=None) -> CoverageResult:
    """From samples to the claimed set: global, the whole box by bisection, or the samples only."""
    if global_case:
        return CoverageResult("global", reason="joint-space task with constant D_d: J ≡ I everywhere")
    if gains.damping_of_q is not None:
        return CoverageResult("samples", reason="configuration-dependent D_d: no Lipschitz bound on D_d(q), samples only")
    with cell_map(opts.workers, opts.scheduler, opts.client) as cells_elsewhere:
        return cover_box(robot, gains.Dd, lmi.Q, *region.bounds(), sigma_floor, opts.max_cells,
                         chart_floor=opts.chart_floor, progress=progress, cell_map=cells_elsewhere)


def coverage_conditions(coverage: CoverageResult, sigma_floor: float, global_case: bool,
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


#: configurations of the torus at which γ at rest is evaluated for a global certificate with M(q) varying
REST_SAMPLES = 4096

#: configurations whose X = JᵀD_dJM⁻¹ is evaluated at a time by :func:`largest_rest_value`
REST_BATCH = 256


def _kd_min(Kd) -> float:
    return float(np.linalg.eigvalsh(0.5 * (Kd + Kd.T)).min())


def largest_rest_value(robot, gains: GainSet, P: np.ndarray, qs: np.ndarray, norms: np.ndarray) -> float:
    """``max_i λ_max(T_iᵀPT_i)``, ``T_i = [I; X_i]``, over the configurations ``qs`` whose ``‖X_i‖_F`` are ``norms``.

    ``λ_max(TᵀPT) ≤ b(x) = λ_max(P_zz) + 2‖P_zḋ‖₂x + λ_max(P_ḋḋ)x²`` for any ``x ≥ ‖X‖₂``, increasing in x. X is
    evaluated again (:func:`rest_rates`) at the :data:`REST_BATCH` configurations of largest ``‖X_i‖_F`` first, then
    at every configuration whose bound ``b(‖X_i‖_F)`` is not below the largest value found: the others cannot reach
    it, so the maximum is every configuration's (NaN norms are always evaluated; the bound is raised by 1e-12
    relative for its own rounding).
    """
    n = P.shape[0] // 2
    Pzz, Pzd, Pdd = P[:n, :n], P[:n, n:], P[n:, n:]              # the bound's coefficients
    a0 = float(np.linalg.eigvalsh(0.5 * (Pzz + Pzz.T)).max())
    a1 = float(np.linalg.norm(Pzd, 2))
    a2 = max(float(np.linalg.eigvalsh(0.5 * (Pdd + Pdd.T)).max()), 0.0)
    x = np.where(np.isnan(norms), np.inf, norms)

    def largest(indices):
        top = -np.inf
        for start in range(0, len(indices), REST_BATCH):
            values = rest_values(P, rest_rates(robot, gains, qs[indices[start:start + REST_BATCH]]))
            if np.any(np.isnan(values)):
                return float("nan")
            top = max(top, float(values.max()))
        return top

    first = np.argpartition(-x, REST_BATCH - 1)[:REST_BATCH] if len(x) > REST_BATCH else np.arange(len(x))
    best = largest(first)
    if not np.isfinite(best):
        return best
    with np.errstate(over="ignore", invalid="ignore"):
        bound = (a0 + 2.0 * a1 * x + a2 * x * x) * (1.0 + 1e-12) + 1e-300
    rest = np.setdiff1d(np.flatnonzero(~(bound < best)), first)
    top = largest(rest) if len(rest) else best
    return top if math.isnan(top) else max(best, top)       # max(best, nan) would be best


def rest_gain_stage(robot, gains: GainSet, lmi: LMIResult, samples: RegionSamples, global_case: bool) -> dict | None:
    """γ for a start at rest on the target (DESIGN §6): the maximum of ``sqrt(λ_max(TᵀPT)/λ_min(K_d))``,
    ``T = [I; JᵀD_dJM⁻¹]``, over the configurations it is evaluated at, and a statement of which."""
    if lmi.P is None or lmi.status != SolverStatus.OPTIMAL:
        return None
    qs, where, proven = samples.q, f"at any of the {samples.count} sampled configurations of the region", False
    if global_case and getattr(robot.dynamics, "mass_matrix_is_constant", False):
        where, proven = "for every configuration (M constant)", True
    elif global_case:
        torus = evaluate_samples(robot, gains, Box(np.full(robot.n, -np.pi), np.full(robot.n, np.pi),
                                                   samples=REST_SAMPLES))
        qs = torus.q
        where = f"at any of {qs.shape[0]} sampled configurations of [−π, π]ⁿ"
    norms = samples.rest_rate_norm if qs is samples.q else torus.rest_rate_norm
    value = math.sqrt(max(largest_rest_value(robot, gains, lmi.P, qs, norms), 0.0) / _kd_min(gains.Kd))
    return {"value": value, "proven_everywhere": proven, "configurations": int(qs.shape[0]), "where": where}


#: configurations of the region's samples at which the implemented loop is evaluated as evidence (evenly thinned;
#: the box's corners × the parameter set's vertices and a local search come in addition)
IMPLEMENTED_SAMPLES = 400


def implemented_box(robot, region: Region, global_case: bool) -> tuple[np.ndarray, np.ndarray]:
    """The set points of the implemented-loop claim: the region's box, or (joint space without a box) a whole
    period of every joint."""
    q_lo, q_hi = region.bounds()
    if global_case and not np.any(q_hi > q_lo):
        return periodic_box(robot.n)
    return q_lo, q_hi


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
    controller = opts.controller
    if opts.implemented_loop is None:
        return None, []
    timing, error = opts.implemented_loop
    q_lo, q_hi = implemented_box(robot, region, global_case)
    qs = samples.q if not global_case else evaluate_samples(robot, gains, Box(q_lo, q_hi, samples=IMPLEMENTED_SAMPLES)).q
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
            "set_points": set_point_text(robot.n, q_lo, q_hi, cov.coverage),
            "configurations": int(evidence.points), "margin_min": float(worst_margin), "worst_q": list(worst_q),
            "worst_plant": worst_plant, "scaling": None}
    if cov.proven and not error.is_point and opts.parameter_scaling:
        data["scaling"] = largest_parameter_scaling(robot, gains, controller, timing, error, q_lo, q_hi,
                                                    max_cells=max(1, opts.implemented_cells // 4), solver=opts.solver)
    law = law_text(controller)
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


def attraction_stage(robot, gains, region: Region, lmi: LMIResult, coverage: CoverageResult, conds, exact,
                     opts: CertifyOptions):
    """The region of attraction inside a covered box (:mod:`.attraction`), or None."""
    if coverage.coverage != "box" or exact is None or not holds(conds):
        return None
    return region_of_attraction(robot, gains, region, lmi.P, opts.target_q, max_cells=opts.max_cells)


def continuity_conditions(attraction) -> list[Condition]:
    """A box on which the wrapped angle error can jump is refused: V_c (and the control law) jump there."""
    if attraction is None or attraction.error_continuous is None:
        return []
    return [check("task_error_continuous", attraction.error_continuous,
                  "the wrapped angle errors stay below π on the box (e(q), V_c continuous on R)",
                  violation=attraction.reason)]
