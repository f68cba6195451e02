"""The reference simulator against the paper's claims."""

import json

import numpy as np
import pytest

from flexcert import sim
from helpers import UR5_Q0, table1_gains, torque_gains, set_flexcert

STEP = sim.ConstantTarget([np.deg2rad(10.0)])


@pytest.mark.parametrize("wq_hz", [3.5, 6.0])
def test_single_joint_decoupling_is_an_exact_cascade(single_joint, wq_hz):
    gains = table1_gains(wq_hz=wq_hz)
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, gains),
                       sim.Scenario(STEP, [np.deg2rad(9.0)], 1.0, samples=1001))
    assert res.success and res.status == 0 and not res.diverged
    check = sim.cascade_residual(res, single_joint, gains)
    assert check.residual < 1e-6
    # the step is a real torque error: z(0) = −k_d·1°
    np.testing.assert_allclose(res.z[0, 0], -gains.Kd[0, 0] * np.deg2rad(1.0), rtol=1e-3)
    assert res.final_error < 1e-3 * np.deg2rad(1.0)


def test_singular_perturbation_stable_at_table1_and_diverges_at_6hz(single_joint):
    sc = sim.Scenario(STEP, [np.deg2rad(9.0)], 2.0, samples=401)
    sp = lambda wq_hz: sim.SingularPerturbation(single_joint, table1_gains(wq_hz=wq_hz))  # noqa: E731
    stable = sim.simulate(single_joint, sp(3.5), sc)
    assert stable.success and not stable.diverged and stable.final_error < 1e-3 * np.deg2rad(1.0)
    unstable = sim.simulate(single_joint, sp(6.0), sc)
    assert unstable.diverged and not unstable.success and unstable.status == 1
    assert unstable.message.startswith("diverged:") and "singular-perturbation" in unstable.message
    decoupled = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains(wq_hz=6.0)), sc)
    assert decoupled.success and decoupled.final_error < 1e-6


def test_singular_perturbation_is_not_a_cascade(single_joint):
    gains = table1_gains()
    res = sim.simulate(single_joint, sim.SingularPerturbation(single_joint, gains),
                       sim.Scenario(STEP, [np.deg2rad(9.0)], 0.6))
    assert sim.cascade_residual(res, single_joint, gains).residual > 0.1


def planar_2r_tracking_gains(robot):
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    return sim.GainSet([900.0, 900.0], [60.0, 60.0], Ks, Kt)


def test_planar_2r_tracking_c4_trajectory_is_an_exact_cascade():
    robot = sim.planar_2r(task="cartesian")
    gains = planar_2r_tracking_gains(robot)
    q0 = np.array([0.2, 1.4])
    x0 = robot.task_position(q0)
    traj = sim.RestToRest(x0 + [-0.02, 0.02], x0 + [0.08, -0.1], 0.8, t0=0.1)   # starts with an error
    res = sim.simulate(robot, sim.Decoupling(robot, gains), sim.Scenario(traj, q0, 1.2, samples=601))
    assert res.success
    assert sim.cascade_residual(res, robot, gains).residual < 1e-6
    assert res.ideal_deviation < 5e-3 and res.final_error < 1e-5


