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

from flexcert._version import __version__ as toolkit_version
from flexcert.sim import GainSet, RobotModel, has_cascade_certificate, plain_data, require_type, torque_loop_matrix

from .attraction import AttractionResult
from .coverage import CoverageResult, coverage_weights
from .options import CertifyOptions
from .lmi import LMIResult, sample_margins
from .margins import tolerated_changes
from .region import Box, Region, RegionSamples
from .sdp import SolverStatus
from .spectra import lowest_samples
from .stages import (N_min_eigenvalues, attraction_stage, check_target, claimed_set, continuity_conditions,
                     coverage_conditions, coverage_stage, cross_check_conditions, exact_stage, float_recheck_stage, holds,
                     implementation_stage, input_conditions, lmi_stage, region_conditions, region_stage, rest_gain_stage,
                     solver_condition, FloatRecheck)
from .statements import Scope, continuous_scope, guarantees, implemented_only_scope, implemented_proven, law_text
from .torque_loop import torque_loop_conditions

__all__ = ["CERTIFICATE_FORMAT", "Certificate", "Rechecks", "certify"]

#: version 2 added ``verdict`` (certified | samples-only | not-certified) and ``scope``; 3 the inputs bound by hash
#: and the cell tree; 4 ``statements``, the guarantees with their kind, formulas and printed numbers
CERTIFICATE_FORMAT = "flexcert-certificate/4"


@dataclass(frozen=True)
class Rechecks:
    """The re-checks of the solver's answer: ``float_recheck`` (float64: P, Q, N at every sample) and ``exact``
    (exact rationals at the critical and worst samples, and the box coverage's weights); None where not run."""

    float_recheck: dict | None
    exact: dict | None

    def to_dict(self) -> dict:
        return {"float": self.float_recheck, "exact": self.exact}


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
    attraction : AttractionResult or None
        The region of attraction of a box certificate (:class:`~flexcert.verify.attraction.AttractionResult`):
        ``c_star``, the target, the admitted position and torque errors.
    implemented : dict or None
        The loop as implemented (DESIGN §13): ``coverage`` (``box``, ``global``, ``samples`` or ``none``), the
        proven ``margin`` and its unit, ``cells``, ``controller``, ``time``, ``parameters``, the evidence and,
        for a parameter set with intervals, ``scaling`` (the largest widening still proven).
    A, P, Q : ndarray
    region : dict
        Samples, worst configurations, σ̲, λ₁, λ₂.
    lmi : LMIResult
        The SDP's answer as the solver gave it (:class:`~flexcert.verify.lmi.LMIResult`: status, solver and
        version, rounds, critical samples, γ* with and without the back-off); never trusted: the conditions
        re-check it.
    rechecks : Rechecks
        The float and the exact re-check results.
    guarantees : tuple of Statement
        What is guaranteed (:class:`~flexcert.verify.statements.Statement`: kind, sentence, formulas, numbers);
        empty unless certified, one ``evidence-only`` statement for a samples-only verdict.
    scope : Scope
        What the verdict is about: controller, time model, plant model, configurations.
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
    lmi: LMIResult
    rechecks: "Rechecks"
    guarantees: tuple
    robot: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)
    input_sha256: str | None = None
    elapsed: float = 0.0
    scope: Scope | None = None
    verdict: str = "not-certified"
    gamma_at_rest: float | None = None
    margins: dict = field(default_factory=dict)
    attraction: AttractionResult | None = None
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
        mat = lambda M: None if M is None else np.asarray(M).tolist()  # noqa: E731
        return plain_data({"format": CERTIFICATE_FORMAT, "toolkit_version": toolkit_version, "input_sha256": self.input_sha256,
                "inputs": self.inputs, "verdict": self.verdict, "certified": self.certified, "coverage": self.coverage,
                "gamma": self.gamma,
                "gamma_at_rest": self.gamma_at_rest, "margins": self.margins,
                "attraction": None if self.attraction is None else self.attraction.to_dict(),
                "implemented": self.implemented,
                "conditions": [c.to_dict() for c in self.conditions],
                "failed": [c.name for c in self.failed],
                "matrices": {"A": mat(self.A), "P": mat(self.P), "Q": mat(self.Q)},
                "solver": {k: v for k, v in self.lmi.to_dict().items() if k not in ("P", "Q")},
                "region": self.region, "rechecks": self.rechecks.to_dict(),
                "guarantees": [g.text for g in self.guarantees], "statements": [g.to_dict() for g in self.guarantees],
                "scope": None if self.scope is None else self.scope.to_dict(), "robot": self.robot, "gains": self.gains,
                "elapsed": self.elapsed})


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
    check_target(opts.target_q, region, robot.n)
    samples, sigma_floor = region_stage(robot, gains, region, global_case, opts, progress)
    A = torque_loop_matrix(robot, gains)
    if not has_cascade_certificate(opts.controller):        # (10), or a user's law: the implemented loop's certificate
        return _implemented_only_certificate(robot, gains, region, samples, sigma_floor, global_case, A, opts,
                                             input_sha256, start, progress)
    conds = (input_conditions(robot, gains, samples) + torque_loop_conditions(robot, gains, opts.rate_hz)
             + region_conditions(robot, samples, sigma_floor, opts.chart_floor))
    lmi, gamma_inf = lmi_stage(A, samples, gains, conds, global_case, opts, progress)
    conds.append(solver_condition(lmi))
    conds += cross_check_conditions(lmi)
    floats = float_recheck_stage(robot, gains, samples, lmi)
    conds += floats.conditions
    coverage = coverage_stage(robot, gains, region, lmi, sigma_floor, global_case, opts, progress) if floats.ran else \
        CoverageResult("none", reason="not checked: the LMI was not solved")
    conds += coverage_conditions(coverage, sigma_floor, global_case, opts)
    implemented, implemented_conds = implementation_stage(robot, gains, samples, region, global_case, opts, progress,
                                                          prove=holds(conds))
    conds += implemented_conds
    exact, exact_condition = exact_stage(A, lmi, samples, floats.worst, opts, gains.Dd, coverage) \
        if floats.ran and holds(conds) \
        else (None, None)
    conds += [exact_condition] if exact_condition else []
    rest = rest_gain_stage(robot, gains, lmi, samples, global_case)
    attraction = attraction_stage(robot, gains, region, lmi, coverage, conds, exact, opts)
    conds += continuity_conditions(attraction)
    return _assemble(robot, gains, region, samples, sigma_floor, A, lmi, gamma_inf, conds, floats, coverage,
                     exact, opts, input_sha256, time.perf_counter() - start, rest, implemented, attraction)


