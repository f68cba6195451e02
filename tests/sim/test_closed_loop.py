"""The closed loop as one compiled function (sim/closed_loop.py) against the Python right-hand side that calls
the controller objects, Pinocchio's ABA and the staged jets: the same ẏ, event and rigid loop to rounding, for
both torque laws, every force kind, tracking and set-point targets, and plants that differ from the model."""

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import autodiff, closed_loop
from flexcert.sim.controllers import Measurement
from helpers import UR5_Q0, torque_gains, set_flexcert

pytestmark = pytest.mark.skipif(not autodiff.casadi_available(), reason="CasADi is not installed")


def _ur5():
    return sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                         [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")


def _cartesian_gains(robot, kd, dd):
    Ks, Kt = torque_gains(robot)
    return sim.GainSet(np.diag(kd), np.diag(dd), Ks, Kt)


def _case(name):
    """(plant, controller, scenario, q): a plant, a controller holding its model, a scenario, a configuration."""
    if name.startswith("single"):
        robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
        Ks, Kt = torque_gains(robot)
        gains = sim.GainSet([1200.0], [77.0], Ks, Kt)
        traj = sim.ConstantTarget([0.3]) if "target" in name else sim.Sinusoid([0.2], [0.1], 1.5)
        return robot, robot, gains, sim.Scenario(traj, [0.1], 1.0), np.array([0.12])
    if name.startswith("2r"):
        robot = sim.planar_2r(task="cartesian")
        gains = _cartesian_gains(robot, [900.0, 700.0], [60.0, 40.0])
        q = np.array([0.4, 1.2])
        x = robot.task_position(q)
        wall = sim.PassiveWall([1.0, 0.0], x[0] - 0.003, 2e4, 50.0, onset=1e-3)      # 3 mm into the wall
        return robot, robot, gains, sim.Scenario(sim.ConstantTarget(x + 0.05), q, 1.0, force=wall), q
    if name.startswith("3r"):
        robot = sim.planar_3r(task="cartesian")
        gains = _cartesian_gains(robot, [900.0, 700.0, 40.0], [60.0, 40.0, 3.0])
        q = np.array([0.3, 0.9, -0.4])
        x = robot.task_position(q)
        force = sim.ForcePulse([4.0, -2.0, 0.3], 0.0, 1.0, ramp=0.5)
        return robot, robot, gains, sim.Scenario(sim.RestToRest(x, x + [0.05, -0.03, 0.1], 1.0), q, 1.0,
                                                 force=force), q
    ur5 = _ur5()
    gains = _cartesian_gains(ur5, [1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3)
    x = ur5.task_position(UR5_Q0)
    traj = sim.RestToRest(x, x + [0.05, -0.04, 0.03, 0.1, -0.05, 0.08], 1.0)
    force = sim.NoForce()
    plant = ur5
    if "random" in name:
        force = sim.SmoothRandomForce(6, amplitude=5.0, seed=3)
    if "mismatch" in name:
        plant = sim.true_plant(ur5, stiffness_scale=0.8, motor_inertia_scale=1.1, link_mass_scale=1.15,
                               payload_mass=0.7,
                               actuation=sim.MotorActuation(torque_limit=150.0, viscous_friction=0.2,
                                                            coulomb_friction=0.5, coulomb_smoothing=0.05))
    return plant, ur5, gains, sim.Scenario(traj, UR5_Q0, 1.0, force=force), UR5_Q0


CASES = [("single-target", "decoupling"), ("single-sinusoid", "singular-perturbation"), ("2r-wall", "decoupling"),
         ("2r-wall", "singular-perturbation"), ("3r-pulse", "decoupling"), ("ur5-tracking", "decoupling"),
         ("ur5-random", "singular-perturbation"), ("ur5-mismatch", "decoupling"), ("ur5-mismatch-random", "decoupling")]


def _python_rhs(plant, controller, scenario, t, y):
    """What sim.simulate integrated before the compiled loop (its ``rhs``), written out."""
    n, K, force = plant.n, plant.K, scenario.force
    q, v, th, thd = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n]
    out = controller.output(t, Measurement(q, v, K * (th - q), K * (thd - v)), scenario)
    same = controller.model is plant
    tau_ext = out.tau_ext if same else sim.external_torque(plant, force, t, q, v)[0]
    power = float(v @ tau_ext - scenario.trajectory.jet(t)[1] @ out.F_ext) if force.present else 0.0
    excess = sim.torque_limit_excess(plant, out.tau_m)
    return np.concatenate([plant.rhs(t, y, out.tau_m, tau_ext, out.qddot if same else None), [power], excess])


def _states(plant, q, count=3, seed=5):
    rng = np.random.default_rng(seed)
    n = plant.n
    for _ in range(count):
        qq = q + rng.normal(scale=0.02, size=n)
        v = rng.normal(scale=0.5, size=n)
        th = qq + (plant.gravity(qq) + rng.normal(scale=5.0, size=n)) / plant.K        # ‖z‖ of several N m
        thd = v + rng.normal(scale=50.0, size=n) / plant.K
        yield np.concatenate([qq, v, th, thd, [0.0], np.zeros(n)])


@pytest.mark.parametrize("name,law", CASES)
def test_the_compiled_loop_is_the_python_right_hand_side(name, law):
    plant, model, gains, scenario, q = _case(name)
    controller = sim.make_controller(law, model, gains)
    fn = closed_loop.closed_loop_function(plant, controller, scenario)
    assert fn is not None and fn.backend.startswith("casadi")
    rhs, _, _ = fn.bind(plant, controller, scenario)
    for k, y in enumerate(_states(plant, q)):
        t = 0.1 + 0.3 * k
        ref = _python_rhs(plant, controller, scenario, t, y)
        got = rhs(t, y)
        assert got.shape == ref.shape
        n = plant.n
        for block in (slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n)):
            scale = max(np.abs(ref[block]).max(), 1e-3)
            np.testing.assert_allclose(got[block], ref[block], rtol=0, atol=1e-10 * scale)
        assert got[4 * n] == pytest.approx(ref[4 * n], rel=1e-9, abs=1e-12)          # the port power
        np.testing.assert_allclose(got[4 * n + 1:], ref[4 * n + 1:], rtol=1e-9, atol=1e-9)   # the limit excess


