"""The SDP solvers behind one registry, their statuses in canonical terms (DESIGN §17).

A solver only *proposes* P (and Q): every verdict re-checks what it returns, in floating point and in exact
rational arithmetic, so a solver's status never certifies anything by itself. The status still decides whether
an answer is worth checking: only ``optimal`` is; ``*_inaccurate`` and ``user_limit`` are results that refuse
(a warning, not an error), and a crash raises :class:`~flexcert.sim.SolverError` (as cvxpy maps them).

Solvers (:data:`SDP_SOLVERS`, chosen by ``certify(..., solver=)`` or ``[verify] solver``):

- ``clarabel`` (the default): an interior-point method; the LMI's Schur form is also built in its own conic
  form (:func:`flexcert.verify.lmi.solve_lmi`).
- ``scs``: a first-order (ADMM) method, from PyPI; slower to reach the accuracy the strict LMIs need, and it
  often ends ``optimal_inaccurate``, which refuses. Useful as a second, independent solver.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

__all__ = ["SolverStatus", "SdpSolver", "SDP_SOLVERS", "sdp_solver", "solve_problem", "canonical_status"]


class SolverStatus:
    """Canonical solver statuses, as in cvxpy: only ``OPTIMAL`` can certify (and is re-checked);
    ``*_INACCURATE`` and ``USER_LIMIT`` are results that refuse; a solver crash raises :class:`SolverError`."""

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    INFEASIBLE = "infeasible"
    INFEASIBLE_INACCURATE = "infeasible_inaccurate"
    UNBOUNDED = "unbounded"
    UNBOUNDED_INACCURATE = "unbounded_inaccurate"
    USER_LIMIT = "user_limit"
    NOT_RUN = "not_run"


#: cvxpy's statuses (strings) in canonical terms; anything else is reported as it is and refuses
_CVXPY_STATUS = {"optimal": SolverStatus.OPTIMAL, "optimal_inaccurate": SolverStatus.OPTIMAL_INACCURATE,
                 "infeasible": SolverStatus.INFEASIBLE, "infeasible_inaccurate": SolverStatus.INFEASIBLE_INACCURATE,
                 "unbounded": SolverStatus.UNBOUNDED, "unbounded_inaccurate": SolverStatus.UNBOUNDED_INACCURATE,
                 "user_limit": SolverStatus.USER_LIMIT}


def canonical_status(status) -> str:
    """A cvxpy problem's status in canonical terms (:class:`SolverStatus`); an unknown one as its own string."""
    return _CVXPY_STATUS.get(str(status), str(status))


@dataclass(frozen=True)
class SdpSolver:
    """One SDP solver as cvxpy calls it.

    Attributes
    ----------
    name : str
        Its key in :data:`SDP_SOLVERS` (what the certificate records).
    display : str
        Its name for people (the report).
    cvxpy_name : str
        The ``solver=`` of ``cvxpy.Problem.solve``.
    module : str
        The Python module that reports its version.
    iteration_option : str
        The keyword of its iteration limit.
    settings : dict
        Accuracy settings for the LMI's P (strict margins, then re-checked exactly).
    proposal_settings : dict
        Settings where a solution is only a proposal that a proof checks in ball arithmetic (the implemented
        loop's common Lyapunov matrices): a less accurate answer is a worse choice, never a wrong verdict.
    native_schur : bool
        Whether the LMI's Schur form is built in its own conic form (Clarabel only).
    """

    name: str
    display: str
    cvxpy_name: str
    module: str
    iteration_option: str
    settings: dict = field(default_factory=dict)
    proposal_settings: dict = field(default_factory=dict)
    native_schur: bool = False

    def version(self) -> str:
        import importlib

        try:
            return str(getattr(importlib.import_module(self.module), "__version__", ""))
        except ImportError:
            return ""


SDP_SOLVERS: dict[str, SdpSolver] = {
    "clarabel": SdpSolver("clarabel", "Clarabel", "CLARABEL", "clarabel", "max_iter", native_schur=True),
    # SCS's defaults (1e-4) are far from what the strict LMIs' margins need; its answer is re-checked either way
    "scs": SdpSolver("scs", "SCS", "SCS", "scs", "max_iters",
                     {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000},
                     {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 20000}),
}


def sdp_solver(name: str) -> SdpSolver:
    """The registered solver of that name; raises ``InputError("solver", ...)`` naming the choices."""
    solver = SDP_SOLVERS.get(name) if isinstance(name, str) else None
    if solver is None:
        from flexcert.sim import InputError

        raise InputError("solver", f"expected one of {', '.join(SDP_SOLVERS)}, got {name!r}")
    return solver


def solve_problem(problem, solver: SdpSolver, max_iters: int | None = None, verbose: bool = False,
                  proposal: bool = False) -> tuple[str, int]:
    """Solve a cvxpy problem with ``solver``: ``(canonical status, iterations)``; ``proposal``: with its
    :attr:`~SdpSolver.proposal_settings`. A crash raises :class:`~flexcert.sim.SolverError` naming the solver; an
    inaccurate or limited end is a status."""
    import cvxpy as cp

    from flexcert.sim import SolverError

    options = dict(solver.proposal_settings if proposal else solver.settings)
    if max_iters is not None:
        options[solver.iteration_option] = int(max_iters)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")        # an inaccurate end is its status, reported and re-checked
            problem.solve(solver=solver.cvxpy_name, verbose=verbose, **options)
    except cp.error.SolverError as exc:          # a crash is an exception, not a status
        first = str(exc).splitlines()[0] if str(exc) else "no message"
        raise SolverError(f"{solver.display} failed: {first}") from None
    stats = getattr(problem, "solver_stats", None)
    return canonical_status(problem.status), int(getattr(stats, "num_iters", 0) or 0)