def _implemented_only_certificate(robot, gains, region, samples, sigma_floor, global_case, A, opts,
                                  input_sha256, start, progress) -> Certificate:
    """The certificate that exists for the singular-perturbation controller (10), or any law but (11) (DESIGN §13):
    no LMI and no UGAS, only the implemented loop — its linearization at every set point of the box is
    exponentially stable for every plant of the set (continuous or sampled, with the delay), proven cell by cell."""
    law = law_text(opts.controller)
    conds = input_conditions(robot, gains, samples) + torque_loop_conditions(robot, gains, opts.rate_hz)
    implemented, imp_conds = implementation_stage(robot, gains, samples, region, global_case, opts, progress,
                                                  prove=holds(conds))
    conds += imp_conds
    verdict = ("certified" if implemented_proven(implemented) else "samples-only") if holds(conds) else "not-certified"
    coverage = implemented["coverage"] if implemented["coverage"] != "none" else "none"
    lmi = LMIResult(SolverStatus.NOT_RUN, None, None, None, solver=None,
                    message=f"not run: the {law} controller has no UGAS certificate (no Lyapunov function V_c of "
                            f"(28)); its certificate is the implemented loop's")
    lam1, lam2 = float(np.min(samples.lam_min)), float(np.max(samples.lam_max))
    region_summary = {**_claimed_region(region), "samples": int(samples.count), "sigma_floor": sigma_floor,
                      "samples_data": _figure_samples(robot, gains, samples, None),
                      "sigma_lower": float(np.min(samples.sigma_min)), "lambda_1": lam1, "lambda_2": lam2,
                      "worst": _worst_configurations(samples, None), "coverage": {"coverage": coverage}}
    said = guarantees(verdict, False, coverage=coverage, samples=int(samples.count), implemented=implemented)
    scope = implemented_only_scope(opts.controller, implemented)
    margins = {"gamma_at_rest": None, "implemented_loop": implemented, "gamma_to_infimum": None}
    return Certificate(verdict == "certified", coverage, conds, None, A, None, None, region_summary, lmi,
                       Rechecks(None, None), said, robot.describe(), gains.to_dict(), input_sha256,
                       time.perf_counter() - start, scope, verdict, None, margins, None, implemented)


