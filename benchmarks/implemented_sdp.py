"""The implemented loop's proof (DESIGN §13): the robust-Lyapunov SDP in its Kronecker form against the
Schur form it replaced (the baseline), side by side in the same run.

A cell whose change is dominated by a parameter interval gets a common P from an SDP over the vertices of its
zonotope (``verify.implemented._robust_lyapunov``); on arms at 1 kHz this SDP is 80–90 % of the proof's time.
The sampled decrease ``ρ²P − AᵀPA ⪰ I`` was a 2k × 2k Schur block per vertex; it is now k × k, with AᵀPA as
``mat((Aᵀ ⊗ Aᵀ) vec P)`` (still a cvxpy DPP problem). Both forms give a P that the same ball-arithmetic check
accepts or refuses; the script prints, per case, the cells evaluated and proven, the SDPs solved, the time,
and the ratio of the two times.

Case: the planar 2R (joint task) at 1 kHz with one sample of delay, joint stiffness within ±20 %, impedance
5 Hz, torque loop 20 Hz / ξ 0.7, a ±0.02 rad box, the first ``--cells`` cells of the branch and bound.

Usage: python benchmarks/implemented_sdp.py [--cells 150]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from flexcert import sim, tuning
from flexcert.verify import implemented as imp


def _schur_problem(k: int, count: int, continuous: bool):
    """The former SDP: the sampled decrease as the Schur block [[ρ²P − I, AᵀP], [PA, P]] ⪰ 0."""
    import cvxpy as cp

    P, kappa = cp.Variable((k, k), symmetric=True), cp.Variable()
    A = [cp.Parameter((k, k)) for _ in range(count)]
    scale = cp.Parameter(nonneg=True)
    eye = np.eye(k)
    cons = [P >> eye, kappa * eye - P >> 0]
    for Ai in A:
        cons.append(cp.bmat([[scale * P - eye, Ai.T @ P], [P @ Ai, P]]) >> 0)
    return cp.Problem(cp.Minimize(kappa), cons), P, A, scale


def _run(form: str, cells: int) -> dict:
    robot = sim.planar_2r(task="joint")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gains = tuning.tune(robot, torque_bandwidth_hz=20.0, torque_damping_ratio=0.7, impedance_bandwidth_hz=5.0,
                            impedance_damping_ratio=0.7, nominal_q=[0.2, 1.4])
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.8, 1.2))
    problem, solve, calls = imp._robust_lyapunov_problem, imp._robust_lyapunov, [0]
    imp._SDP_CACHE.clear()

    def counted(points, bound, timing):
        calls[0] += 1
        if form == "schur":       # the baseline sets A_i itself, not its Kronecker square
            prob, P, A, scale = imp._robust_lyapunov_problem(points[0].shape[0], len(points), False)
            for Ai, value in zip(A, points):
                Ai.value = value
            scale.value = (1.0 - bound) ** 2
            prob.solve(solver="CLARABEL")
            return None if P.value is None else np.asarray(P.value, dtype=float)
        return solve(points, bound, timing)

    if form == "schur":
        imp._robust_lyapunov_problem = _schur_problem
    imp._robust_lyapunov = counted
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cov = imp.cover_implemented(robot, gains, "decoupling", sim.Timing(1000.0, 1), error, [0.18, 1.38],
                                        [0.22, 1.42], max_cells=cells)
    finally:
        imp._robust_lyapunov_problem, imp._robust_lyapunov = problem, solve
        imp._SDP_CACHE.clear()
    return {"evaluated": cov.evaluated, "proven": cov.cells, "sdps": calls[0], "seconds": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=150)
    args = parser.parse_args()
    rows = {form: _run(form, args.cells) for form in ("schur", "kronecker")}
    print(f"{'form':10} {'evaluated':>9} {'proven':>7} {'SDPs':>5} {'time [s]':>9} {'s/SDP':>6}")
    for form, r in rows.items():
        print(f"{form:10} {r['evaluated']:9d} {r['proven']:7d} {r['sdps']:5d} {r['seconds']:9.1f} "
              f"{r['seconds'] / max(r['sdps'], 1):6.2f}")
    print(f"kronecker / schur time: {rows['kronecker']['seconds'] / rows['schur']['seconds']:.2f}")


if __name__ == "__main__":
    main()
