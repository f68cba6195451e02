"""The SDP seam (verify/sdp.py): the solvers behind one registry, their statuses in canonical terms, and certify's
verdict from the re-checks whichever solver proposed P."""

import math

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg

from flexcert import sim, verify
from flexcert.verify import sdp
from helpers import joint_space_2r
from test_lmi import planar_2r_setup


def test_the_registry_holds_clarabel_and_scs_and_the_schema_offers_exactly_them():
    from flexcert.reports import schema

    assert tuple(verify.SDP_SOLVERS) == schema.SDP_SOLVER_NAMES == ("clarabel", "scs")
    for name, solver in verify.SDP_SOLVERS.items():
        assert solver.name == name and solver.version()            # installed, and says which version


@pytest.mark.parametrize("call", ["certify", "solve_lmi", "cover_implemented"])
def test_an_unknown_solver_is_an_input_error_naming_the_choices(call):
    robot, gains = joint_space_2r()
    match = r"^solver: expected one of clarabel, scs, got 'mosek'$"
    with pytest.raises(sim.InputError, match=match):
        if call == "certify":
            verify.certify(robot, gains, solver="mosek")
        elif call == "solve_lmi":
            verify.solve_lmi(sim.torque_loop_matrix(robot, gains), np.repeat((2 * gains.Dd)[None], 2, axis=0),
                             gains.Kd, solver="mosek")
        else:
            from flexcert import tuning

            verify.cover_implemented(robot, gains, "decoupling", sim.Timing(), tuning.PlantError(), [0.0, 0.0],
                                     [0.1, 0.1], solver="mosek")


@pytest.mark.parametrize("status, canonical", [
    (cp.OPTIMAL, "optimal"), (cp.OPTIMAL_INACCURATE, "optimal_inaccurate"), (cp.INFEASIBLE, "infeasible"),
    (cp.INFEASIBLE_INACCURATE, "infeasible_inaccurate"), (cp.UNBOUNDED, "unbounded"),
    (cp.UNBOUNDED_INACCURATE, "unbounded_inaccurate"), (cp.USER_LIMIT, "user_limit"), ("weird", "weird")])
def test_statuses_are_canonical(status, canonical):
    assert verify.canonical_status(status) == canonical


@pytest.mark.parametrize("solver", list(verify.SDP_SOLVERS))
def test_each_solver_reaches_the_lemma_2_infimum(solver):
    """Joint space, constant D_d: the SDP's optimum is the closed-form P* of Lemma 2 (a Lyapunov equation)."""
    robot, gains = joint_space_2r()
    A = sim.torque_loop_matrix(robot, gains)
    res = verify.solve_lmi(A, np.repeat((2.0 * gains.Dd)[None], 4, axis=0), gains.Kd, slack=0.0, solver=solver)
    E1 = np.vstack([np.eye(2), np.zeros((2, 2))])
    Pstar = scipy.linalg.solve_continuous_lyapunov(A.T, -E1 @ np.linalg.inv(2 * gains.Dd) @ E1.T)
    ref = math.sqrt(np.linalg.eigvalsh(Pstar[:2, :2]).max() / np.linalg.eigvalsh(gains.Kd).min())
    assert res.status == "optimal" and res.solver == solver
    assert res.formulation == ("schur" if solver == "clarabel" else "blocks")        # the Schur form is Clarabel's
    assert res.gamma == pytest.approx(ref, rel=1e-4)


def test_certify_with_scs_is_decided_by_the_rechecks_and_agrees_with_clarabel():
    robot, gains, region = planar_2r_setup(500)
    a = verify.certify(robot, gains, region)
    b = verify.certify(robot, gains, region, solver="scs")
    assert a.verdict == b.verdict == "certified"
    assert (a.lmi.solver, b.lmi.solver) == ("clarabel", "scs") and b.lmi.solver_version
    assert b.rechecks.exact["all_passed"]
    assert b.gamma == pytest.approx(a.gamma, rel=1e-3)


def test_an_scs_answer_cut_short_is_not_certified():
    robot, gains, region = planar_2r_setup(200)
    cert = verify.certify(robot, gains, region, solver="scs", max_iters=5)
    assert cert.verdict == "not-certified" and cert.lmi.status in ("user_limit", "optimal_inaccurate")
    assert "lmi_solver_status" in [c.name for c in cert.failed]


@pytest.mark.parametrize("solver, match", [("clarabel", "^Clarabel failed: boom$"), ("scs", "^SCS failed: boom$")])
def test_a_crash_is_a_solver_error_naming_the_solver(monkeypatch, solver, match):
    def crash(self, *args, **kwargs):
        raise cp.error.SolverError("boom\nmore")

    monkeypatch.setattr(cp.Problem, "solve", crash)
    x = cp.Variable()
    with pytest.raises(sim.SolverError, match=match):
        sdp.solve_problem(cp.Problem(cp.Minimize(x), [x >= 1]), sdp.sdp_solver(solver))


@pytest.mark.parametrize("solver", list(verify.SDP_SOLVERS))
def test_the_iteration_limit_reaches_each_solver_under_its_own_name(monkeypatch, solver):
    seen = {}

    def record(self, *args, **kwargs):
        seen.update(kwargs)
        return 0.0

    monkeypatch.setattr(cp.Problem, "solve", record)
    x = cp.Variable()
    sdp.solve_problem(cp.Problem(cp.Minimize(x), [x >= 1]), sdp.sdp_solver(solver), max_iters=7)
    option = {"clarabel": "max_iter", "scs": "max_iters"}[solver]
    assert seen["solver"] == solver.upper() and seen[option] == 7


