"""The certificate checker (verify/checker.py): honest certificates pass, each forgery fails on the check named.

Expected values come from a second method: the knife edge of a scaled P is found by bisection on the float
eigenvalues of the LMI block (numpy), not by the checker's exact minors.
"""

import ast
import copy
import json
from pathlib import Path

import numpy as np
import pytest
from flint import fmpq, fmpq_mat

from flexcert.reports import config as cfgmod
from flexcert.verify import checker

from helpers import certify_config_file

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def planar(tmp_path_factory):
    """The certified 2R example (box coverage) as JSON, with its robot, gains and input hashes."""
    cfg, robot, gains, cert = certify_config_file(ROOT / "examples" / "planar_2r.toml")
    assert cert.verdict == "certified" and cert.coverage == "box"
    data = json.loads(json.dumps(cert.to_dict(), allow_nan=False))
    return data, robot, gains, cfgmod.input_files(cfg), cfgmod.certificate_claims(cfg, robot)


def run(data, planar, full=False):
    _, robot, gains, inputs, claims = planar
    return checker.check_certificate(data, robot, gains, inputs, claims, full=full)


def test_an_honest_certificate_is_valid_with_every_cell_reproven(planar):
    res = run(planar[0], planar, full=True)
    assert res.valid, res.message
    names = [c.name for c in res.checks]
    assert names == ["inputs", "gains", "claims", "verdict", "P_positive_definite", "Q_positive_definite",
                     "lmi_blocks", "gamma", "printed", "cell_centres", "statements", "coverage"]
    assert f"every one of the {planar[0]['region']['coverage']['covered_cells']} cells" in res.checks[-1].detail


def _block_min_eig(data, robot, gains, c):
    """Second method: the smallest float eigenvalue of the LMI blocks at the certificate's critical samples,
    with P scaled by c (Q = −(AᵀP + PA) from numpy)."""
    from flexcert import sim

    P = c * np.asarray(data["matrices"]["P"])
    A = sim.torque_loop_matrix(robot, gains)
    Q = -(A.T @ P + P @ A)
    n = robot.n
    worst = np.inf
    for b in data["rechecks"]["exact"]["blocks"]:
        q = np.asarray(b["q"])
        J = robot.task_jacobian(q)
        S = 2 * J.T @ gains.Dd @ J
        E = np.vstack([np.eye(n), np.zeros((n, n))])
        worst = min(worst, np.linalg.eigvalsh(np.block([[S, E.T], [E, Q]])).min())
    return worst


def _scaled(data, c):
    d = copy.deepcopy(data)
    d["matrices"]["P"] = (c * np.asarray(data["matrices"]["P"])).tolist()
    d["matrices"]["Q"] = (c * np.asarray(data["matrices"]["Q"])).tolist()
    d["gamma"] = data["gamma"] * np.sqrt(c)          # γ kept consistent: only the LMI can catch it
    d["guarantees"] = d["statements"] = []
    return d


