"""The Lyapunov/LMI part of the certificate (docs/theory.md §4).

Find P ≻ 0 with ``Q = −(AᵀP + PA) ≻ 0`` and, at every sample ``q_i``,

    [[2 J_iᵀ D_d J_i, E₁ᵀ], [E₁, Q]] ≻ 0     (⇔ N(q_i) ≻ 0, docs/theory.md §2-4),

minimising ``λ_max(P_zz)``, i.e. the torque-error gain
``γ = sqrt(λ_max(P_zz) / λ_min(K_d))``. Solved with Clarabel by
constraint generation: the SDP holds the blocks of a few critical samples;
all samples are tested with a vectorised check (``S_i ≻ (Q⁻¹)_zz``, the
Schur complement), violators are added, and the loop repeats.

Two equivalent forms of the sample constraints (``formulation``):

- ``blocks``: the 3n×3n block above per sample;
- ``schur`` (the default): by the Schur complement the block is ``Q ≻ E₁S_i⁻¹E₁ᵀ``, and with
  one n×n epigraph variable Y this is ``Q ⪰ E₁YE₁ᵀ + margin``, ``Y ⪰ S_i⁻¹ + margin`` — one n×n
  cone per sample instead of a 3n×3n block (equivalent: take ``Y = ((Q⁻¹)_zz)⁻¹``), built in
  Clarabel's conic form directly (the blocks go through cvxpy: an independent construction). When the
  solver does not end ``optimal`` on it (many near-duplicate cones can end ``AlmostSolved``),
  or an ``S_i`` is too ill-conditioned to invert accurately, the round is solved again with the
  blocks. Either way the verdict re-checks P and Q itself (float and exact), never the status.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from flexcert.sim import SolverError

from .sdp import SDP_SOLVERS, SolverStatus, sdp_solver, solve_problem
from .packed import SymmetricBatch
from .spectra import largest_eigenvalues, lowest_samples, smallest_eigenvalues, smallest_pivots

__all__ = ["LMIResult", "N_matrix", "sample_margins", "lowest_sample_margins", "sample_pivots", "solve_lmi", "joint_space_lyapunov_bound", "scaling_matrix",
           "lyapunov_solution", "strict_backoff", "lemma2_lmi", "GAMMA_SLACK", "gamma_at_rest", "rest_values"]

#: relative margin added to the strict inequalities
MARGIN = 1e-6

#: the certified P backs off from the γ-optimal boundary: γ at most this much (relative) above the optimum
GAMMA_SLACK = 0.01


@dataclass
class LMIResult:
    """Outcome of :func:`solve_lmi`.

    Attributes
    ----------
    status : str
        ``optimal``, ``optimal_inaccurate``, ``infeasible``, ``user_limit``,
        ``solver_error``, ...
    P, Q : ndarray or None
    gamma : float or None
        ``sqrt(λ_max(P_zz) / λ_min(K_d))``.
    critical : list of int
        Indices of the samples whose blocks are in the final SDP.
    iterations : int
        Constraint-generation rounds.
    solver_iterations : int
        Interior-point iterations summed over rounds.
    message : str
    gamma_samples_infimum : float or None
        γ* of the samples without the region back-off κ (set by certify's LMI stage).
    """

    status: str
    P: np.ndarray | None
    Q: np.ndarray | None
    gamma: float | None
    critical: list = field(default_factory=list)
    iterations: int = 0
    solver_iterations: int = 0
    solve_time: float = 0.0
    message: str = ""
    solver: str = "clarabel"
    solver_version: str = ""
    backoff: float = 0.0
    gamma_infimum: float | None = None
    cross_check: dict | None = None
    formulation: str = "blocks"
    gamma_samples_infimum: float | None = None

    def to_dict(self) -> dict:
        return {"status": self.status, "P": None if self.P is None else self.P.tolist(),
                "Q": None if self.Q is None else self.Q.tolist(), "gamma": self.gamma, "critical": list(self.critical),
                "iterations": self.iterations, "solver_iterations": self.solver_iterations,
                "solve_time": self.solve_time, "message": self.message, "solver": self.solver,
                "solver_version": self.solver_version, "region_backoff": self.backoff,
                "gamma_infimum": self.gamma_infimum, "cross_check": self.cross_check, "formulation": self.formulation,
                "gamma_samples_infimum": self.gamma_samples_infimum}


def N_matrix(Dd: np.ndarray, J: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``N(J) = [[D_d, −½J⁻ᵀE₁ᵀ], [−½E₁J⁻¹, ½Q]]`` (docs/theory.md §2-4; the paper's §V-A prints it wrong).

    ``V̇_c = −ξᵀNξ`` with ``ξ = (ė_x, z, ż)``.
    """
    n = Dd.shape[0]
    E1 = np.vstack([np.eye(n), np.zeros((n, n))])
    upper = -0.5 * np.linalg.solve(J.T, E1.T)          # −½ J⁻ᵀ E₁ᵀ, by a solve
    return np.block([[Dd, upper], [upper.T, 0.5 * Q]])


#: samples among which constraint generation picks its first one (the weakest damped)
START_SAMPLES = 8192

#: samples per block of the per-sample passes over S (their temporaries stay a few MB, never a copy of S)
BLOCK = 32768


def per_sample(fn, *arrays) -> np.ndarray:
    """``fn`` applied to consecutive blocks of :data:`BLOCK` samples of the leading axis of ``arrays``, results
    concatenated: a vectorised per-sample pass whose temporaries are one block's, not the whole batch's."""
    N = arrays[0].shape[0]
    if N <= BLOCK:                 # a[:N] is a view of an array, the full matrices of a SymmetricBatch
        return fn(*(a[:N] for a in arrays))
    return np.concatenate([fn(*(a[i:i + BLOCK] for a in arrays)) for i in range(0, N, BLOCK)])


def _zz_inverse(Q: np.ndarray) -> np.ndarray:
    n = Q.shape[0] // 2
    R = np.linalg.inv(Q)[:n, :n]
    return 0.5 * (R + R.T)


def sample_margins(S: np.ndarray, Q: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Vectorised per-sample margin ``λ_min(scale·S_i − (Q⁻¹)_zz)``; N(q_i) ≻ 0 iff it is > 0 (given Q ≻ 0)."""
    R = _zz_inverse(Q)
    return per_sample(lambda Sb: smallest_eigenvalues(scale * Sb - R), S)


def lowest_sample_margins(S, Q: np.ndarray, k: int, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` samples with the smallest margin ``λ_min(scale·S_i − (Q⁻¹)_zz)`` and those margins, ascending: the
    same as the k smallest of :func:`sample_margins` (to rounding), screened by a Cholesky factorization per sample
    (:func:`~flexcert.verify.spectra.lowest_samples`)."""
    S = SymmetricBatch.from_full(S)
    return lowest_samples(S.packed, S.n, k, C=-_zz_inverse(Q), a=scale)


def sample_pivots(S, Q: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Smallest LDLᵀ pivot of ``scale·S_i − (Q⁻¹)_zz`` per sample (compiled): > 0 iff N(q_i) ≻ 0.

    Cheaper than eigenvalues; used to find violated samples in constraint generation.
    """
    S = SymmetricBatch.from_full(S)
    return smallest_pivots(S.packed, S.n, -_zz_inverse(Q), scale)


def _violated_samples(S: SymmetricBatch, Q: np.ndarray, scale: float) -> np.ndarray:
    """The samples where ``scale·S_i − (Q⁻¹)_zz`` is not positive definite, most violated first (smallest LDLᵀ
    pivot; NaN first)."""
    piv = sample_pivots(S, Q, scale)
    bad = np.flatnonzero(~(piv > 0))
    return bad[np.argsort(np.where(np.isnan(piv[bad]), -np.inf, piv[bad]), kind="stable")]


def scaling_matrix(A: np.ndarray) -> np.ndarray:
    """``T = diag(I, I/ω)`` for the state ``w̃ = (z, ż/ω)``, ω² = ‖K_t + KB⁻¹‖ (conditioning only)."""
    n = A.shape[0] // 2
    omega = np.sqrt(max(np.linalg.norm(A[n:, :n], 2), 1e-12))
    return np.diag(np.concatenate([np.ones(n), np.full(n, 1.0 / omega)]))


def joint_space_lyapunov_bound(A: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Lemma-2 path for a single block S (e.g. J ≡ I): P* with ``AᵀP + PA = −E₁S⁻¹E₁ᵀ``.

    For a fixed Q the Lyapunov equation has one P; P grows with Q in the
    Loewner order, and the LMI needs ``Q ⪰ E₁S⁻¹E₁ᵀ``, so P* is the infimum of
    the feasible P (docs/theory.md §4, "Lemma 2 path").
    """
    n = S.shape[0]
    E1 = np.vstack([np.eye(n), np.zeros((n, n))])
    return lyapunov_solution(A, E1 @ np.linalg.inv(S) @ E1.T)


def lyapunov_solution(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The P of ``AᵀP + PA = −Q`` (A Hurwitz), symmetrized: ``scipy.linalg.solve_continuous_lyapunov(A.T, −Q)``,
    what ``control.lyap(A.T, Q)`` calls without slycot (DESIGN §4 names both). certify does not import python-control
    for it: that import alone is ~120 MB of resident memory (benchmarks/certify_scale.py (d))."""
    from scipy.linalg import solve_continuous_lyapunov

    Qs = 0.5 * (Q + Q.T)
    P = solve_continuous_lyapunov(np.asarray(A, dtype=float).T, -Qs)
    return 0.5 * (P + P.T)


def strict_backoff(A: np.ndarray, P: np.ndarray, slack: float = GAMMA_SLACK) -> tuple[np.ndarray, dict]:
    """Move P off the γ-optimal boundary: ``P' = (1 + ε)P + δP_T`` with ``AᵀP_T + P_TA = −TᵀT``
    (T the conditioning scaling of :func:`scaling_matrix`).

    Then ``Q' = (1 + ε)Q + δTᵀT``: every LMI of P holds with the relative margin ε (the N
    condition ``(Q'⁻¹)_zz ⪯ (Q⁻¹)_zz / (1 + ε)``) and Q' ≻ 0 with at least δ in scaled
    coordinates, while ``λ_max(P'_zz) ≤ (1 + slack)² λ_max(P_zz)``, so γ grows by at most
    the factor ``1 + slack``. Returns P' and ``{epsilon, delta}``.
    """
    n = A.shape[0] // 2
    T = scaling_matrix(A)
    P_T = lyapunov_solution(A, T.T @ T)
    budget = (1.0 + slack) ** 2 - 1.0
    eps = 0.5 * budget
    top = float(np.linalg.eigvalsh(P[:n, :n]).max())
    delta = 0.5 * budget * top / float(np.linalg.eigvalsh(P_T[:n, :n]).max())
    P2 = (1.0 + eps) * P + delta * P_T
    return 0.5 * (P2 + P2.T), {"epsilon": eps, "delta": delta}


def lemma2_lmi(A: np.ndarray, S: np.ndarray, Kd: np.ndarray, slack: float = GAMMA_SLACK) -> "LMIResult":
    """Lemma-2 path (J ≡ I, constant D_d, one block ``S = 2D_d``): the infimum P* of
    :func:`joint_space_lyapunov_bound`, backed off by :func:`strict_backoff` (γ within ``slack``
    of the infimum ``γ*``). Closed form, no solver: float and exact re-checks follow as for the SDP.
    """
    start = time.perf_counter()
    kd_min = float(np.linalg.eigvalsh(0.5 * (Kd + Kd.T)).min())
    P_star = joint_space_lyapunov_bound(A, S)
    P, info = strict_backoff(A, P_star, slack)
    Q = -(A.T @ P + P @ A)
    res = LMIResult(SolverStatus.OPTIMAL, P, 0.5 * (Q + Q.T), _gamma(P, kd_min), [0], 1, 0,
                    time.perf_counter() - start, "closed form (Lemma 2): P* from the Lyapunov equation with "
                    "Q* = E₁(2D_d)⁻¹E₁ᵀ, backed off by ε = {:.3g}, δ = {:.3g}".format(info["epsilon"], info["delta"]),
                    solver="lemma-2 closed form")
    res.gamma_infimum = _gamma(P_star, kd_min)
    return res


#: an S_i with a condition number above this is not inverted for the Schur form (the blocks are used)
SCHUR_CONDITION_LIMIT = 1e10


def _solve_sdp(A_s, S_list, margin, max_iters, verbose=False, form="blocks", solver=SDP_SOLVERS["clarabel"]):
    """One SDP in scaled coordinates on the given samples (module docstring: ``form`` is ``blocks`` or
    ``schur``, the latter Clarabel's own conic form), by ``solver`` (:mod:`flexcert.verify.sdp`). Returns
    (status, P̃, t, iters, message)."""
    m = A_s.shape[0]
    n = m // 2
    E1 = np.vstack([np.eye(n), np.zeros((n, n))])
    # normalise P by the Lemma-2 solution at the sample with the weakest damping, so the variables are O(1)
    worst = min(S_list, key=lambda S: float(np.linalg.eigvalsh(S)[0]))
    p0 = float(np.linalg.norm(joint_space_lyapunov_bound(A_s, worst), 2))
    q0 = float(np.linalg.norm(A_s.T @ np.eye(m) + A_s, 2))
    if form == "schur":
        return _solve_schur(A_s, S_list, margin, max_iters, verbose, p0, q0)
    import cvxpy as cp            # the blocks only: certify's default path does not load cvxpy (~80 MB)

    Ph = cp.Variable((m, m), symmetric=True)
    t = cp.Variable()
    Qh = -(A_s.T @ Ph + Ph @ A_s)
    cons = [Ph >> margin * np.eye(m), Qh >> margin * q0 * np.eye(m), Ph[:n, :n] << t * np.eye(n)]
    built = f"blocks: {len(S_list)} {3 * n}×{3 * n} block(s)"
    for S in S_list:
        # congruence diag(a^-½ I, a^½ I) balances the block: [[S/a, E₁ᵀ], [E₁, a Q]] (a = ‖S‖), Q = p0 Q̂
        a = float(np.linalg.norm(S, 2))
        blk = cp.bmat([[S / a, E1.T], [E1, (a * p0) * Qh]])
        cons.append(0.5 * (blk + blk.T) >> margin * np.eye(3 * n))
    prob = cp.Problem(cp.Minimize(t), cons)
    status, iters = solve_problem(prob, solver, max_iters, verbose)
    if Ph.value is None:
        return status, None, None, iters, f"solver status {status} ({built})"
    return status, p0 * np.array(Ph.value), p0 * float(t.value), iters, f"solver status {status} ({built})"


#: Clarabel's statuses in canonical terms (as cvxpy maps them; a numerical failure is a status here, so the
#: round falls back to the blocks, which cvxpy solves and where a crash raises)
_CLARABEL_STATUS = {"Solved": SolverStatus.OPTIMAL, "AlmostSolved": SolverStatus.OPTIMAL_INACCURATE,
                    "PrimalInfeasible": SolverStatus.INFEASIBLE, "AlmostPrimalInfeasible": SolverStatus.INFEASIBLE_INACCURATE,
                    "DualInfeasible": SolverStatus.UNBOUNDED, "AlmostDualInfeasible": SolverStatus.UNBOUNDED_INACCURATE,
                    "MaxIterations": SolverStatus.USER_LIMIT, "MaxTime": SolverStatus.USER_LIMIT}


def _svec_basis(r: int):
    """Clarabel's ``PSDTriangleConeT`` coordinates of an r×r symmetric matrix: the upper triangle column by
    column, off-diagonal entries times √2. Returns (rows, cols, scale)."""
    rows, cols = np.triu_indices(r)
    order = np.lexsort((rows, cols))                      # column-major: (0,0), (0,1), (1,1), (0,2), ...
    rows, cols = rows[order], cols[order]
    return rows, cols, np.where(rows == cols, 1.0, np.sqrt(2.0))


def _svec(Ms: np.ndarray) -> np.ndarray:
    """``svec`` of each symmetric matrix of a batch (K, r, r) → (K, r(r+1)/2)."""
    rows, cols, scale = _svec_basis(Ms.shape[-1])
    return Ms[..., rows, cols] * scale


def _symmetric_basis(r: int) -> np.ndarray:
    """The basis E_k = e_ie_jᵀ + e_je_iᵀ (i < j), e_ie_iᵀ of the r×r symmetric matrices, in ``svec`` order."""
    rows, cols, _ = _svec_basis(r)
    E = np.zeros((len(rows), r, r))
    E[np.arange(len(rows)), rows, cols] = 1.0
    E[np.arange(len(rows)), cols, rows] = 1.0
    return E


def _solve_schur(A_s, S_list, margin, max_iters, verbose, p0, q0):
    """The Schur (epigraph) form in Clarabel's own conic form: minimise t over x = (P̂, Ŷ, t) (the
    symmetric matrices by their upper triangles) subject to ``b − Ax ∈`` PSD cones, one per matrix
    inequality (module docstring): P̂ ⪰ margin·I, Q̂ ⪰ margin·q0·I, tI ⪰ P̂_zz, Q̂ − E₁ŶE₁ᵀ ⪰ margin·q0·I and
    (Ŷ − S_i⁻¹/p0)/b_i ⪰ margin·I. Built directly (cvxpy's canonicalisation of this small problem took twice
    as long as Clarabel's solve); the blocks fallback stays in cvxpy. Returns (status, P̃, t, iters, message)."""
    import clarabel
    import scipy.sparse as sp

    m = A_s.shape[0]
    n = m // 2
    Ep, Ey = _symmetric_basis(m), _symmetric_basis(n)
    kp, ky = len(Ep), len(Ey)                              # variables: P̂ (kp), Ŷ (ky), t (1)
    Eq = -(A_s.T @ Ep + Ep @ A_s)                           # Q̂ = −(A_sᵀP̂ + P̂A_s): the image of each P̂ entry
    Ey_full = np.zeros((ky, m, m))
    Ey_full[:, :n, :n] = Ey
    eye_m, eye_n = np.eye(m), np.eye(n)
    blocks = []                                            # (constant C, images G of (P̂, Ŷ, t)): C + Σ x_k G_k ⪰ 0

    def block(C, Gp=None, Gy=None, Gt=None):
        r = C.shape[0]
        G = np.zeros((kp + ky + 1, r, r))
        if Gp is not None:
            G[:kp] = Gp
        if Gy is not None:
            G[kp:kp + ky] = Gy
        if Gt is not None:
            G[-1] = Gt
        blocks.append((_svec(C[None])[0], _svec(G)))

    block(-margin * eye_m, Gp=Ep)
    block(-margin * q0 * eye_m, Gp=Eq)
    block(np.zeros((n, n)), Gp=-Ep[:, :n, :n], Gt=eye_n)
    block(-margin * q0 * eye_m, Gp=Eq, Gy=-Ey_full)
    for S in S_list:
        Sinv = np.linalg.inv(S) / p0
        Sinv = 0.5 * (Sinv + Sinv.T)
        bnorm = float(np.linalg.norm(Sinv, 2))
        block(-Sinv / bnorm - margin * eye_n, Gy=Ey / bnorm)
    A = sp.csc_matrix(np.vstack([-G.T for _, G in blocks]))      # s = b − Ax = C + Σ x_k G_k
    b = np.concatenate([C for C, _ in blocks])
    cones = [clarabel.PSDTriangleConeT(m), clarabel.PSDTriangleConeT(m), clarabel.PSDTriangleConeT(n),
             clarabel.PSDTriangleConeT(m)] + [clarabel.PSDTriangleConeT(n)] * len(S_list)
    q = np.zeros(kp + ky + 1)
    q[-1] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = bool(verbose)
    settings.max_threads = 1      # a problem this small gains nothing from threads, which contend under -n 2
    if max_iters is not None:
        settings.max_iter = int(max_iters)
    built = f"Schur form: {len(S_list)} {n}×{n} cone(s)"
    try:
        solution = clarabel.DefaultSolver(sp.csc_matrix((len(q), len(q))), q, A, b, cones, settings).solve()
    except Exception as exc:  # a crash is an exception, not a status
        raise SolverError(f"Clarabel failed: {str(exc).splitlines()[0] if str(exc) else 'no message'}") from None
    status = _CLARABEL_STATUS.get(str(solution.status), "solver_error")
    x = np.asarray(solution.x, dtype=float)
    if x.shape != q.shape or not np.isfinite(x).all():
        return status, None, None, int(solution.iterations), f"solver status {status} ({built})"
    rows, cols, _ = _svec_basis(m)
    Ph = np.zeros((m, m))
    Ph[rows, cols] = x[:kp]
    Ph[cols, rows] = x[:kp]
    return status, p0 * Ph, p0 * float(x[-1]), int(solution.iterations), f"solver status {status} ({built})"


def rest_values(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``λ_max(T_iᵀ P T_i)`` with ``T_i = [I; X_i]`` for each X_i of a batch (N, n, n) (DESIGN §6: ``2V_c(0)/‖z₀‖²``
    at worst for a start at rest with ``w(0) = (z₀, X z₀)``), block by block."""
    n = P.shape[0] // 2
    Pzz, Pzd, Pdd = P[:n, :n], P[:n, n:], P[n:, n:]

    def largest(Xb):
        PX = Pzd @ Xb
        TPT = Pzz + PX + np.swapaxes(PX, 1, 2) + np.swapaxes(Xb, 1, 2) @ (Pdd @ Xb)
        return largest_eigenvalues(0.5 * (TPT + np.swapaxes(TPT, 1, 2)))

    return per_sample(largest, np.asarray(X, dtype=float).reshape(-1, n, n))


def gamma_at_rest(P: np.ndarray, X: np.ndarray, Kd: np.ndarray) -> tuple[float, int]:
    """``sqrt(max_i λ_max(T_iᵀ P T_i) / λ_min(K_d))`` with ``T_i = [I; X_i]`` over a batch X (N, n, n) of
    ``X = JᵀD_dJ M⁻¹`` (DESIGN §6, :func:`rest_values`): the peak ‖e‖/‖z₀‖ bound for a start at rest on the target,
    where ``w(0) = (z₀, X z₀)``. Returns the value and the index of the worst configuration.
    """
    top = rest_values(P, X)
    i = int(np.argmax(top))
    kd_min = float(np.linalg.eigvalsh(0.5 * (Kd + Kd.T)).min())
    return float(np.sqrt(max(top[i], 0.0) / kd_min)), i


def _gamma(P, kd_min):
    n = P.shape[0] // 2
    return float(np.sqrt(max(float(np.linalg.eigvalsh(P[:n, :n]).max()), 0.0) / kd_min))


def solve_lmi(A: np.ndarray, S: np.ndarray, Kd: np.ndarray, *, initial: list[int] | None = None,
              all_samples: bool = False, max_rounds: int = 50, add_per_round: int = 8, margin: float = MARGIN,
              max_iters: int | None = None, backoff: float = 0.0, progress=None,
              slack: float = GAMMA_SLACK, formulation: str = "schur", solver: str = "clarabel") -> LMIResult:
    """Minimise γ subject to the LMIs at every sample, by constraint generation.

    Parameters
    ----------
    A : ndarray (2n, 2n)
        Torque-loop matrix.
    S : ndarray (N, n, n) or SymmetricBatch
        ``2 J_iᵀ D_d(q_i) J_i`` at the samples (lower triangles read).
    Kd : ndarray (m, m)
    initial : list of int, optional
        Samples to start with (default: the sample with the largest ``‖S⁻¹‖``).
    all_samples : bool
        Put every sample's block in one SDP (the reference the constraint
        generation must reproduce; slow for many samples).
    max_rounds, add_per_round : int
    margin : float
        Relative margin of the strict inequalities.
    max_iters : int, optional
        Iteration limit of the solver.
    backoff : float
        κ ≥ 0: require ``S_i ⪰ (1 + κ)(Q⁻¹)_zz`` instead of ``≻``, a margin
        the continuous-region check can carry from samples to cells.
    slack : float
        The optimal P is backed off (:func:`strict_backoff`) so that every LMI keeps a relative
        margin; γ is then at most ``1 + slack`` times the optimum (0: the optimum itself).
    formulation : {"schur", "blocks"}
        Form of the sample constraints (module docstring); ``schur`` falls back to ``blocks`` for a
        round where it does not end ``optimal``. ``LMIResult.formulation`` says what was used. The Schur
        form is Clarabel's own conic form: with another solver the blocks are used.
    solver : str
        The SDP solver, a key of :data:`flexcert.verify.sdp.SDP_SOLVERS` (``clarabel``, ``scs``).
    """
    if formulation not in ("schur", "blocks"):
        from flexcert.sim import InputError

        raise InputError("formulation", f"expected schur or blocks, got {formulation!r}")
    sdp = sdp_solver(solver)
    if not sdp.native_schur:
        formulation = "blocks"

    start = time.perf_counter()
    T = scaling_matrix(A)
    Tinv = np.linalg.inv(T)
    A_s = T @ A @ Tinv
    kd_min = float(np.linalg.eigvalsh(0.5 * (Kd + Kd.T)).min())
    S = SymmetricBatch.from_full(S)
    N = S.shape[0]
    if all_samples:
        active = list(range(N))
    else:
        # start from the sample with the weakest damping (smallest eigenvalue of S; a pivot-based start, or the
        # smallest σ_min(J), was measured to need more rounds) among the first START_SAMPLES: the box's centre and
        # corners come first, then Sobol points. The start only sets how many rounds the generation needs.
        active = list(initial) if initial else [int(np.argmin(smallest_eigenvalues(S[:START_SAMPLES])))]
    total_iters, rounds = 0, 0
    version = sdp.version()
    used = set()
    while True:
        rounds += 1
        blocks = [S[i] / (1.0 + backoff) for i in active]
        form = formulation
        if form == "schur" and max(np.linalg.cond(b) for b in blocks) > SCHUR_CONDITION_LIMIT:
            form = "blocks"
        status, Ps, t, iters, msg = _solve_sdp(A_s, blocks, margin, max_iters, form=form, solver=sdp)
        total_iters += iters
        if form == "schur" and (status != SolverStatus.OPTIMAL or Ps is None):
            form = "blocks"
            status, Ps, t, iters, msg = _solve_sdp(A_s, blocks, margin, max_iters, form=form, solver=sdp)
            total_iters += iters
        used.add(form)
        if progress:
            progress(rounds, len(active), status)
        if status != SolverStatus.OPTIMAL or Ps is None:
            # not certifiable; P and γ are still returned (informational) when the solver gave them
            P = None if Ps is None else T.T @ (0.5 * (Ps + Ps.T)) @ T
            Q = None if P is None else -(A.T @ P + P @ A)
            return LMIResult(status, P, Q, None if P is None else _gamma(P, kd_min), active, rounds, total_iters,
                             time.perf_counter() - start, msg, solver=sdp.name, solver_version=version,
                             formulation="+".join(sorted(used)))
        P = T.T @ (0.5 * (Ps + Ps.T)) @ T
        Q = -(A.T @ P + P @ A)
        Q = 0.5 * (Q + Q.T)
        if all_samples:
            break
        violated = [i for i in _violated_samples(S, Q, 1.0 / (1.0 + backoff)) if i not in active]
        if not violated:
            break
        if rounds >= max_rounds:
            return LMIResult(SolverStatus.USER_LIMIT, P, Q, None, active, rounds, total_iters, time.perf_counter() - start,
                             f"constraint generation did not converge in {max_rounds} rounds "
                             f"({len(violated)} samples still violated)", solver=sdp.name, solver_version=version,
                             formulation="+".join(sorted(used)))
        active += violated[:add_per_round]
    gamma_opt = _gamma(P, kd_min)
    if slack > 0:
        P, info = strict_backoff(A, P, slack)
        Q = -(A.T @ P + P @ A)
        Q = 0.5 * (Q + Q.T)
    res = LMIResult(SolverStatus.OPTIMAL, P, Q, _gamma(P, kd_min), active, rounds, total_iters,
                    time.perf_counter() - start, msg, solver=sdp.name, solver_version=version,
                    formulation="+".join(sorted(used)))
    res.gamma_infimum = gamma_opt
    return res
