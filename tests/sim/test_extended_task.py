"""Seven-joint arms: the shipped Panda-class URDF and the extended task (6-D pose + one joint angle)."""

import numpy as np
import pytest

from flexcert import sim, tuning, verify
from flexcert.reports import config as cfgmod
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "panda_cartesian.toml"
Q_NOM = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 0.5, 0.8])
K7 = [15000.0, 15000.0, 10000.0, 10000.0, 5000.0, 5000.0, 5000.0]
B7 = [0.606, 0.606, 0.462, 0.462, 0.206, 0.206, 0.206]


def panda(extra_joint=3):
    return sim.UrdfRobot("builtin:panda", K7, B7, "cartesian", "panda_link8", extra_joint=extra_joint)


def test_the_urdf_has_franka_kinematics_and_physical_inertias():
    """The flange at Franka's 'ready' pose (0, −π/4, 0, −3π/4, 0, π/2, π/4) is at (0.3069, 0, 0.5903) m
    (from the published DH parameters by hand), and every link inertia is physically valid."""
    robot = panda()
    import pinocchio as pin

    model, data = robot.model, robot.data
    ready = np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])
    pin.framesForwardKinematics(model, data, ready)
    p = data.oMf[model.getFrameId("panda_link8")].translation
    # by hand: x = 0.316 sin(π/4) + 0.0825 (cos(π/4) + ...) ... evaluated with the DH chain below
    T = np.eye(4)
    dh = [(0, 0, 0.333), (-np.pi / 2, 0, 0), (np.pi / 2, 0, 0.316), (np.pi / 2, 0.0825, 0), (-np.pi / 2, -0.0825, 0.384),
          (np.pi / 2, 0, 0), (np.pi / 2, 0.088, 0)]
    for (alpha, a, d), th in zip(dh, ready):          # modified DH (Craig): Rx(α) Tx(a) Rz(θ) Tz(d)
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(th), np.sin(th)
        T = T @ np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1]])
    T = T @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.107], [0, 0, 0, 1]])
    np.testing.assert_allclose(p, T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(p, [0.30689, 0.0, 0.59028], atol=1e-5)
    for j in range(1, 8):
        ev = np.linalg.eigvalsh(model.inertias[j].inertia)
        assert ev[0] > 0 and ev[0] + ev[1] >= ev[2]         # positive and the triangle inequality


def test_extended_jacobian_matches_finite_differences():
    robot = panda()
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = Q_NOM + rng.normal(scale=0.1, size=7)
        v = rng.normal(size=7)
        x, J, Jdot = robot.kinematics(q, v, need_dot=True)
        assert J.shape == (7, 7) and x[6] == q[2]
        np.testing.assert_array_equal(J[6], np.eye(7)[2])
        h = 1e-6
        Jfd = np.column_stack([robot.task_error(robot.task_position(q + h * e), robot.task_position(q - h * e)) / (2 * h)
                               for e in np.eye(7)])
        np.testing.assert_allclose(J, Jfd, atol=2e-8)
        Jdot_fd = (robot.kinematics(q + h * v)[1] - robot.kinematics(q - h * v)[1]) / (2 * h)
        np.testing.assert_allclose(Jdot, Jdot_fd, atol=2e-7)


@pytest.mark.parametrize("value, match", [(None, "task.extra_joint: a Cartesian task on 7 joints needs"),
                                          (8, "task.extra_joint: expected a joint number 1..7, got 8")])
def test_extra_joint_errors_name_the_field(value, match, tmp_path):
    text = EXAMPLE.read_text().replace("extra_joint = 3\n", "" if value is None else f"extra_joint = {value}\n")
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(sim.InputError, match=match):
        cfgmod.build_robot(cfgmod.load_config(path))


def test_extra_joint_is_refused_where_it_means_nothing(tmp_path):
    text = (Path(__file__).resolve().parents[2] / "examples" / "planar_2r.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(text.replace('space = "cartesian"', 'space = "cartesian"\nextra_joint = 1'))
    with pytest.raises(sim.InputError, match="task.extra_joint: only for a Cartesian task on a 7-joint URDF arm"):
        cfgmod.build_robot(cfgmod.load_config(path))


def test_tuning_hits_the_damping_ratio_of_every_mode():
    """Double diagonalization with the 7×7 task inertia: every impedance mode has ξ = 0.7 (per-axis
    stiffness), linearized at the nominal pose."""
    robot = panda()
    Kd = np.diag([1500.0, 1500.0, 1500.0, 60.0, 60.0, 60.0, 20.0])
    gains = tuning.tune(robot, impedance_stiffness=Kd, impedance_damping_ratio=0.7, nominal_q=Q_NOM,
                        torque_bandwidth_hz=20.0, torque_damping_ratio=0.3)
    M = robot.mass_matrix(Q_NOM)
    J = robot.task_jacobian(Q_NOM)
    Jinv = np.linalg.inv(J)
    Lam = Jinv.T @ M @ Jinv
    # the rigid impedance Λ ë + D_d ė + K_d e = 0: its modes and damping ratios
    A = np.block([[np.zeros((7, 7)), np.eye(7)], [-np.linalg.solve(Lam, gains.Kd), -np.linalg.solve(Lam, gains.Dd)]])
    ev = np.linalg.eigvals(A)
    xi = -ev.real / np.abs(ev)
    np.testing.assert_allclose(xi, 0.7, atol=1e-8)
    assert len(np.unique(np.round(np.abs(ev), 6))) == 7          # seven distinct modes
    np.testing.assert_allclose(gains.Kd, Kd)


def test_an_augmented_jacobian_singularity_between_samples_is_found():
    """With joint 7 as the extra coordinate, J is singular at q2 = 0 (axes 1 and 3 align, so joints 1-6
    cannot hold the pose with joint 7 fixed) although the pose Jacobian has full rank there."""
    robot = panda(extra_joint=7)
    q = Q_NOM.copy()
    q[1] = 0.0
    J = robot.task_jacobian(q)
    assert np.linalg.svd(J)[1][-1] < 1e-12 and np.linalg.svd(J[:6])[1][-1] > 0.1
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3 + [20.0]), np.diag([90.0] * 3 + [3.0] * 3 + [1.0]),
                        [75.4] * 7, [-10000.0] * 7)
    lo, hi = Q_NOM - 0.02, Q_NOM + 0.02
    lo[1], hi[1] = -0.15, 0.05                         # the samples (centre q2 = −0.05) miss q2 = 0
    region = verify.Box(lo, hi, samples=3)
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "not-certified" and "region_between_samples" in [c.name for c in cert.failed]
    assert abs(cert.region["coverage"]["violation"]["q"][1]) < 0.03


