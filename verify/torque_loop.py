"""The torque loop (13): ``z̈ + K_s ż + (K_t + K B⁻¹) z = 0``, ``A = [[0, I], [−(K_t + KB⁻¹), −K_s]]``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from flexcert.sim import GainSet, RobotModel, torque_loop_matrix
from flexcert.tuning import sampled_torque_loop_radius

from .conditions import Condition, definiteness_condition

__all__ = ["torque_loop_conditions", "discrete_torque_loop_radius"]


def discrete_torque_loop_radius(robot: RobotModel, gains: GainSet, rate_hz: float) -> float:
    """Spectral radius of the sampled-data torque loop at ``rate_hz`` (see :func:`tuning.sampled_torque_loop_radius`)."""
    return sampled_torque_loop_radius(robot, gains.Ks, gains.Kt, rate_hz)


def torque_loop_conditions(robot: RobotModel, gains: GainSet, rate_hz: float | None = None) -> list[Condition]:
    """Conditions of docs/theory.md §4.

    Sufficient for the torque loop: ``K_s ≻ 0`` and ``K_t + KB⁻¹ ≻ 0`` (then A
    is Hurwitz, which is what Lemma 2 needs). The paper's ``K_t ≻ 0`` is
    reported but not part of the verdict (docs/theory.md, errata). With ``rate_hz``
    the zero-order-hold sampled loop must be Schur stable.
    """
    A = torque_loop_matrix(robot, gains)
    conds = [
        definiteness_condition("torque_damping_Ks", gains.Ks, "K_s symmetric positive definite"),
        definiteness_condition("torque_stiffness_Kt_plus_KBinv", gains.Kt + np.diag(robot.K / robot.B),
                               "K_t + K B⁻¹ symmetric positive definite"),
    ]
    alpha = float(np.max(np.linalg.eigvals(A).real))
    conds.append(Condition("torque_loop_hurwitz", -alpha, 0.0,
                           f"A Hurwitz: max real part of eig(A) = {alpha:.6g} < 0 (value is −max Re)",
                           violation=f"max real part of eig(A) {alpha:.6g} ≥ 0"))
    paper = definiteness_condition("paper_Kt_positive", gains.Kt, "the paper's stricter K_t ≻ 0 (not required)")
    conds.append(replace(paper, in_verdict=False))
    if rate_hz is not None:
        rho = discrete_torque_loop_radius(robot, gains, rate_hz)
        conds.append(Condition("sampled_torque_loop_schur", 1.0 - rho, 0.0,
                               f"zero-order hold at {rate_hz:g} Hz: spectral radius {rho:.6g} < 1 (value is 1 − radius)",
                               violation=f"zero-order hold at {rate_hz:g} Hz: spectral radius {rho:.6g} ≥ 1"))
    return conds