def test_the_torque_law_matters_in_the_compiled_loop():
    """The two laws give different θ̈ at a state with a torque error (the loop does read the law)."""
    plant, model, gains, scenario, q = _case("ur5-tracking")
    y = next(_states(plant, q))
    out = [closed_loop.closed_loop_function(plant, sim.make_controller(law, model, gains), scenario)
           .bind(plant, sim.make_controller(law, model, gains), scenario)[0](0.2, y) for law in sim.CONTROLLERS]
    assert np.abs(out[0][18:24] - out[1][18:24]).max() > 1.0


@pytest.mark.parametrize("name", ["2r-wall", "ur5-tracking", "ur5-mismatch"])
def test_the_compiled_event_and_rigid_loop(name):
    """‖e‖ (wrapped angles) and ‖τ − τ_d‖ of the divergence event, and (q̇, q̈) of the rigid loop (20)."""
    plant, model, gains, scenario, q = _case(name)
    controller = sim.make_controller("decoupling", model, gains)
    _, event, rigid = closed_loop.closed_loop_function(plant, controller, scenario).bind(plant, controller, scenario)
    n, traj = plant.n, scenario.trajectory
    for k, y in enumerate(_states(plant, q)):
        t = 0.2 * k
        qq, v = y[:n], y[n:2 * n]
        e = plant.task_error(plant.task_position(qq), traj.jet(t)[0])
        z = plant.K * (y[2 * n:3 * n] - qq) - sim.desired_torque(model, gains, qq, v, traj.jet(t))
        np.testing.assert_allclose(event(t, y), [np.linalg.norm(e), np.linalg.norm(z), np.abs(v).max()], rtol=1e-10)
        tau_ext = sim.external_torque(model, scenario.force, t, qq, v)[0]
        qdd = model.forward_dynamics(qq, v, sim.desired_torque(model, gains, qq, v, traj.jet(t)) + tau_ext)
        got = rigid(t, y[:2 * n])
        np.testing.assert_array_equal(got[:n], v)
        np.testing.assert_allclose(got[n:], qdd, rtol=0, atol=1e-10 * np.abs(qdd).max())


