"""The compiled-code cache: libraries found by the definition of their functions, without building them again."""

import json

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import autodiff, closed_loop, codegen
from helpers import torque_gains, set_flexcert

pytestmark = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler")


@pytest.fixture
def loop_case():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], *torque_gains(robot, 18.0, 0.2))
    q0 = np.array([0.2, 1.4])
    scenario = sim.Scenario(sim.ConstantTarget(robot.task_position(q0) + [0.05, 0.0]), q0, 0.1)
    return robot, gains, scenario


def _rhs_at(fn, robot, gains, scenario):
    controller = sim.make_controller("decoupling", robot, gains)
    rhs, event, rigid = fn.bind(robot, controller, scenario)
    y = np.concatenate([[0.25, 1.35], [0.1, -0.2], [0.25 + 1e-3, 1.35 - 2e-3], [0.3, -0.1], [0.0], [0.0, 0.0]])
    return rhs(0.05, y), event(0.05, y), rigid(0.05, y[:2 * robot.n])


def _build_refused(*args, **kwargs):
    raise AssertionError("the expressions were built again")


def test_a_second_process_loads_the_loop_by_its_definition_without_building_it(loop_case, tmp_path, monkeypatch):
    set_flexcert(monkeypatch, cache=str(tmp_path))
    robot, gains, scenario = loop_case
    first = closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False)
    assert first.backend == "casadi-compiled"
    indexes = sorted((tmp_path / "casadi").glob("definition_*.json"))
    assert len(indexes) == 1
    entries = json.loads(indexes[0].read_text())["functions"]
    assert set(entries) == {"loop", "event", "rigid"}
    assert all((tmp_path / "casadi" / e["library"]).exists() for e in entries.values())
    monkeypatch.setattr(closed_loop, "_loop_expressions", _build_refused)
    again = closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False)
    assert again.backend == "casadi-compiled" and again.sizes == first.sizes
    for a, b in zip(_rhs_at(again, robot, gains, scenario), _rhs_at(first, robot, gains, scenario)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("change", ["law", "force", "tracking", "sim-source", "casadi"])
def test_a_different_definition_builds_its_own_functions(loop_case, tmp_path, monkeypatch, change):
    """What the expressions are made of is in the index's name: the law, the force kind, tracking, the sim
    package's source and the CasADi version (the models' numbers: the next test)."""
    set_flexcert(monkeypatch, cache=str(tmp_path))
    robot, _, _ = loop_case
    closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False)
    args = {"law": "decoupling", "force": "none", "tracking": False}
    if change == "law":
        args["law"] = "singular-perturbation"
    elif change == "force":
        args["force"] = "wall"
    elif change == "tracking":
        args["tracking"] = True
    elif change == "sim-source":
        monkeypatch.setattr(codegen, "_expression_source", lambda: "an edited simulator")
    else:
        monkeypatch.setattr(codegen, "_casadi_version", lambda: "0.0.0")
    monkeypatch.setattr(closed_loop, "_loop_expressions", _build_refused)
    with pytest.raises(AssertionError, match="built again"):
        closed_loop.ClosedLoopFunction(robot, robot, args["law"], args["force"], args["tracking"])


def test_the_models_numbers_are_in_the_definition(tmp_path, monkeypatch):
    """A URDF arm and the same arm with a 0.5 kg payload get their own jet functions (the numbers' key)."""
    set_flexcert(monkeypatch, cache=str(tmp_path))
    ur5 = sim.UrdfRobot("builtin:ur5", [15000.0] * 6, [0.5] * 6, "cartesian", "tool0")
    heavier = ur5.dynamics.with_payload(0.5)
    assert heavier is not None
    autodiff.TorqueJetFunction(autodiff.symbolic_model(ur5), "none", False, model_rate=True)
    monkeypatch.setattr(autodiff, "_jet_stages", _build_refused)
    autodiff.TorqueJetFunction(autodiff.symbolic_model(ur5), "none", False, model_rate=True)      # indexed
    payload = sim.FlexiblePlant(heavier, ur5.task_map, ur5.K, ur5.B)
    with pytest.raises(AssertionError, match="built again"):
        autodiff.TorqueJetFunction(autodiff.symbolic_model(payload), "none", False, model_rate=True)


