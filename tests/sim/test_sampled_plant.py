"""The plant between control samples in generated code against the reference path (solve_ivp's DOP853 on the
plant's Python right-hand side): the same trajectories, verdicts and integrals on every kind of plant and force."""

import itertools

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import Timing, sampled_plant
from helpers import UR5_Q0, table1_gains, torque_gains

pytestmark = pytest.mark.skipif(sim.codegen.compiler() is None, reason="no C compiler")

Q_EQ = 0.1745


def _single_joint(bw=3.5):
    robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    return robot, robot, table1_gains(wq_hz=bw), sim.Scenario(sim.ConstantTarget([Q_EQ]), [Q_EQ + 0.005], 0.3,
                                                               samples=61)


def _planar(force):
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], *torque_gains(robot, 18.0, 0.2))
    q0 = np.array([0.2, 1.4])
    x0 = robot.task_position(q0)
    if force == "wall":
        force = sim.PassiveWall([-1.0, 0.0], offset=-(x0[0] + 0.01), stiffness=5000.0, damping=200.0, onset=1e-4)
    elif force == "pulse":
        force = sim.ForcePulse([5.0, -3.0], start=0.05, duration=0.1)
    else:
        force = sim.SmoothRandomForce(2, amplitude=8.0, max_frequency_hz=5.0, seed=3)
    traj = sim.RestToRest(x0, x0 + np.array([0.04, 0.01]), 0.2, t0=0.02)
    return robot, robot, gains, sim.Scenario(traj, q0, 0.3, force=force, samples=76)