def test_angles_are_wrapped_as_the_task_error():
    """A target whose angles differ by about 2π from the pose: the event's ‖e‖ is the wrapped error's."""
    ur5 = _ur5()
    gains = _cartesian_gains(ur5, [1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3)
    x = ur5.task_position(UR5_Q0)
    target = x + np.array([0.01, 0.0, 0.0, 2 * np.pi - 0.05, -2 * np.pi + 0.02, 0.03])
    scenario = sim.Scenario(sim.ConstantTarget(target), UR5_Q0, 1.0)
    controller = sim.make_controller("decoupling", ur5, gains)
    rhs, event, _ = closed_loop.closed_loop_function(ur5, controller, scenario).bind(ur5, controller, scenario)
    y = np.concatenate([sim.initial_state(ur5, scenario), [0.0], np.zeros(6)])
    e = ur5.task_error(x, target)
    assert np.abs(e).max() < 0.06
    assert event(0.0, y)[0] == pytest.approx(np.linalg.norm(e), rel=1e-12)
    np.testing.assert_allclose(rhs(0.0, y), _python_rhs(ur5, controller, scenario, 0.0, y), rtol=1e-9, atol=1e-9)


def test_the_compiled_wrap_is_wrap_angle():
    """The CasADi twin of :func:`flexcert.sim.task.wrap_angle` (floor for the modulus): the same angle in (−π, π]
    at the ends of the interval, at odd multiples of π and across several turns; other rows untouched."""
    import casadi as ca

    values = np.concatenate([[np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 2 * np.pi, 0.0, np.pi - 1e-9, -np.pi + 1e-9,
                              np.pi + 1e-9, 2 * np.pi - 0.02], np.random.default_rng(8).uniform(-20.0, 20.0, 30)])
    e = ca.SX.sym("e", 2)
    wrap = ca.Function("wrap", [e], [closed_loop._wrapped(ca, e, (1,))])
    for a in values:
        got = np.asarray(wrap([7.5, a])).ravel()
        assert got[0] == 7.5
        assert got[1] == pytest.approx(float(sim.wrap_angle(a)), abs=1e-14)
        assert -np.pi < got[1] <= np.pi


def test_two_bindings_keep_their_own_gains():
    """Bound callers of one compiled function hold their constants in buffers of their own."""
    plant, model, gains, scenario, q = _case("ur5-tracking")
    soft = sim.GainSet(gains.Kd / 4, gains.Dd / 2, gains.Ks, gains.Kt)
    c1, c2 = sim.make_controller("decoupling", model, gains), sim.make_controller("decoupling", model, soft)
    fn = closed_loop.closed_loop_function(plant, c1, scenario)
    assert closed_loop.closed_loop_function(plant, c2, scenario) is fn          # gains are inputs, not code
    r1, r2 = fn.bind(plant, c1, scenario)[0], fn.bind(plant, c2, scenario)[0]
    y = next(_states(plant, q))
    a, b, a_again = r1(0.3, y), r2(0.3, y), r1(0.3, y)
    np.testing.assert_array_equal(a, a_again)
    np.testing.assert_allclose(b, _python_rhs(plant, c2, scenario, 0.3, y), rtol=1e-9, atol=1e-8)
    assert np.abs(a - b).max() > 1.0


def test_where_the_compiled_loop_does_not_apply(monkeypatch):
    plant, model, gains, scenario, q = _case("ur5-tracking")

    class MyLaw(sim.Decoupling):
        name = "mine"

    support = closed_loop.closed_loop_support
    assert support(plant, MyLaw(model, gains), scenario).startswith("the controller MyLaw")
    sampled = sim.make_controller("decoupling", model, gains, sim.Timing(rate_hz=1000.0))
    assert support(plant, sampled, scenario).startswith("a sampled controller")
    varying = sim.GainSet(gains.Kd, gains.Dd, gains.Ks, gains.Kt, damping_of_q=lambda qq: gains.Dd)
    assert "configuration-dependent" in support(plant, sim.make_controller("decoupling", model, varying), scenario)
    set_flexcert(monkeypatch, jets="differences")
    assert support(plant, sim.make_controller("decoupling", model, gains), scenario).startswith("differences")
    assert closed_loop.closed_loop_function(plant, sim.make_controller("decoupling", model, gains), scenario) is None


def test_simulate_reports_what_it_integrated(monkeypatch):
    robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    Ks, Kt = torque_gains(robot)
    gains = sim.GainSet([1200.0], [77.0], Ks, Kt)
    scenario = sim.Scenario(sim.ConstantTarget([0.3]), [0.1], 0.2, samples=21, torque_offset=[5.0])
    fast = sim.simulate(robot, sim.Decoupling(robot, gains), scenario)
    assert fast.rhs.startswith("casadi") and fast.summary()["rhs"] == fast.rhs
    set_flexcert(monkeypatch, jets="differences")
    slow = sim.simulate(robot, sim.Decoupling(robot, gains), scenario)
    assert slow.rhs == "python: differences requested (the jets setting; FLEXCERT_JETS at the command line)"
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-7)          # the differences' own error
    assert fast.max_torque_error > 4.0


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_recursive_newton_euler_is_pinocchios(name):
    """ID(q, q̇, q̈) of the expressions against pinocchio.rnea; C(q, v)w by polarization against Pinocchio's C."""
    import pinocchio as pin

    if name == "ur5":
        robot = _ur5()
    else:
        robot = sim.UrdfRobot("builtin:panda", [2e4] * 7, [0.5] * 7, "cartesian", "panda_link8", extra_joint=3)
    sym = autodiff.symbolic_model(robot)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(11)
    for _ in range(4):
        q, v, a, w = rng.normal(size=(4, robot.n))
        ref = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(np.asarray(sym.inverse_dynamics(q, v, a)).ravel(), ref, rtol=0,
                                   atol=1e-13 * np.abs(ref).max())
        Cw = pin.computeCoriolisMatrix(model, data, q, v) @ w
        np.testing.assert_allclose(np.asarray(sym.coriolis_product(q, v, w)).ravel(), Cw, rtol=0,
                                   atol=1e-13 * np.abs(Cw).max())