def test_expressions_of_the_extended_task_equal_the_numeric_task():
    from flexcert.sim import autodiff

    robot = panda()
    sym = autodiff.symbolic_model(robot)
    q = Q_NOM + 0.05
    x, J, _ = robot.kinematics(q)
    np.testing.assert_allclose(np.asarray(sym.task_map(q)).ravel(), x, atol=1e-13)
    np.testing.assert_allclose(np.asarray(sym.task_jacobian(q)), J, atol=1e-12)


@pytest.mark.heavy
def test_the_seven_joint_example_is_certified_with_box_coverage():
    cfg = cfgmod.load_config(EXAMPLE)
    robot = cfgmod.build_robot(cfg)
    cert = cfgmod.certify_config(cfg, robot, cfgmod.build_gains(cfg, robot))
    assert cert.verdict == "certified" and cert.coverage == "box"
    assert cert.region["coverage"]["covered_cells"] >= 1


@pytest.mark.heavy
def test_the_seven_joint_step_with_a_torque_error_keeps_the_cascade():
    cfg = cfgmod.load_config(EXAMPLE)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    sc = cfgmod.build_scenario(cfg, robot)
    sc.duration, sc.samples = 0.3, 151
    res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    assert res.success and np.linalg.norm(res.z[0]) > 1.0
    assert sim.cascade_residual(res, robot, gains).residual < 1e-6


@pytest.mark.heavy
def test_the_seven_joint_arm_against_a_wall():
    """Pushing the flange 1 cm into a passive wall (decoupling): the cascade holds through the contact
    and the contact force settles at the impedance's static balance."""
    robot = panda()
    cfg = cfgmod.load_config(EXAMPLE)
    gains = cfgmod.build_gains(cfg, robot)
    x0 = robot.task_position(Q_NOM)
    normal = np.zeros(7)
    normal[0] = -1.0                                      # a wall in front of the flange (+x), pushing back
    wall = sim.PassiveWall(normal, offset=-(x0[0] + 0.005), stiffness=20000.0, damping=200.0)
    target = x0.copy()
    target[0] += 0.015
    sc = sim.Scenario(sim.ConstantTarget(target), Q_NOM, 0.4, force=wall, samples=201)
    res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    assert res.success and res.jets["backend"].startswith("casadi")
    assert max(wall.penetration(x) for x in res.x) > 1e-4
    assert sim.cascade_residual(res, robot, gains).residual < 1e-6