def test_ur5_cartesian_tracking_is_an_exact_cascade(ur5_cartesian, exhaustive):
    robot = ur5_cartesian
    Ks, Kt = torque_gains(robot)
    gains = sim.GainSet([1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3, Ks, Kt)
    x0 = robot.task_position(UR5_Q0)
    offset = np.array([0.01, -0.01, 0.01, 0.02, -0.02, 0.02])
    traj = sim.RestToRest(x0 + offset, x0 + np.array([0.05, -0.04, 0.03, 0.1, -0.05, 0.08]), 0.5, t0=0.05)
    duration = 0.8 if exhaustive else 0.3
    res = sim.simulate(robot, sim.Decoupling(robot, gains),
                       sim.Scenario(traj, UR5_Q0, duration, samples=151), ideal=False)
    assert res.success
    assert np.linalg.norm(res.z[0]) > 10.0
    assert sim.cascade_residual(res, robot, gains).residual < 1e-6


def joint_space_P(robot, gains):
    """Q = E₁(2D_d)⁻¹E₁ᵀ + I makes N ≻ 0 everywhere for J = I (docs/theory.md §4)."""
    n = robot.n
    Q = np.eye(2 * n)
    Q[:n, :n] += np.linalg.inv(2 * gains.Dd)
    return sim.lyapunov_matrix(robot, gains, Q)


@pytest.mark.slow
def test_lyapunov_function_never_increases_from_random_states(exhaustive):
    robot = sim.planar_2r(task="joint")
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    gains = sim.GainSet([300.0, 200.0], [40.0, 25.0], Ks, Kt)
    P = joint_space_P(robot, gains)
    rng = np.random.default_rng(0)
    for _ in range(8 if exhaustive else 3):
        q0 = rng.uniform(-1.5, 1.5, 2)
        v0 = rng.normal(size=2)
        theta0 = q0 + (robot.gravity(q0) + rng.normal(scale=20, size=2)) / robot.K
        sc = sim.Scenario(sim.ConstantTarget(rng.uniform(-1, 1, 2)), q0, 1.0, v0=v0, theta0=theta0, samples=801)
        res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
        check = sim.lyapunov_decrease(res, P)
        assert res.success
        assert check.max_increase < 1e-7
        assert check.final < 0.05 * check.initial


def test_lyapunov_check_detects_an_increase():
    """The check can fail: with the singular-perturbation controller V_c rises."""
    robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    gains = table1_gains()
    P = joint_space_P(robot, gains)
    res = sim.simulate(robot, sim.SingularPerturbation(robot, gains),
                       sim.Scenario(STEP, [np.deg2rad(9.0)], 0.3, samples=601),
                       ideal=False)
    assert sim.lyapunov_decrease(res, P).max_increase > 1e-3


@pytest.mark.parametrize("seed", [1, 2])
def test_passivity_with_random_external_force(seed):
    robot = sim.planar_2r(task="joint")
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    gains = sim.GainSet([300.0, 200.0], [40.0, 25.0], Ks, Kt)
    P = joint_space_P(robot, gains)
    force = sim.SmoothRandomForce(2, amplitude=10.0, max_frequency_hz=3.0, seed=seed)
    sc = sim.Scenario(sim.ConstantTarget([0.3, 0.8]), [0.2, 0.9], 1.5, force=force, samples=751)
    res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    check = sim.passivity_balance(res, P)
    assert res.success
    assert check.max_violation < 1e-6 * check.scale          # joules, on every interval
    assert check.dissipated > 0


def _push_into_a_wall(onset=1e-4):
    """The planar 2R pushing 4 cm into a wall 2 cm in front of it (decoupling controller)."""
    robot = sim.planar_2r(task="cartesian")
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], Ks, Kt)
    q0 = np.array([0.2, 1.4])
    x0 = robot.task_position(q0)
    wall = sim.PassiveWall([-1.0, 0.0], offset=-(x0[0] + 0.02), stiffness=5000.0, damping=200.0, onset=onset)
    sc = sim.Scenario(sim.ConstantTarget(x0 + [0.06, 0.0]), q0, 1.0, force=wall, samples=1001)
    return robot, gains, wall, sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)


def test_passivity_in_contact_with_a_passive_wall():
    robot, gains, wall, res = _push_into_a_wall()
    assert res.success
    assert np.max([wall.penetration(x) for x in res.x]) > 1e-3        # it did touch the wall
    # P with N ≻ 0 along the whole trajectory: Q = q I with 2 JᵀDJ ≻ q⁻¹ I
    lam = min(np.linalg.eigvalsh(robot.task_jacobian(q).T @ gains.Dd @ robot.task_jacobian(q)).min() for q in res.q)
    P = sim.lyapunov_matrix(robot, gains, np.eye(4) / lam)
    check = sim.passivity_balance(res, P)
    assert check.max_violation < 1e-6 * check.scale
    # the wall stores energy: V_c + wall energy balance is dissipative too
    assert res.environment_energy[-1] > 0