@pytest.mark.parametrize("name,law", CASES)
def test_the_compiled_law_is_the_controllers_output(name, law):
    """The law at a measurement, compiled (the sampled-data loop's samples, the reports' commanded torques), equals
    the controller's Python ``output`` (the exact jets and the compensation (6))."""
    plant, model, gains, scenario, q = _case(name)
    controller = sim.make_controller(law, model, gains, sim.Timing(1000.0, 1))
    compiled = closed_loop.compiled_law(controller, scenario)
    assert compiled is not None and closed_loop.sampled_law_function(plant, controller, scenario) is not None
    n = model.n
    for k, y in enumerate(_states(plant, q)):
        t = 0.1 + 0.3 * k
        qq, v = y[:n], y[n:2 * n]
        tau, tau_dot = plant.K * (y[2 * n:3 * n] - qq), plant.K * (y[3 * n:4 * n] - v)
        ref = controller.output(t, Measurement(qq, v, tau, tau_dot), scenario).tau_m
        np.testing.assert_allclose(compiled(t, qq, v, tau, tau_dot), ref, rtol=1e-9,
                                   atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_the_law_has_no_compiled_form_for_a_controller_it_does_not_know():
    plant, model, gains, scenario, _ = _case("single-target")

    class Custom(sim.controllers.Decoupling):
        name = "custom"

    controller = Custom(model, gains, sim.Timing(1000.0, 0))
    assert closed_loop.compiled_law(controller, scenario) is None
    assert closed_loop.sampled_law_function(plant, controller, scenario) is None
    continuous = sim.make_controller("decoupling", model, gains)
    assert closed_loop.sampled_law_function(plant, continuous, scenario) is None       # the whole loop is compiled
    assert closed_loop.compiled_law(continuous, scenario) is not None


def test_without_a_compiler_the_commanded_torques_come_from_the_python_law(monkeypatch):
    set_flexcert(monkeypatch, compile=False)
    _, model, gains, scenario, _ = _case("single-target")
    assert closed_loop.compiled_law(sim.make_controller("decoupling", model, gains), scenario) is None