def test_P_scaled_below_the_knife_edge_fails_the_blocks_and_just_above_passes(planar):
    data, robot, gains = planar[:3]
    lo, hi = 1e-3, 1.0
    assert _block_min_eig(data, robot, gains, lo) < 0 < _block_min_eig(data, robot, gains, hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _block_min_eig(data, robot, gains, mid) < 0 else (lo, mid)
    edge = 0.5 * (lo + hi)
    below = run(_scaled(data, edge * (1 - 1e-6)), planar)
    assert not below.valid and below.failed[0].name == "lmi_blocks"
    above = run(_scaled(data, edge * (1 + 1e-6)), planar)
    assert "lmi_blocks" not in [c.name for c in above.failed]     # the samples hold; the box may not


def _statement(d, kind):
    return next(st for st in d["statements"] if st["kind"] == kind)


@pytest.mark.parametrize("forge, failed", [
    (lambda d: d["matrices"].update(P=(-np.asarray(d["matrices"]["P"])).tolist()), "P_positive_definite"),
    (lambda d: d["gains"].update(Kd=(np.asarray(d["gains"]["Kd"]) * 1.001).tolist()), "gains"),
    (lambda d: d["gains"].update(Ks=(np.asarray(d["gains"]["Ks"]) + 1e-6).tolist()), "gains"),
    (lambda d: d.update(gamma=d["gamma"] * 0.999), "gamma"),
    (lambda d: d["inputs"]["config"].update(sha256="0" * 64), "inputs"),
    (lambda d: d.pop("inputs"), "inputs"),
    (lambda d: d["inputs"].update(plugins=[{"path": "law.py", "sha256": "0" * 64}]), "inputs"),
    (lambda d: d.update(coverage="samples"), "verdict"),
    (lambda d: d["conditions"][0].update(passed=False), "verdict"),
    (lambda d: d["rechecks"]["exact"]["blocks"][0].update(q=[9.0, 9.0]), "lmi_blocks"),
    (lambda d: d["rechecks"]["exact"].update(blocks=[]), "lmi_blocks"),
    (lambda d: d["statements"][0]["parts"][0].update(text="the closed loop is stable everywhere."), "statements"),
    (lambda d: d["guarantees"].__setitem__(2, d["guarantees"][2] + " Always."), "statements"),
    (lambda d: d["statements"].pop(), "statements"),
    (lambda d: d.update(statements=[]), "statements"),
    (lambda d: d.pop("statements"), "statements"),
    (lambda d: d.update(statements={"ugas": 1}), "statements"),
    (lambda d: _statement(d, "torque-error-gain")["values"].update(gamma=d["gamma"] * (1 + 1e-12)), "statements"),
    (lambda d: _statement(d, "torque-error-gain")["values"].clear(), "statements"),
    (lambda d: _statement(d, "passivity").update(parts=None), "statements"),
    (lambda d: _statement(d, "passivity").pop("kind"), "statements"),
    (lambda d: _statement(d, "lyapunov-decrease").update(kind="ugas"), "statements"),
    (lambda d: _statement(d, "lyapunov-decrease").update(title="UGAS"), "statements"),
    (lambda d: _statement(d, "region-of-attraction")["values"].update(c_star=1e9), "statements"),
    (lambda d: _statement(d, "torque-error-gain-from-rest")["values"].update(gamma_rest=1e-9), "statements"),
    (lambda d: _statement(d, "task-inertia-bounds")["values"].update(lambda_1=1e9), "statements"),
    (lambda d: next(p for p in _statement(d, "torque-error-gain")["parts"] if "typst" in p).update(
        typst="$norm(e_x (t)) <= 0$"), "statements"),
    (lambda d: _statement(d, "lyapunov-decrease")["parts"][0].update(typst="UGAS for every configuration"),
     "statements"),
    (lambda d: _statement(d, "torque-error-gain")["display"].update(typst="$gamma = 0$"), "statements"),
    (lambda d: d["statements"].append(copy.deepcopy(d["statements"][0])), "statements"),
])
def test_each_forgery_fails_on_its_check(planar, forge, failed):
    d = copy.deepcopy(planar[0])
    forge(d)
    res = run(d, planar)
    assert not res.valid
    assert res.failed[0].name == failed, res.message
    assert res.message.startswith(failed + ": ")


def test_Q_not_positive_definite_when_the_torque_loop_is_not_stable(planar):
    # P = I is positive definite, but −(AᵀP + PA) is not (A has a zero block): caught by Q, not by P
    d = copy.deepcopy(planar[0])
    d["matrices"]["P"] = np.eye(4).tolist()
    d["gamma"] = float(np.sqrt(1.0 / np.linalg.eigvalsh(planar[2].Kd).min()))
    res = run(d, planar)
    assert [c.name for c in res.failed][:1] == ["Q_positive_definite"]


@pytest.mark.parametrize("tree, why", [
    ("", "no cell tree"),
    ("0..", "cells, the certificate says"),
    ("0.", "ends early"),
    ("9..", "splits joint"),
    ("2..", "splits joint"),                 # joints are 0 and 1 of the 2R: "2" is one past the last
])
def test_a_forged_cell_tree_is_refused(planar, tree, why):
    d = copy.deepcopy(planar[0])
    d["region"]["coverage"]["cells"] = tree
    res = run(d, planar, full=True)
    assert not res.valid and [c.name for c in res.failed] == ["cell_centres", "coverage"]
    assert why in res.message and why in res.failed[1].detail


def test_a_box_claimed_beyond_what_holds_is_not_reproven(planar):
    # the same cells stretched over a box reaching the singular arm (q₂ = 0): σ_min(J) → 0 there
    d = copy.deepcopy(planar[0])
    d["region"]["box"]["q_max"] = [d["region"]["box"]["q_max"][0], 2.0]
    d["region"]["box"]["q_min"] = [d["region"]["box"]["q_min"][0], -0.2]
    res = run(d, planar, full=True)
    assert not res.valid and {"claims", "cell_centres", "coverage"} <= {c.name for c in res.failed}


def test_the_cell_prover_refuses_a_cell_around_a_singular_configuration(planar):
    robot, gains = planar[1:3]
    R = fmpq_mat([[fmpq(1, 10**6), 0], [0, fmpq(1, 10**6)]])
    prover = checker._CellProver(robot, gains.Dd, R, 1e-3)
    ok, _ = prover.prove([fmpq(1, 2), fmpq(-1, 100)], [fmpq(3, 5), fmpq(1, 100)])     # contains q₂ = 0
    assert not ok
    ok, _ = prover.prove([fmpq(1, 2), fmpq(1, 2)], [fmpq(51, 100), fmpq(51, 100)])   # far from it, a weak R
    assert ok


def test_the_tree_rebuilds_an_exact_tiling():
    cells = list(checker._tree_cells("0.1..", [0.0, 0.0], [1.0, 1.0]))
    assert [(list(map(float, a)), list(map(float, b))) for a, b in cells] == [
        ([0.0, 0.0], [0.5, 1.0]), ([0.5, 0.0], [1.0, 0.5]), ([0.5, 0.5], [1.0, 1.0])]
    assert sum(float((b[0] - a[0]) * (b[1] - a[1])) for a, b in cells) == 1.0


def test_sylvester_criterion_is_exact_at_the_boundary():
    ok, _ = checker._symmetric_positive_definite(fmpq_mat([[1, 1], [1, 1]]))          # singular: not PD
    assert not ok
    eps = fmpq(1, 10**30)
    ok, _ = checker._symmetric_positive_definite(fmpq_mat([[1, 1], [1, 1 + eps]]))
    assert ok
    ok, why = checker._symmetric_positive_definite(fmpq_mat([[1, 2], [3, 5]]))
    assert not ok and why == "not symmetric"


def test_the_exact_torque_loop_matrix_is_the_models():
    from flexcert import sim

    robot = sim.planar_2r()
    gains = sim.GainSet(np.eye(2), np.eye(2), np.diag([30.0, 40.0]), np.diag([-2.0, 5.0]))
    A = checker._torque_loop_exact(robot.K, robot.B, gains.Ks, gains.Kt)
    assert np.array_equal(np.array([[float(A[i, j]) for j in range(4)] for i in range(4)]),
                          sim.torque_loop_matrix(robot, gains))


def test_the_checker_imports_none_of_the_provers_bound_code():
    tree = ast.parse((ROOT / "verify" / "checker.py").read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(("." * node.level) + (node.module or ""))
    allowed = {"__future__", "math", "dataclasses", "itertools", "json", "re", "numpy", "flint", "casadi",
               "flexcert.sim", "flexcert.sim.autodiff", "flexcert.tuning", ".balls", ".statements"}
    imported = {name for name in imported if not name.startswith("mutmut")}   # mutmut's trampolines, when mutated
    assert imported <= allowed, imported - allowed


def test_a_ball_matrix_reaching_below_zero_is_not_certainly_positive():
    """A ball whose lower end is a hair below 0 (arb rounds the radius up by at most 2⁻³⁰ relative) holds a
    singular member: refused by the strict test and by the semidefinite one; the same mid with half the
    radius is definite."""
    from flint import arb, arb_mat

    M = arb_mat([[arb(1), arb(0)], [arb(0), arb(2.0 ** -40, 2.0 ** -40)]])
    assert -2.0 ** -68 <= M[1, 1].lower() < 0                       # holds diag(1, 0): not definite
    assert not checker._certainly_positive(M)
    assert not checker._certainly_positive(M, strict=False)
    assert checker._certainly_positive(arb_mat([[arb(1), arb(0)], [arb(0), arb(2.0 ** -40, 2.0 ** -41)]]))


def test_a_ball_matrix_with_an_unbounded_entry_is_not_certainly_positive():
    from flint import arb, arb_mat

    unbounded = arb(1) / arb(0)
    assert not unbounded.is_finite()
    assert not checker._certainly_positive(arb_mat([[arb(1), arb(0)], [arb(0), unbounded]]))
    assert not checker._certainly_positive(arb_mat([[arb(2), unbounded], [unbounded, arb(2)]]), strict=False)


def test_gershgorin_subtracts_the_off_diagonal_discs():
    """[[1, ±2], [±2, 1]] (a ball) holds the indefinite [[1, 2], [2, 1]]; [[1, ±0.5], [±0.5, 1]] only definite ones."""
    from flint import arb, arb_mat

    assert not checker._certainly_positive(arb_mat([[arb(1), arb(0, 2)], [arb(0, 2), arb(1)]]))
    assert checker._certainly_positive(arb_mat([[arb(1), arb(0, 0.5)], [arb(0, 0.5), arb(1)]]))


# --- the fast refutation of a box coverage, on certificates built by hand (expected values by numpy) ------------

def _one_cell(robot, q_lo, q_hi, sigma_floor, covered=1):
    cov = {"cells": "."} if covered is None else {"cells": ".", "covered_cells": covered}
    return {"coverage": "box", "region": {"box": {"q_min": list(q_lo), "q_max": list(q_hi)},
                                          "sigma_floor": sigma_floor, "coverage": cov}}


def _Q_with_R(R: np.ndarray) -> fmpq_mat:
    """Q = diag(R⁻¹, I), so that (Q⁻¹)_zz = R."""
    n = R.shape[0]
    Q = np.block([[np.linalg.inv(R), np.zeros((n, n))], [np.zeros((n, n)), np.eye(n)]])
    return fmpq_mat([[fmpq(*float(x).as_integer_ratio()) for x in row] for row in Q])


@pytest.mark.parametrize("factor, passes", [(0.8, True), (1.2, False)])
def test_the_cell_centre_test_is_2JtDJ_against_R(factor, passes):
    from flexcert import sim

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.eye(2), np.diag([30.0, 20.0]), np.eye(2), np.eye(2))
    lo, hi = np.array([0.2, 1.0]), np.array([0.4, 1.2])
    J = robot.task_jacobian(0.5 * (lo + hi))
    edge = np.linalg.eigvalsh(2 * J.T @ gains.Dd @ J).min()          # R = t·I fails at the centre iff t ≥ edge
    item = checker._cell_centres_item(_one_cell(robot, lo, hi, 1e-6), robot, gains, _Q_with_R(factor * edge * np.eye(2)))
    assert item.passed is passes


@pytest.mark.parametrize("between, passes", [(0.0, True), (0.5, False)])
def test_the_cell_centre_test_uses_the_smallest_singular_value(between, passes):
    from flexcert import sim

    robot = sim.planar_3r()                                          # joint space would be J = I: use the 3R's task
    robot = sim.planar_3r(task="cartesian") if robot.task == "joint" else robot
    gains = sim.GainSet(np.eye(3), np.eye(3), np.eye(3), np.eye(3))
    lo, hi = np.array([0.1, 0.9, -0.8]), np.array([0.2, 1.0, -0.7])
    s = np.linalg.svd(robot.task_jacobian(0.5 * (lo + hi)), compute_uv=False)
    assert s[-1] < s[-2]
    floor = 0.5 * s[-1] if between == 0.0 else s[-1] + between * (s[-2] - s[-1])   # below σ_min, or between σ₃ and σ₂
    item = checker._cell_centres_item(_one_cell(robot, lo, hi, floor), robot, gains, _Q_with_R(1e-9 * np.eye(3)))
    assert item.passed is passes


def test_a_tree_without_its_cell_count_is_refused():
    from flexcert import sim

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    item = checker._cell_centres_item(_one_cell(robot, [0.2, 1.0], [0.4, 1.2], 1e-6, covered=None), robot, gains,
                                      _Q_with_R(1e-9 * np.eye(2)))
    assert not item.passed and "the certificate says None covered" in item.detail


@pytest.fixture(scope="module")
def single():
    cfg, robot, gains, cert = certify_config_file(ROOT / "examples" / "single_joint.toml")
    assert cert.verdict == "certified" and cert.coverage == "global"
    return (json.loads(json.dumps(cert.to_dict(), allow_nan=False)), robot, gains, cfgmod.input_files(cfg),
            cfgmod.certificate_claims(cfg, robot))


def test_an_honest_global_certificate_is_valid(single):
    res = run(single[0], single, full=True)
    assert res.valid, res.message
    assert [c.detail for c in res.checks if c.name == "cell_centres"] == ["global: a joint-space task with constant D_d"]


def test_an_honest_samples_only_certificate_is_valid(tmp_path):
    text = (ROOT / "examples" / "planar_2r.toml").read_text()
    import re

    assert not re.search(r"^\[verify\]", text, flags=re.M) and "max_cells" not in text
    text = re.sub(r"^\[region\].*$", lambda m: m.group(0) + "\nmax_cells = 3", text, count=1, flags=re.M)
    (tmp_path / "p.toml").write_text(text + "\n[verify]\naccept_samples = true\n")
    cfg, robot, gains, cert = certify_config_file(tmp_path / "p.toml")
    assert cert.verdict == "samples-only" and cert.coverage == "samples"
    data = json.loads(json.dumps(cert.to_dict(), allow_nan=False))
    res = checker.check_certificate(data, robot, gains, cfgmod.input_files(cfg), cfgmod.certificate_claims(cfg, robot),
                                    full=True)
    assert res.valid, res.message
    assert [c.detail for c in res.checks if c.name == "cell_centres"] == ["coverage 'samples': no cells"]


def test_an_implemented_loop_the_config_does_not_ask_for_is_refused(planar):
    """A proof of the loop at 1 kHz pasted into a certificate whose config has no [controller]: it would be printed
    as proven, and nothing re-derives it."""
    assert planar[4].implemented is False
    d = copy.deepcopy(planar[0])
    d["implemented"] = {"controller": "decoupling", "coverage": "global", "time": "1000 Hz, delay 1"}
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "claims" and "does not ask for" in res.message


def test_sylvester_needs_the_first_minor_too():
    ok, why = checker._symmetric_positive_definite(fmpq_mat([[-1, 0], [0, -1]]))   # det = 1 > 0, a₁₁ < 0
    assert not ok and "order 1" in why


@pytest.mark.parametrize("edit", [
    lambda K: np.where(np.eye(K.shape[0]) > 0, np.nan, K),            # NaN where the config has numbers
    lambda K: K * (1 + 1e-7),                                         # relative 1e-7 of a tiny gain
])
def test_gains_are_compared_relative_to_their_own_size_and_never_as_nan(edit):
    from flexcert import sim

    gains = sim.GainSet(1e-6 * np.eye(2), 1e-6 * np.eye(2), np.eye(2), np.eye(2))
    cert = {"gains": {"Kd": edit(gains.Kd).tolist(), "Dd": gains.Dd.tolist(), "Ks": gains.Ks.tolist(),
                      "Kt": gains.Kt.tolist(), "configuration_dependent_damping": False}}
    assert np.linalg.norm(edit(gains.Kd) - gains.Kd) < 1e-12 or np.isnan(edit(gains.Kd)).any()   # tiny in absolute
    item = checker._gains_item(cert, gains)
    assert not item.passed and item.name == "gains"
    cert["gains"]["Kd"] = gains.Kd.tolist()
    assert checker._gains_item(cert, gains).passed


def test_a_failed_condition_without_its_in_verdict_flag_counts(planar):
    d = copy.deepcopy(planar[0])
    cond = d["conditions"][0]
    cond["passed"] = False
    del cond["in_verdict"]
    res = run(d, planar)
    assert not res.valid and "verdict" in [c.name for c in res.failed] and cond["name"] in res.message


def test_the_cells_of_a_configuration_dependent_damping_are_not_claimed_reproven():
    """--full proves N ≻ 0 with a constant D_d; with D_d(q) it must say so, not prove the wrong matrix."""
    from flexcert import sim

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.eye(2), np.eye(2), np.eye(2), np.eye(2), damping_of_q=lambda q: (1 + q[1] ** 2) * np.eye(2))
    cert = _one_cell(robot, [0.2, 1.0], [0.4, 1.2], 1e-6)
    item = checker._coverage_item(cert, robot, gains, _Q_with_R(1e-9 * np.eye(2)))
    assert not item.passed and "configuration-dependent D_d(q)" in item.detail