def _case(name):
    if name == "single-joint":
        return _single_joint()
    if name.startswith("planar-"):
        return _planar(name.split("-", 1)[1])
    if name == "actuated":                     # a torque limit the command reaches, viscous and Coulomb friction
        model, _, gains, sc = _single_joint()
        act = sim.MotorActuation(torque_limit=9.0, viscous_friction=0.3, coulomb_friction=0.8,
                                 coulomb_smoothing=0.05)
        return sim.true_plant(model, stiffness_scale=0.9, actuation=act), model, gains, sc
    if name == "sensor":
        model, _, gains, sc = _single_joint()
        return sim.true_plant(model, sensor=sim.TorqueSensor(noise=0.05, noise_rate=2.0, resolution=0.01, seed=7)), \
            model, gains, sc
    if name == "ur5-mismatch":
        model = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                              [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")
        gains = sim.GainSet([1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3, *torque_gains(model, 5.0, 0.7))
        x0 = model.task_position(UR5_Q0)
        sc = sim.Scenario(sim.ConstantTarget(x0 + np.array([0.01, 0.0, -0.01, 0.02, 0.0, 0.0])), UR5_Q0, 0.01,
                          samples=6)
        return sim.true_plant(model, stiffness_scale=1.1, payload_mass=0.3), model, gains, sc
    raise KeyError(name)


def _both(name, law, timing, monkeypatch):
    plant, model, gains, sc = _case(name)
    controller = sim.make_controller(law, model, gains, timing)
    compiled = sim.simulate(plant, controller, sc)
    with monkeypatch.context() as m:
        m.setattr(sampled_plant, "plant_step_function", lambda p, s: None)
        reference = sim.simulate(plant, controller, sc)
    return compiled, reference


def _assert_same_run(a, b, rtol):
    assert (a.success, a.diverged, a.status) == (b.success, b.diverged, b.status)
    assert a.t.shape == b.t.shape and np.array_equal(a.t, b.t)
    for field in ("q", "q_dot", "theta", "theta_dot", "tau", "z", "supplied_energy"):
        x, y = getattr(a, field), getattr(b, field)
        scale = max(float(np.abs(y).max()), 1e-6)
        assert np.abs(x - y).max() <= rtol * scale, (field, np.abs(x - y).max(), scale)
    if b.torque_limit_excess is not None:
        np.testing.assert_allclose(a.torque_limit_excess, b.torque_limit_excess, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("name", ["single-joint", "planar-wall", "planar-pulse", "planar-random", "actuated",
                                  "sensor", "ur5-mismatch"])
@pytest.mark.parametrize("law", sim.CONTROLLERS)
def test_the_compiled_plant_steps_give_the_reference_trajectory(name, law, monkeypatch):
    compiled, reference = _both(name, law, Timing(1000.0, 1), monkeypatch)
    assert compiled.rhs.startswith("casadi-compiled: the plant between samples")
    assert reference.rhs.startswith("python: the plant between samples")
    assert compiled.success
    _assert_same_run(compiled, reference, 1e-8)


def test_the_cases_exercise_what_they_name(monkeypatch):
    """The wall is touched, the force of time acts, the torque limit is reached, the sensor is noisy."""
    wall, _ = _both("planar-wall", "decoupling", Timing(1000.0, 0), monkeypatch)
    assert np.max(wall.environment_energy) > 1e-4
    pulse, _ = _both("planar-pulse", "decoupling", Timing(1000.0, 0), monkeypatch)
    assert np.max(np.abs(pulse.F_ext)) > 4.0 and abs(pulse.supplied_energy[-1]) > 1e-6
    limited, _ = _both("actuated", "decoupling", Timing(1000.0, 1), monkeypatch)
    assert limited.torque_limit_excess[0] > 0
    noisy, _ = _both("sensor", "decoupling", Timing(1000.0, 1), monkeypatch)
    clean, _ = _both("single-joint", "decoupling", Timing(1000.0, 1), monkeypatch)
    assert 1e-9 < np.abs(noisy.theta - clean.theta).max() < 1e-3


@pytest.mark.parametrize("law,bw", [("decoupling", 90.0), ("singular-perturbation", 7.5)])
def test_a_diverging_sampled_loop_stops_at_the_same_sample(law, bw, monkeypatch):
    """Above their sampled limits (decoupling 74.98 Hz, SP 6.715 Hz at 1 kHz + one sample) both paths leave the
    bounds at the same control sample."""
    robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    sc = sim.Scenario(sim.ConstantTarget([Q_EQ]), [Q_EQ + 0.005], 3.0, samples=301)
    controller = sim.make_controller(law, robot, table1_gains(wq_hz=bw), Timing(1000.0, 1))
    compiled = sim.simulate(robot, controller, sc)
    with monkeypatch.context() as m:
        m.setattr(sampled_plant, "plant_step_function", lambda p, s: None)
        reference = sim.simulate(robot, controller, sc)
    assert compiled.diverged and reference.diverged
    assert compiled.t[-1] == reference.t[-1] and compiled.message == reference.message
    _assert_same_run(compiled, reference, 1e-6)


def test_a_plant_without_expressions_takes_the_reference_path():
    class Opaque:
        """A dynamics backend with no CasADi expressions."""

    plant, _, _, sc = _single_joint()
    fake = type("P", (), {"actuation": None, "dynamics": Opaque(), "task_map": plant.task_map, "n": 1,
                          "task_dim": 1})()
    reason = sampled_plant.sampled_plant_support(fake, sc)
    assert reason is not None and reason.startswith("the plant")
    assert sampled_plant.plant_step_function(fake, sc) is None


def test_the_step_is_scipys_dop853_step():
    """One compiled step from a state equals scipy's DOP853 step (rk_step with its tableau) on the plant's Python
    right-hand side: the solution, the derivative at its end and the error norm."""
    from scipy.integrate._ivp import rk

    plant, _, _, sc = _planar("wall")
    x0 = plant.task_position(np.array([0.2, 1.4]))
    sc = sim.Scenario(sc.trajectory, sc.q0, 0.3, force=sim.PassiveWall([-1.0, 0.0], offset=-(x0[0] - 0.005),
                                                                      stiffness=5000.0, damping=200.0, onset=1e-4))
    fn = sampled_plant.plant_step_function(plant, sc)
    n = plant.n
    y = np.concatenate([[0.2, 1.4], [0.3, -0.2], [0.2 + 2e-3, 1.4 - 1e-3], [1.0, -2.0], [0.0], [0.0, 0.0]])
    assert np.abs(sim.external_torque(plant, sc.force, 0.01, y[:n], y[n:2 * n])[1]).max() > 1.0    # in contact
    tau_m, excess, h, rtol, atol = np.array([3.0, -1.0]), np.array([0.5, 0.0]), 2e-4, 1e-10, 1e-12
    traj, force = sc.trajectory, sc.force

    def python_rhs(t, yy):
        tau_ext, F = sim.external_torque(plant, force, t, yy[:n], yy[n:2 * n])
        power = float(yy[n:2 * n] @ tau_ext - traj.jet(t)[1] @ F)
        return np.concatenate([plant.rhs(t, yy, tau_m, tau_ext), [power], excess])

    t = 0.01
    f0 = python_rhs(t, y)
    solver = rk.DOP853(python_rhs, t, y, 1.0, rtol=rtol, atol=atol)
    y_ref, f_ref = rk.rk_step(python_rhs, t, y, f0, h, solver.A, solver.B, solver.C, solver.K)
    scale = atol + np.maximum(np.abs(y), np.abs(y_ref)) * rtol
    err_ref = solver._estimate_error_norm(solver.K, h, scale)
    W = np.column_stack([np.concatenate([np.zeros(2), traj.jet(t + c * h)[1]]) for c in np.append(solver.C[1:], 1.0)])
    step = fn._calls["step"].bound({6: plant.K, 7: plant.B, 8: np.concatenate([np.full(n, np.inf), np.zeros(2 * n),
                                                                                [1.0]]),
                                    9: np.concatenate([force.normal, [force.offset, force.k, force.lam,
                                                                      force.onset]]),
                                    10: np.array([rtol, atol])})
    y_new, f_new, err = step(y, f0, np.array([h]), tau_m, excess, W.ravel(order="F"))
    np.testing.assert_allclose(y_new, y_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(f_new, f_ref, rtol=1e-9, atol=1e-9 * np.abs(f_ref).max())
    assert err[0] == pytest.approx(err_ref, rel=1e-3) and err_ref > 0          # a difference of stage sums: rounding


def test_an_overflowing_trial_step_is_rejected_and_retried_as_scipy_does(monkeypatch):
    """Found in review: a planar 2R hitting a wall of 1e12 N/m at 2 m/s overflows a trial step's error norm; the
    compiled steps stopped the run there ("non-finite"), scipy shrinks the step and goes on. Both reach
    the end now, on the same trajectory."""
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], *torque_gains(robot, 18.0, 0.2))
    q0 = np.array([0.2, 1.4])
    x0 = robot.task_position(q0)
    v0 = np.linalg.solve(robot.task_jacobian(q0), [2.0, 0.0])
    wall = sim.PassiveWall([-1.0, 0.0], offset=-(x0[0] + 1e-4), stiffness=1e12, damping=1e14)
    sc = sim.Scenario(sim.ConstantTarget(x0), q0, 0.003, force=wall, v0=v0, theta_dot0=v0, samples=4)
    controller = sim.make_controller("decoupling", robot, gains, Timing(1000.0, 0))
    compiled = sim.simulate(robot, controller, sc, ideal=False)
    with monkeypatch.context() as m:
        m.setattr(sampled_plant, "plant_step_function", lambda p, s: None)
        reference = sim.simulate(robot, controller, sc, ideal=False)
    assert reference.message == "reached the end of the simulation"
    assert compiled.message == reference.message
    np.testing.assert_allclose(compiled.q, reference.q, rtol=0, atol=1e-6 * np.abs(reference.q).max())


def test_the_period_start_is_scipys_initial_step():
    """The compiled start of a period (f at t0 and scipy's select_initial_step, order 7) and the Python one used with
    forces of time both equal scipy's own, at states of different scales (both branches of its h0)."""
    from scipy.integrate._ivp.common import select_initial_step

    plant, _, _, sc = _single_joint()
    fn = sampled_plant.plant_step_function(plant, sc)
    n, rtol, atol, T = plant.n, 1e-10, 1e-12, 1e-3
    act = np.concatenate([np.full(n, np.inf), np.zeros(2 * n), [1.0]])
    start = fn._calls["start"].bound({3: plant.K, 4: plant.B, 5: act, 6: np.zeros(5), 7: np.array([rtol, atol])})
    rhs = fn._calls["rhs"].bound({1: np.zeros(2), 4: plant.K, 5: plant.B, 6: act, 7: np.zeros(5)})
    tau_m, excess = np.array([9.0]), np.array([0.0])
    cases = [np.array([0.18, 0.0, 0.18 + 1e-4, 0.0, 0.0, 0.0]), np.array([0.18, 2.0, 0.19, -40.0, 1.0, 0.0]),
             np.zeros(6)]
    fun = lambda t, yy: rhs(yy, tau_m, excess)[0]              # noqa: E731
    for y, T in itertools.product(cases, (1e-3, 0.1)):           # a 1 kHz and a 10 Hz controller's period
        f0 = fun(0.0, y)
        ref = select_initial_step(fun, 0.0, y, T, np.inf, f0, 1, 7, rtol, atol)
        f_c, h_c = start(y, tau_m, excess, np.array([T]))
        np.testing.assert_allclose(f_c, f0, rtol=1e-14, atol=1e-14)
        assert h_c[0] == pytest.approx(ref, rel=1e-12)
        assert sampled_plant._initial_step(fun, 0.0, y, T, f0, rtol, atol) == (pytest.approx(ref, rel=1e-14), 1)
    assert len({round(float(start(y, tau_m, excess, np.array([T]))[1][0]), 12) for y in cases}) == 3


@pytest.mark.parametrize("force", ["none", "wall"])
def test_the_step_evaluates_each_stage_once(force):
    """The step's outputs (solution, derivative at its end, error norm) share one graph: its instruction count is
    about twelve right-hand sides and the stage sums. Found in review: with each output's common subexpressions
    eliminated apart, the end derivative and the norm carried every stage again (59 205 instructions for the UR5,
    2.7× this bound, and as many times the CPU)."""
    model = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                          [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")
    sym = sim.autodiff.symbolic_model(model)
    fns = sampled_plant._step_expressions(sym, force, False)
    rhs, step = fns["rhs"].n_instructions(), fns["step"].n_instructions()
    size = 5 * model.n + 1
    stage_sums = size * 2 * (78 + 12 + 24)            # A's, B's and the two error estimates' coefficients
    assert 11 * rhs < step <= 13 * rhs + stage_sums
    assert fns["start"].n_instructions() <= 3 * rhs + 20 * size      # f(y) and f(y + h0 f): two right-hand sides


@pytest.mark.parametrize("name", ["single-joint", "actuated", "sensor", "ur5-mismatch"])
def test_the_period_in_c_takes_the_steps_of_the_python_loop(name, monkeypatch):
    """Without inputs of time a whole control period runs in C (sampled_plant._PERIOD_C); it is the Python step loop
    line for line, so the two give the same trajectory to the last bit and the same number of evaluations."""
    plant, model, gains, sc = _case(name)
    controller = sim.make_controller("decoupling", model, gains, Timing(1000.0, 1))
    fn = sampled_plant.plant_step_function(plant, sc)
    assert hasattr(fn._calls["step"].library, "plant_period")
    in_c = sim.simulate(plant, controller, sc, ideal=False)
    with monkeypatch.context() as m:
        m.setattr(sampled_plant, "_period_driver", lambda *a: None)
        in_python = sim.simulate(plant, controller, sc, ideal=False)
    assert in_c.nfev == in_python.nfev and in_c.message == in_python.message
    for field in ("q", "q_dot", "theta", "theta_dot", "supplied_energy"):
        np.testing.assert_array_equal(getattr(in_c, field), getattr(in_python, field))


def test_the_period_in_c_stops_where_the_python_loop_does(monkeypatch):
    """A state whose every trial step overflows (θ − q of 1e200 rad): both loops shrink the step to scipy's smallest
    and stop with the same message after the same evaluations."""
    plant, _, _, sc = _single_joint()
    fn = sampled_plant.plant_step_function(plant, sc)
    y = np.array([0.18, 0.0, 1e200, 0.0, 0.0, 0.0])
    results = []
    for driver in (sampled_plant._period_driver, lambda *a: None):
        with monkeypatch.context() as m:
            m.setattr(sampled_plant, "_period_driver", driver)
            period = fn.bind(plant, sc, 1e-10, 1e-12)
            results.append(period(0.0, 1e-3, y, np.array([1.0]), np.array([0.0]), np.array([5e-4])))
    (_, _, nfev_c, message_c), (_, _, nfev_py, message_py) = results
    assert message_c == message_py == "the step size fell below scipy's smallest (TOO_SMALL_STEP)"
    assert nfev_c == nfev_py >= 14                     # at least one step tried


def _c_and_python(plant, sc, rtol, atol, monkeypatch):
    fn = sampled_plant.plant_step_function(plant, sc)
    in_c = fn.bind(plant, sc, rtol, atol)
    with monkeypatch.context() as m:
        m.setattr(sampled_plant, "_period_driver", lambda *a: None)
        in_python = fn.bind(plant, sc, rtol, atol)
    return in_c, in_python


def _same_period(a, b):
    assert (a[2], a[3]) == (b[2], b[3]) and len(a[1]) == len(b[1])
    np.testing.assert_array_equal(a[0], b[0])
    for x, y in zip(a[1], b[1]):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("name", ["single-joint", "actuated", "planar"])
def test_the_period_in_c_equals_the_python_loop_on_long_periods_and_loose_tolerances(name, monkeypatch):
    """From review: at 1 kHz a period takes one or two steps and its last step size is discarded, so a changed
    growth cap (10) survived the run comparisons. Random states, periods up to 0.1 s, loose and tight tolerances
    and output lists (none, at t0, random, repeated) reach it."""
    plant = _case(name)[0] if name != "planar" else sim.planar_2r(task="cartesian")
    q0 = np.full(plant.n, 0.2)
    sc = sim.Scenario(sim.ConstantTarget(plant.task_position(q0)), q0, 1.0)
    n = plant.n
    rng = np.random.default_rng(5)
    for rtol, atol in ((1e-10, 1e-12), (1e-3, 1e-6)):
        in_c, in_python = _c_and_python(plant, sc, rtol, atol, monkeypatch)
        for trial in range(6):
            q, v = 0.2 + rng.normal(scale=0.3, size=n), rng.normal(scale=2.0, size=n)
            y = np.concatenate([q, v, q + rng.normal(scale=1e-2, size=n), v + rng.normal(scale=5.0, size=n),
                                [rng.normal()], rng.normal(size=n)])
            t0, T = float(rng.choice([0.0, 0.123, 7.0])), float(10 ** rng.uniform(-4, -1))
            outputs = [np.array([]), np.array([t0]), np.sort(t0 + T * rng.uniform(size=3)),
                       np.array([t0, t0 + T / 3, t0 + T / 3, np.nextafter(t0 + T, -np.inf)])][trial % 4]
            args = (t0, t0 + T, y, rng.normal(scale=20, size=n), np.abs(rng.normal(size=n)), outputs)
            _same_period(in_c(*args), in_python(*args))


@pytest.mark.parametrize("t0", [0.0, 0.7, 3e4])
def test_a_nan_state_is_rejected_down_to_scipys_smallest_step_in_both_loops(t0, monkeypatch):
    """From review: every trial step of a NaN velocity is rejected (×0.2) until the step is below 10 ulp(t); the
    number of evaluations pins that smallest step (1 ulp survived the overflow case, which tries one step)."""
    plant, _, _, sc = _single_joint()
    in_c, in_python = _c_and_python(plant, sc, 1e-10, 1e-12, monkeypatch)
    args = (t0, t0 + 1e-3, np.array([0.18, np.nan, 0.18, 0.0, 0.0, 0.0]), np.array([1.0]), np.array([0.0]),
            np.array([t0]))
    a, b = in_c(*args), in_python(*args)
    assert a[3] == "the step size fell below scipy's smallest (TOO_SMALL_STEP)" and a[1] == [] and a[2] > 100
    _same_period(a, b)


def test_the_period_in_c_reads_the_plants_numbers_once_at_bind(monkeypatch):
    """From review: the driver pointed at plant.K itself, where the Python loop copies it at bind; a K changed in
    place afterwards moved the C path only."""
    plant = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    sc = _single_joint()[3]
    in_c, in_python = _c_and_python(plant, sc, 1e-10, 1e-12, monkeypatch)
    args = (0.0, 1e-3, np.array([0.18, 0.3, 0.19, -4.0, 0.0, 0.0]), np.array([3.0]), np.array([0.0]), [])
    reference = in_python(*args)
    saved = plant.K.copy()
    try:
        plant.K[:] = 2 * saved
        _same_period(in_c(*args), reference)
    finally:
        plant.K[:] = saved