@pytest.mark.parametrize("damage", ["garbage", "missing-library", "wrong-sizes"])
def test_a_damaged_index_is_built_again_not_trusted(loop_case, tmp_path, monkeypatch, damage):
    set_flexcert(monkeypatch, cache=str(tmp_path))
    robot, gains, scenario = loop_case
    reference = _rhs_at(closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False), robot, gains,
                        scenario)
    index = next((tmp_path / "casadi").glob("definition_*.json"))
    data = json.loads(index.read_text())
    if damage == "garbage":
        index.write_text("{not json")
    elif damage == "missing-library":
        (tmp_path / "casadi" / data["functions"]["loop"]["library"]).unlink()
    else:
        del data["functions"]["loop"]["nnz_in"]
        index.write_text(json.dumps(data))
    rebuilt = closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False)
    assert rebuilt.backend == "casadi-compiled"
    for a, b in zip(_rhs_at(rebuilt, robot, gains, scenario), reference):
        np.testing.assert_array_equal(a, b)
    repaired = json.loads(index.read_text())["functions"]
    assert set(repaired) == {"loop", "event", "rigid"} and "nnz_in" in repaired["loop"]


def test_without_a_compiler_no_index_is_read_or_written(loop_case, tmp_path, monkeypatch):
    set_flexcert(monkeypatch, cache=str(tmp_path))
    robot, _, _ = loop_case
    closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False)
    set_flexcert(monkeypatch, compile=False)
    fn = closed_loop.ClosedLoopFunction(robot, robot, "decoupling", "none", False)
    assert fn.backend == "casadi"
    assert len(list((tmp_path / "casadi").glob("definition_*.json"))) == 1


def test_two_arms_that_differ_in_one_joint_axis_get_their_own_functions(tmp_path, monkeypatch):
    """Found in review: the URDF numbers' key held the joints' placements and inertias but not their axes, so an
    arm whose elbow turns about another axis loaded the first arm's compiled functions (from the index across
    processes, from the in-process caches within one) and simulated the wrong robot, reporting success."""
    set_flexcert(monkeypatch, cache=str(tmp_path / "cache"))
    text = sim.builtin_urdf("ur5").read_text()
    elbow = text.index('<joint name="elbow_joint"')
    turned = text[:elbow] + text[elbow:].replace('<axis xyz="0 1 0"/>', '<axis xyz="1 0 0"/>', 1)
    assert turned != text
    (tmp_path / "turned.urdf").write_text(turned)
    locked = {"wrist_1_joint": -1.6, "wrist_2_joint": 1.5, "wrist_3_joint": -1.57}
    arms = [sim.UrdfRobot(sim.load_urdf(path, locked), [15000.0, 15000.0, 10000.0], [0.6, 0.6, 0.4], "joint")
            for path in (sim.builtin_urdf("ur5"), tmp_path / "turned.urdf")]
    keys = [autodiff.symbolic_model(arm).key for arm in arms]
    assert keys[0] != keys[1]
    q, v = np.array([0.1, -1.2, 1.4]), np.array([0.3, -0.2, 0.5])
    M = [arm.mass_matrix(q) for arm in arms]
    assert np.abs(M[0] - M[1]).max() > 1e-3                          # the axis matters to the dynamics
    for arm, M_backend in zip(arms, M):                                # each jet function is its own arm's
        fn = autodiff.TorqueJetFunction(autodiff.symbolic_model(arm), "none", False, model_rate=False)
        M_jet = fn._calls["rate"](q, v, np.zeros(3))[1].reshape(3, 3, order="F")          # (inertial rate, M)
        np.testing.assert_allclose(M_jet, M_backend, rtol=1e-10, atol=1e-12)