def test_divergence_detected_in_a_cartesian_task():
    """The 3R's orientation error is wrapped and its position bounded: divergence is caught by z and speed bounds."""
    robot = sim.planar_3r(task="cartesian")
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    gains = sim.GainSet([900.0, 900.0, 40.0], [60.0, 60.0, 3.0], Ks, Kt)
    q0 = np.array([0.2, 1.2, -1.0])
    sc = sim.Scenario(sim.ConstantTarget([0.72, 0.50, 0.45]), q0, 1.0, samples=101)
    res = sim.simulate(robot, sim.SingularPerturbation(robot, gains), sc, ideal=False)
    assert res.diverged and res.t[-1] < 0.5
    ok = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    assert ok.success and sim.cascade_residual(ok, robot, gains).residual < 1e-6


def test_result_is_plain_json(single_joint):
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains()),
                       sim.Scenario(STEP, [np.deg2rad(9.0)], 0.1, samples=11))
    d = json.loads(json.dumps(res.to_dict()))
    for key in ("controller", "success", "status", "message", "diverged", "final_error", "max_error",
                "max_torque_error", "ideal_deviation"):
        assert key in d
    assert len(d["series"]["t"]) == 11 and len(d["series"]["x_ideal"]) == 11


@pytest.mark.parametrize("kwargs, field", [
    (dict(scenario=sim.Scenario(STEP, [0.1, 0.2], 0.1)), "scenario.q0"),
    (dict(scenario=sim.Scenario(sim.ConstantTarget([0.1, 0.2]), [0.1], 0.1)), "scenario.trajectory"),
])
def test_simulate_rejects_bad_input(single_joint, kwargs, field):
    args = dict(plant=single_joint, controller=sim.Decoupling(single_joint, table1_gains()),
                scenario=sim.Scenario(STEP, [0.1], 0.1))
    args.update(kwargs)
    with pytest.raises(sim.InputError, match=f"^{field}: "):
        sim.simulate(**args)


@pytest.mark.parametrize("law, gains, field", [
    ("pid", table1_gains(), "controller"),
    ("decoupling", sim.GainSet([1.0, 1.0], [1.0, 1.0], [1.0], [1.0]), "Kd"),
])
def test_a_controller_is_refused_when_it_is_made(single_joint, law, gains, field):
    with pytest.raises(sim.InputError, match=f"^{field}: "):
        sim.make_controller(law, single_joint, gains)


@pytest.mark.parametrize("kwargs, field", [
    (dict(duration=-1.0), "duration"),
    (dict(q0=[float("nan")]), "q0"),
    (dict(samples=1), "samples"),
])
def test_scenario_rejects_bad_input(kwargs, field):
    args = dict(trajectory=STEP, q0=[0.1], duration=1.0)
    args.update(kwargs)
    with pytest.raises(sim.InputError, match=f"^{field}: "):
        sim.Scenario(**args)


def test_rest_to_rest_is_c4():
    traj = sim.RestToRest([0.0], [1.0], 0.8, t0=0.1)
    h = 1e-6
    for t in (0.25, 0.5, 0.77):  # interior: each derivative is the derivative of the one before
        jet = traj.jet(t)
        for k in range(4):
            fd = (traj.jet(t + h)[k] - traj.jet(t - h)[k]) / (2 * h)
            assert abs(fd[0] - jet[k + 1][0]) < 1e-5 * max(1.0, abs(jet[k + 1][0]))
    for t_end, value in ((0.1, 0.0), (0.9, 1.0)):  # ends: derivatives 0..4 continuous (C⁴); the 5th jumps
        for eps in (1e-3, 1e-4):
            before, after = traj.jet(t_end - eps), traj.jet(t_end + eps)
            np.testing.assert_allclose(before[0], [value], atol=1e-9)
            np.testing.assert_allclose(after[0], [value], atol=1e-9)
            # |x⁽ᵏ⁾(t_end ± ε)| = O(ε^(5−k)) on the moving side, 0 on the resting side
            assert np.abs(np.concatenate([before[1:, 0], after[1:, 0]])).max() < 5e4 * eps