def _assemble(robot, gains, region, samples, sigma_floor, A, lmi, gamma_inf, conds, floats, coverage, exact, opts,
              input_sha256, elapsed, rest: dict | None, implemented: dict | None, attraction=None) -> Certificate:
    """The verdict from the conditions and the coverage, and the certificate built once."""
    passed = holds(conds) and lmi.status == SolverStatus.OPTIMAL and exact is not None
    proven = coverage.coverage in ("global", "box") and (implemented is None or implemented_proven(implemented))
    verdict = ("certified" if proven else "samples-only") if passed else "not-certified"
    lam1, lam2 = float(np.min(samples.lam_min)), float(np.max(samples.lam_max))
    region_summary = {**_claimed_region(region), "samples": int(samples.count), "sigma_floor": sigma_floor,
                      "samples_data": _figure_samples(robot, gains, samples, lmi.Q if floats.ran else None),
                      "sigma_lower": float(np.min(samples.sigma_min)), "lambda_1": lam1, "lambda_2": lam2,
                      "worst": _worst_configurations(samples, floats, lmi.Q), "coverage": coverage.to_dict()}
    lmi = replace(lmi, gamma_samples_infimum=gamma_inf)
    said = guarantees(verdict, True, coverage=coverage.coverage, samples=int(samples.count), gamma=lmi.gamma,
                      lambda_1=lam1, lambda_2=lam2, rest=rest, implemented=implemented,
                      attraction=None if attraction is None else attraction.to_dict())
    scope = continuous_scope(coverage.coverage, opts.rate_hz, int(samples.count), robot.n, implemented)
    return Certificate(verdict == "certified", coverage.coverage, conds, lmi.gamma, A, lmi.P, lmi.Q, region_summary,
                       lmi, Rechecks(floats.data, exact), said, robot.describe(), gains.to_dict(),
                       input_sha256, elapsed, scope, verdict, rest and rest["value"],
                       _margins(robot, gains, samples, lmi, coverage, rest, implemented, verdict),
                       attraction, implemented)


def _claimed_region(region: Region) -> dict:
    """The box the rigorous stages proved (the region's bounds) and, when the region is not that box, the region
    the samples came from."""
    lo, hi = region.bounds()
    box = Box(lo, hi, samples=region.samples, seed=region.seed).to_dict()
    shape = region.to_dict()
    return {"box": box} if shape == box else {"box": box, "sampled_region": shape}


def _worst_configurations(samples: RegionSamples, floats: FloatRecheck | None, Q=None, k: int = 5) -> list[dict]:
    out = []
    low = _smallest(samples.sigma_min, k)
    margins = sample_margins(samples.S[low], Q) if Q is not None and floats is not None and floats.margins is not None \
        else [None] * len(low)
    for i, margin in zip(low, margins):
        out.append({"q": samples.q[i].tolist(), "sigma_min": float(samples.sigma_min[i]),
                    "lmi_margin": None if margin is None else float(margin), "why": "smallest σ_min(J)"})
    if floats is not None and floats.margins is not None:
        for i, margin in zip(floats.worst[:k], floats.margins[:k]):
            out.append({"q": samples.q[i].tolist(), "sigma_min": float(samples.sigma_min[i]),
                        "lmi_margin": float(margin), "why": "smallest LMI margin"})
    return out


def _smallest(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` smallest ``values``, ascending (NaN last, as argsort)."""
    if len(values) <= k:
        return np.argsort(values, kind="stable")
    part = np.argpartition(values, k - 1)[:k]
    return part[np.argsort(values[part], kind="stable")]


def _proven_ratio(samples: RegionSamples, lmi: LMIResult, coverage: CoverageResult) -> tuple[float, str]:
    """c with ``S(q) ⪰ c (Q⁻¹)_zz`` on the claimed set (global: the one block; otherwise the samples), and where
    it comes from (a box coverage reports no tolerated changes, :func:`_margins`): the smallest
    ``λ_min(W_RᵀS_iW_R)``, screened (:func:`~flexcert.verify.spectra.lowest_samples`)."""
    _, W_R = coverage_weights(np.eye(samples.S.shape[1]), lmi.Q)
    c = float(lowest_samples(samples.S.packed, samples.S.n, 1, B=W_R)[1][0])
    return c, ("every configuration (one block)" if coverage.coverage == "global" else "at the samples only")


def _margins(robot, gains, samples, lmi, coverage, rest: dict | None, implemented: dict | None, verdict) -> dict:
    """γ against its infimum, γ at rest, and the parameter changes the certified P tolerates."""
    out = {"gamma_at_rest": None if rest is None else dict(rest),
           "implemented_loop": implemented,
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
    keep = np.unique(np.concatenate([_smallest(samples.sigma_min, 50),
                                     np.linspace(0, N - 1, min(N, FIGURE_SAMPLES)).astype(int)]))
    n_min = None
    if Q is not None:
        n_min = N_min_eigenvalues(robot, gains, samples.q[keep], Q).tolist()
    margin = None if Q is None else sample_margins(samples.S[keep], Q).tolist()
    return {"q": samples.q[keep].tolist(), "sigma_min": samples.sigma_min[keep].tolist(), "N_min_eig": n_min,
            "lmi_margin": margin}