def test_the_config_chooses_the_solver(tmp_path, capsys):
    import json
    from pathlib import Path

    from flexcert.reports.cli import main

    base = (Path(__file__).resolve().parents[2] / "examples" / "planar_2r.toml").read_text()
    cfg, out = tmp_path / "c.toml", tmp_path / "c.json"
    cfg.write_text(base + '\n[verify]\nsolver = "scs"\n' if "[verify]" not in base else
                   base.replace("[verify]", '[verify]\nsolver = "scs"'))
    assert main(["certify", str(cfg), "--json", str(out), "-q"]) == 0
    assert json.loads(out.read_text())["solver"]["solver"] == "scs"
    cfg.write_text(cfg.read_text().replace('solver = "scs"', 'solver = "sc"'))
    assert main(["certify", str(cfg), "--json", str(out), "-q"]) == 2
    assert "verify.solver" in capsys.readouterr().err


def test_the_implemented_proof_takes_its_lyapunov_matrices_from_either_solver(monkeypatch):
    """The implemented loop's common P is only a proposal that the proof checks in ball arithmetic: SCS's, at its
    looser proposal settings, proves the same box and parameter set with the same margin."""
    from flexcert import tuning
    from flexcert.verify import implemented as imp
    from helpers import table1_gains

    joint, gains = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), table1_gains(wq_hz=3.5)
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.88, 1.12))    # wide enough for common P's
    seen = []
    real = sdp.solve_problem
    monkeypatch.setattr(imp, "solve_problem", lambda prob, solver, **kw: seen.append((solver.name, kw)) or
                        real(prob, solver, **kw))
    covs = {s: imp.cover_implemented(joint, gains, "decoupling", sim.Timing(1000.0, 1), error, [-0.5], [0.7],
                                     max_cells=40, solver=s) for s in ("clarabel", "scs")}
    assert {name for name, _ in seen} == {"clarabel", "scs"} and all(kw == {"proposal": True} for _, kw in seen)
    assert covs["clarabel"].coverage == covs["scs"].coverage == "box"
    assert covs["scs"].margin == pytest.approx(covs["clarabel"].margin, rel=1e-9)


# -- from mutation testing of verify/sdp.py (mutmut) and a review: what reaches cvxpy, what comes back ---------

@pytest.fixture
def solve_calls(monkeypatch):
    seen = []
    real = cp.Problem.solve

    def spy(self, *args, **kwargs):
        seen.append(dict(kwargs))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", spy)
    return seen


def _small_sdp():
    X = cp.Variable((2, 2), symmetric=True)
    return cp.Problem(cp.Minimize(cp.trace(X)), [X >> np.eye(2)])


def test_clarabel_gets_no_accuracy_options_and_scs_is_loose_only_where_a_proof_checks(solve_calls):
    clarabel, scs = sdp.sdp_solver("clarabel"), sdp.sdp_solver("scs")
    sdp.solve_problem(_small_sdp(), clarabel)
    sdp.solve_problem(_small_sdp(), clarabel, max_iters=7)
    sdp.solve_problem(_small_sdp(), clarabel, proposal=True)
    assert solve_calls == [{"solver": "CLARABEL", "verbose": False},
                           {"solver": "CLARABEL", "verbose": False, "max_iter": 7},
                           {"solver": "CLARABEL", "verbose": False}]
    solve_calls.clear()
    robot, gains = joint_space_2r()
    verify.solve_lmi(sim.torque_loop_matrix(robot, gains), 2 * gains.Dd[None], gains.Kd, solver="scs")
    assert solve_calls and all(c["eps_abs"] == 1e-9 and c["eps_rel"] == 1e-9 and c["max_iters"] == 200000
                               for c in solve_calls)                   # the LMI's P: strict
    solve_calls.clear()
    from flexcert.verify import implemented

    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    implemented._robust_lyapunov([A, A + 0.01], 0.1, sim.Timing(), scs)
    assert solve_calls == [{"solver": "SCS", "verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 20000}]


@pytest.mark.parametrize("name", list(verify.SDP_SOLVERS))
def test_the_solvers_iterations_and_version_are_reported_as_they_are(name):
    import importlib

    solver = sdp.sdp_solver(name)
    problem = _small_sdp()
    status, iterations = sdp.solve_problem(problem, solver)
    assert status in ("optimal", "optimal_inaccurate")
    assert iterations == problem.solver_stats.num_iters > 1
    assert solver.version() == importlib.import_module(solver.module).__version__


def test_a_crash_without_a_message_says_so_and_a_non_string_name_is_refused(monkeypatch):
    def crash(self, *args, **kwargs):
        raise cp.error.SolverError("")

    monkeypatch.setattr(cp.Problem, "solve", crash)
    with pytest.raises(sim.SolverError, match="^SCS failed: no message$"):
        sdp.solve_problem(_small_sdp(), sdp.sdp_solver("scs"))
    with pytest.raises(sim.InputError, match=r"^solver: expected one of clarabel, scs, got \['scs'\]$"):
        sdp.sdp_solver(["scs"])