# -- the guarantees of a certificate without a P (the singular-perturbation law), and malformed parts ----------------

@pytest.fixture(scope="module")
def sp_planar(tmp_path_factory):
    """The single joint certified with the singular-perturbation law (its implemented loop's certificate)."""
    text = (ROOT / "examples" / "single_joint.toml").read_text().split("[simulation]")[0]
    path = tmp_path_factory.mktemp("sp") / "sp.toml"
    path.write_text(text + '\n[verify]\ncontroller = "singular-perturbation"\n')
    cfg, robot, gains, cert = certify_config_file(path)
    assert cert.verdict == "certified" and [g.kind for g in cert.guarantees] == ["implemented-loop"]
    data = json.loads(json.dumps(cert.to_dict(), allow_nan=False))
    return data, robot, gains, cfgmod.input_files(cfg), cfgmod.certificate_claims(cfg, robot)


@pytest.mark.parametrize("forge", [
    lambda d: d["statements"][0].update(title="UGAS", parts=[{"text": "uniformly globally asymptotically stable."}]),
    lambda d: d["statements"].append({"kind": "ugas", "title": "UGAS", "parts": [{"text": "for every q."}],
                                      "display": None, "values": {}}),
    lambda d: d["guarantees"].__setitem__(0, "UGAS: uniformly globally asymptotically stable."),
    lambda d: d.update(statements={"UGAS": 1}),
], ids=["statement-replaced", "statement-added", "sentence-replaced", "not-a-list"])
def test_the_guarantees_of_a_certificate_without_a_P_are_checked_too(sp_planar, forge):
    assert run(sp_planar[0], sp_planar).valid
    d = copy.deepcopy(sp_planar[0])
    forge(d)
    res = run(d, sp_planar)
    assert not res.valid and [c.name for c in res.failed] == ["statements"], res.message