def test_simresult_repr_is_a_short_summary(single_joint):
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains()),
                       sim.Scenario(STEP, [0.15708], 0.05, samples=11))
    text = repr(res)
    assert text.startswith("SimResult('decoupling', ok, t_end=0.05 s, final_error=") and len(text) < 200
    assert "message='reached the end of the simulation'" in text


def test_passivity_check_fails_for_the_sp_controller_against_a_wall():
    """DESIGN §8: the check can fail — the singular-perturbation loop is not passive with V_c's storage."""
    robot = sim.SingleJoint(2.5, 0.0, 12000.0, 0.5)
    gains = table1_gains(wq_hz=4.5)                         # below the SP limit: the motion itself is stable
    P = joint_space_P(robot, gains)
    wall = sim.PassiveWall([-1.0], offset=0.02, stiffness=2000.0, damping=20.0)          # a wall at q = 0.02
    sc = sim.Scenario(sim.ConstantTarget([0.1]), [0.0], 1.0, force=wall, samples=2001)
    checks = {}
    for name in ("decoupling", "singular-perturbation"):
        res = sim.simulate(robot, sim.make_controller(name, robot, gains), sc, ideal=False)
        assert res.success and np.max([wall.penetration(x) for x in res.x]) > 1e-3
        checks[name] = sim.passivity_balance(res, P)
    assert checks["decoupling"].max_violation < 1e-6 * checks["decoupling"].scale
    assert checks["singular-perturbation"].max_violation > 1e-3 * checks["singular-perturbation"].scale
    t1, t2 = checks["singular-perturbation"].interval
    assert 0.0 <= t1 < t2 <= 1.0


def test_passivity_check_sees_a_violation_after_the_start():
    """A storage that rises late on is a violation on [t₁, t₂] even when V(t) − V(0) stays negative."""
    from types import SimpleNamespace

    t = np.linspace(0.0, 1.0, 11)
    V = np.array([10.0, 5.0, 2.0, 1.0, 0.5, 3.0, 0.4, 0.3, 0.2, 0.1, 0.0])   # rises by 2.5 J on [0.4, 0.5]
    res = SimpleNamespace(t=t, supplied_energy=np.zeros(11))
    import flexcert.sim.checks as checks

    original = checks.lyapunov_function
    checks.lyapunov_function = lambda result, P: V
    try:
        c = checks.passivity_balance(res, None)
    finally:
        checks.lyapunov_function = original
    assert c.max_violation == pytest.approx(2.5) and c.interval == (pytest.approx(0.4), pytest.approx(0.5))
    assert np.max(V - V[0]) <= 0                                          # the old check (against t = 0) passed


class _OffByOnePercent(sim.Decoupling):
    """The decoupling law (11) with τ̈_d 1 % too large: (13) no longer holds exactly."""

    name = "decoupling"

    def output(self, t, m, scenario):
        from flexcert.sim.control import compensation, desired_torque_jet
        from flexcert.sim.controllers import decoupling_torque_control

        model, gains = self.model, self.gains
        jet = desired_torque_jet(model, gains, scenario.trajectory, scenario.force, t, m.q, m.v, m.tau, m.tau_dot)
        z, z_dot = m.tau - jet.tau_d, m.tau_dot - jet.tau_d_dot
        u = decoupling_torque_control(model, gains, jet.tau_d, 1.01 * jet.tau_d_ddot, z, z_dot)
        return sim.ControlOutput(u + compensation(model, m.q, m.v, m.tau, jet.tau_ext, qddot=jet.qddot),
                                 jet.tau_ext, jet.F_ext, jet.qddot)