def test_a_refusal_states_no_guarantee(planar):
    d = copy.deepcopy(planar[0])
    d.update(verdict="not-certified", certified=False)
    res = run(d, planar)
    assert "statements" in [c.name for c in res.failed]          # the guarantees of a certified one, on a refusal


@pytest.mark.parametrize("plugins", [[{"sha256": "0" * 64}], "law.py", [["law.py"]]])
def test_a_malformed_plugins_input_is_refused_not_a_crash(planar, plugins):
    d = copy.deepcopy(planar[0])
    d["inputs"]["plugins"] = plugins
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "inputs"


@pytest.mark.parametrize("recorded, named", [
    ([], [{"path": "law.py", "sha256": "1" * 64}]),                                   # the config names one more
    ([{"path": "a.py", "sha256": "1" * 64}], [{"path": "b.py", "sha256": "1" * 64}]),  # another file, same content
    ([{"path": "a.py", "sha256": "1" * 64}], [{"path": "a.py", "sha256": "2" * 64}]),  # the file changed
], ids=["config-names-an-extra-plugin", "another-name", "changed"])
def test_the_plugins_the_config_names_are_the_ones_recorded(planar, recorded, named):
    data, robot, gains, inputs, claims = planar
    d = copy.deepcopy(data)
    d["inputs"]["plugins"] = recorded
    res = checker.check_certificate(d, robot, gains, {**inputs, "plugins": named}, claims)
    assert not res.valid and res.failed[0].name == "inputs", res.message


@pytest.mark.parametrize("statements", [{"UGAS": 1}, [{"kind": "ugas"}], [{"kind": "x", "title": "X", "parts": [1]}]])
def test_statements_that_are_not_statements_are_bad_input_for_report(planar, tmp_path, statements):
    from flexcert import sim
    from flexcert.reports.render import load_certificate

    d = copy.deepcopy(planar[0])
    d["statements"] = statements
    path = tmp_path / "c.json"
    path.write_text(json.dumps(d))
    with pytest.raises(sim.InputError, match="^certificate.statements: expected a list of statements"):
        load_certificate(path)