def test_lyapunov_check_fails_when_the_desired_torque_jet_is_one_percent_off():
    """DESIGN §8: a 1 % error in τ̈_d breaks the exact cascade, and V_c with the certificate's P rises."""
    from flexcert import verify

    robot = sim.planar_2r(task="joint")
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    gains = sim.GainSet([300.0, 200.0], [40.0, 25.0], Ks, Kt)
    P = verify.certify(robot, gains).P
    traj = sim.RestToRest([0.2, 0.9], [0.9, 0.2], duration=0.4, t0=0.05)
    sc = sim.Scenario(traj, [0.2, 0.9], 0.6, samples=1201)
    exact = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    off = sim.simulate(robot, _OffByOnePercent(robot, gains), sc, ideal=False)
    assert exact.success and off.success
    good, bad = sim.lyapunov_decrease(exact, P), sim.lyapunov_decrease(off, P)
    assert good.checked_fraction == 1.0 and bad.checked_fraction == 1.0
    assert bad.max_increase_joules > 100 * max(good.max_increase_joules, 1e-12)
    assert sim.cascade_residual(off, robot, gains).residual > 100 * sim.cascade_residual(exact, robot, gains).residual


def test_wall_force_and_energy_have_a_smooth_onset():
    wall = sim.PassiveWall([1.0], offset=0.0, stiffness=1000.0, damping=0.0, onset=1e-3)
    deltas = np.linspace(-2e-3, 3e-3, 5001)
    F = np.array([wall.force(0.0, np.array([-d]), np.zeros(1))[0] for d in deltas])
    E = np.array([wall.energy(np.array([-d])) for d in deltas])
    dF = np.gradient(F, deltas)
    assert np.max(np.abs(np.diff(dF))) < 1.0 * (deltas[1] - deltas[0]) * 1000.0 / 1e-3 * 3   # no jump in dF/dδ
    np.testing.assert_allclose(np.gradient(E, deltas)[1:-1], F[1:-1], atol=1e-3)               # dE/dδ = k s(δ)
    assert wall.force(0.0, np.array([-5e-3]), np.zeros(1))[0] == pytest.approx(1000.0 * (5e-3 - 0.5e-3))


@pytest.mark.heavy
@pytest.mark.parametrize("jets", ["differences", "exact"])
def test_the_decoupling_cascade_holds_through_a_smooth_contact(jets, monkeypatch):
    """DESIGN §8: with the difference stencils the C¹ onset keeps the cascade residual below 1e-6 through
    contact (2.8e-6 with C⁰: the stencils straddle the kink); exact jets differentiate each piece of
    the contact law and hold it below 1e-7 with either onset."""
    set_flexcert(monkeypatch, jets=jets)
    residual = {}
    for onset in (0.0, 1e-4):
        robot, gains, wall, res = _push_into_a_wall(onset)
        assert res.success and max(wall.penetration(x) for x in res.x) > 1e-2
        assert res.jets["backend"] == "differences" if jets == "differences" else res.jets["backend"].startswith("casadi")
        residual[onset] = sim.cascade_residual(res, robot, gains).residual
    if jets == "differences":
        assert residual[1e-4] < 1e-6 < residual[0.0]
    else:
        assert max(residual.values()) < 1e-7


# --- a tool pointing down: the ZYX angles sit on the branch cut ±π (DESIGN §16) ---------------------------

UR5_TOOL_DOWN = np.array([0.0, -1.2, 1.4, -1.77, -1.57, 1.57])     # tool z axis along −z: α ≈ −π, γ ≈ +π


def _pose_distance(a, b):
    """‖Δp‖ and the geodesic angle between the rotations of two pose series (independent of any chart branch)."""
    from scipy.spatial.transform import Rotation

    a, b = np.atleast_2d(a), np.atleast_2d(b)
    angle = (Rotation.from_euler("ZYX", a[:, 3:6]).inv() * Rotation.from_euler("ZYX", b[:, 3:6])).magnitude()
    return np.sqrt(np.linalg.norm(a[:, :3] - b[:, :3], axis=1) ** 2 + angle ** 2)


@pytest.fixture(scope="module")
def tool_down():
    """The UR5 with the tool pointing down: a step onto a set point exactly on the cut (α = −π, γ = π), and a
    motion that carries α through −π and γ through +π, both from a start off the target (z(0) ≠ 0)."""
    robot = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                          [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], task="cartesian", tip="tool0")
    Ks, Kt = torque_gains(robot)
    gains = sim.GainSet([1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3, Ks, Kt)
    x0 = robot.task_position(UR5_TOOL_DOWN)
    assert x0[3] == pytest.approx(-np.pi, abs=2e-3) and x0[5] == pytest.approx(np.pi, abs=2e-3)
    on_cut = sim.ConstantTarget(np.r_[x0[:3] + [0.02, 0.01, -0.01], -np.pi, x0[4], np.pi])
    across = sim.RestToRest(x0 + [0.01, 0.0, 0.0, 0.01, 0.0, -0.01], x0 + [0.03, -0.02, 0.02, -0.03, 0.01, 0.03],
                            0.4, t0=0.05)
    return {name: sim.simulate(robot, sim.Decoupling(robot, gains), sim.Scenario(traj, UR5_TOOL_DOWN, 0.6, samples=301))
            for name, traj in (("on_cut", on_cut), ("across", across))}


@pytest.mark.heavy
@pytest.mark.parametrize("name", ["on_cut", "across"])
def test_a_tool_pointing_down_deviates_from_the_ideal_impedance_by_its_true_distance(tool_down, name):
    """The summary's ideal_deviation and final_error are the poses' distances (the geodesic angle, from rotation
    matrices), not 2π: the set point on the cut used to give ideal_deviation = 2π."""
    res = tool_down[name]
    assert res.success and res.wrapped_angles == (3, 4, 5)
    summary = res.summary()
    deviation = _pose_distance(res.x, res.x_ideal).max()
    assert 1e-4 < deviation < 1e-2                                   # a real deviation: z(0) ≠ 0
    assert summary["ideal_deviation"] == pytest.approx(deviation, rel=0.02)
    final = _pose_distance(res.x[-1], res.x_d[-1])[0]
    assert 1e-4 < final < 1e-2
    assert summary["final_error"] == pytest.approx(final, rel=0.02)


@pytest.mark.heavy
@pytest.mark.parametrize("name", ["on_cut", "across"])
def test_a_tool_pointing_down_stores_continuous_angles_on_the_targets_branch(tool_down, name):
    res = tool_down[name]
    for series in (res.x, res.x_ideal):
        assert np.abs(np.diff(series[:, 3:], axis=0)).max() < 0.01          # no 2π jump between samples
    np.testing.assert_allclose(res.x - res.x_d, res.e, rtol=0, atol=1e-12)  # x on the branch of x_d
    np.testing.assert_allclose(res.x[0], res.x_ideal[0], rtol=0, atol=1e-15)
    if name == "across":                                             # the motion did cross the cut
        assert res.x[:, 3].min() < -np.pi < res.x[:, 3].max() and res.x[:, 5].min() < np.pi < res.x[:, 5].max()


@pytest.mark.heavy
def test_the_ideal_deviation_takes_angle_differences_modulo_two_pi(tool_down):
    """x_ideal read a whole turn away (another branch) is the same trajectory; for a joint task it is not."""
    import dataclasses

    res = tool_down["across"]
    turned = res.x_ideal + np.array([0.0, 0.0, 0.0, 2 * np.pi, -2 * np.pi, 4 * np.pi])
    moved = dataclasses.replace(res, x_ideal=turned)
    assert moved.ideal_deviation == pytest.approx(res.ideal_deviation, rel=1e-9)
    assert dataclasses.replace(moved, wrapped_angles=()).ideal_deviation > 2 * np.pi


def _signals_one_sample_at_a_time(plant, gains, scenario, res, k):
    """The output signals of sample k from the single-sample functions (the post-processing's reference)."""
    t, q, v = float(res.t[k]), res.q[k], res.q_dot[k]
    xd = scenario.trajectory.jet(t)
    x, J, _ = plant.kinematics(q)
    e = plant.task_error(x, xd[0])
    edot = J @ v - xd[1]
    tau_ext, F = sim.external_torque(plant, scenario.force, t, q, v)
    rate = np.linalg.solve(J, edot)
    return {"tau_d": sim.desired_torque(plant, gains, q, v, xd, bool(getattr(scenario.trajectory, "constant", False))),
            "e": e, "e_dot": edot, "tau_ext": tau_ext, "F_ext": F,
            "kinetic_energy": 0.5 * rate @ plant.mass_matrix(q) @ rate,
            "potential_energy": 0.5 * e @ gains.Kd @ e, "environment_energy": scenario.force.energy(x),
            "power": edot @ F}


@pytest.mark.parametrize("case", ["ur5-tracking", "planar-wall"])
def test_the_batched_post_processing_is_the_per_sample_evaluation(case, ur5_cartesian):
    """The output signals are computed in batches over the samples: each equals its single-sample value, and a
    sample whose state is not finite is NaN in every signal (its neighbours unchanged)."""
    from flexcert.sim.simulate import _post_process

    if case == "ur5-tracking":
        plant, gains = ur5_cartesian, sim.GainSet([1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3,
                                                  *torque_gains(ur5_cartesian))
        x0 = plant.task_position(UR5_Q0)
        sc = sim.Scenario(sim.RestToRest(x0, x0 + np.array([0.05, -0.04, 0.03, 0.1, -0.05, 0.08]), 0.2, t0=0.02),
                          UR5_Q0, 0.25, samples=41)
        res = sim.simulate(plant, sim.Decoupling(plant, gains), sc, ideal=False)
    else:
        plant, gains, _, res = _push_into_a_wall()
        sc = sim.Scenario(sim.ConstantTarget(plant.task_position(res.q[0]) + [0.06, 0.0]), res.q[0], 1.0,
                          force=_push_into_a_wall()[2], samples=1001)
    assert res.success
    controller = sim.make_controller("decoupling", plant, gains)
    Y = np.hstack([res.q, res.q_dot, res.theta, res.theta_dot, res.supplied_energy[:, None]])
    Y[3, 0] = np.nan
    out = _post_process(plant, controller, sc, res.t, Y)
    picks = [0, 2, 4, len(res.t) // 2, len(res.t) - 1]
    for k in picks:
        for name, ref in _signals_one_sample_at_a_time(plant, gains, sc, res, k).items():
            np.testing.assert_allclose(out[name][k], ref, rtol=1e-10, atol=1e-10 * max(1.0, np.max(np.abs(ref))),
                                       err_msg=f"{name} at sample {k}")
    # res.z's τ_d is the compiled loop's (the grid integration's post-processing), out's the backend's: the two
    # agree to the rounding of τ_d, which z = τ − τ_d (near zero) shows
    np.testing.assert_allclose(out["z"][picks], res.z[picks], rtol=1e-9, atol=1e-12 * np.abs(res.tau_d).max())
    for name in ("tau_d", "tau_d_dot", "e", "x", "tau_ext", "kinetic_energy", "power"):
        assert np.all(np.isnan(out[name][3])), name
    if case == "planar-wall":
        assert np.max(np.abs(out["F_ext"][picks])) > 1.0 and np.max(out["environment_energy"][picks]) > 0


def _post_process_case():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.0, 45.0], [-7000.0, -3000.0])
    q0 = np.array([0.2, 1.4])
    x0 = robot.task_position(q0)
    sc = sim.Scenario(sim.RestToRest(x0, x0 + 0.01, 0.3, 0.0), q0, 0.3, samples=7)
    rng = np.random.default_rng(4)
    q = q0 + rng.normal(scale=0.05, size=(7, 2))
    Y = np.hstack([q, rng.normal(size=(7, 2)), q + 1e-3, rng.normal(size=(7, 2)), np.zeros((7, 1))])
    return robot, gains, sc, sim.make_controller("decoupling", robot, gains), np.linspace(0, 0.3, 7), Y


def _per_sample_rates(robot, gains, sc, times, Y, method):
    K, n = robot.K, robot.n
    return np.array([sim.desired_torque_jet(robot, gains, sc.trajectory, sc.force, t, y[:n], y[n:2 * n],
                                            K * (y[2 * n:3 * n] - y[:n]), K * (y[3 * n:4 * n] - y[n:2 * n]),
                                            method=method).tau_d_dot for t, y in zip(times, Y)])


def test_the_post_processing_keeps_the_jet_method_asked_for(monkeypatch):
    """From review: with FLEXCERT_JETS=differences the batch of exact rates must not replace the differences."""
    from flexcert.sim.simulate import _post_process

    robot, gains, sc, controller, times, Y = _post_process_case()
    set_flexcert(monkeypatch, jets="differences")
    out = _post_process(robot, controller, sc, times, Y)
    differences = _per_sample_rates(robot, gains, sc, times, Y, "differences")
    np.testing.assert_array_equal(out["tau_d_dot"], differences)
    assert np.abs(differences - _per_sample_rates(robot, gains, sc, times, Y, "exact")).max() > 0


@pytest.mark.parametrize("where", [0, 4])
def test_the_post_processing_asks_a_backend_with_its_own_jets_at_every_sample(monkeypatch, where):
    """From review: a backend's own jets win over the batch, asked at each sample (not only at the first)."""
    from flexcert.sim.simulate import _post_process

    robot, gains, sc, controller, times, Y = _post_process_case()
    marker = np.array([123.0, -456.0])
    own = sim.TorqueJet(np.zeros(2), marker, np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.0,
                        "own")
    monkeypatch.setattr(type(robot.dynamics), "torque_jet",
                        lambda self, gains, traj, force, t, *a: own if t == times[where] else None)
    out = _post_process(robot, controller, sc, times, Y)
    np.testing.assert_array_equal(out["tau_d_dot"][where], marker)
    exact = _per_sample_rates(robot, gains, sc, times, Y, "exact")
    others = [k for k in range(len(times)) if k != where]
    np.testing.assert_allclose(out["tau_d_dot"][others], exact[others], rtol=1e-12)


def test_an_exactly_singular_sample_is_nan_and_the_others_are_computed():
    """From review: one exactly singular Jacobian (the stretched planar 2R, q2 = 0) made the whole post-processing
    raise LinAlgError (simulate too); now that sample is NaN and the others equal a run without it."""
    from flexcert.sim.simulate import _post_process

    robot, gains, sc, controller, times, Y = _post_process_case()
    Y_singular = Y.copy()
    Y_singular[3, :2] = [0.3, 0.0]
    a, b = _post_process(robot, controller, sc, times, Y_singular), _post_process(robot, controller, sc, times, Y)
    assert np.linalg.det(robot.task_jacobian(Y_singular[3, :2])) == 0
    others = [0, 1, 2, 4, 5, 6]
    for name in ("tau_d", "tau_d_dot", "x", "e", "kinetic_energy"):
        assert np.all(np.isnan(a[name][3])), name
        np.testing.assert_array_equal(a[name][others], b[name][others])


@pytest.mark.parametrize("B", [[0.0, 1.0], [[0.0, 1.0]], [[0.0], [1.0], [2.0]]])
def test_zero_order_hold_refuses_a_b_of_the_wrong_shape(B):
    """From review: a 1-D B broadcast into a wrong Γ (python-control raised)."""
    with pytest.raises(sim.InputError, match=r"^zero_order_hold: expected A \(n, n\) and B \(n, m\)"):
        sim.zero_order_hold([[0.0, 1.0], [-4.0, -0.1]], B, 0.01)
