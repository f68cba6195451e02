"""The compiled loop integrated by CVODES (sim/integrator.py) and the simulator's use of it."""

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from flexcert import sim
from flexcert.sim import closed_loop, integrator
from helpers import UR5_Q0, table1_gains, torque_gains

STEP = sim.ConstantTarget([np.deg2rad(10.0)])


def _linear_ode(A):
    t, y = ca.SX.sym("t"), ca.SX.sym("y", A.shape[0])
    return ca.Function("linear", [t, y], [ca.mtimes(ca.DM(A), y)])


def test_a_stiff_linear_system_matches_its_exponential():
    """ẏ = A y with eigenvalues −1e4 (stiff), −1 and −0.5 ± 20i: CVODES' states at the output times are
    exp(A t) y0 to the tolerance, in far fewer right-hand sides than an explicit method's 1e4 per second."""
    A = np.zeros((4, 4))
    A[0, 0], A[1, 1] = -1e4, -1.0
    A[2:, 2:] = [[-0.5, 20.0], [-20.0, -0.5]]
    A[1, 0] = 50.0                                                  # coupled: the fast mode drives a slow one
    y0 = np.array([1.0, -2.0, 0.5, 0.3])
    times = np.linspace(0.0, 2.0, 41)
    grid = integrator.grid_integration(_linear_ode(A), y0, times, rtol=1e-10, atol=1e-12)
    assert grid.success and grid.message == ""
    exact = np.array([scipy.linalg.expm(A * t) @ y0 for t in times])
    np.testing.assert_allclose(grid.y, exact, rtol=0, atol=2e-8)
    assert grid.y[0].tolist() == y0.tolist()
    assert 0 < grid.stats["nsteps"] < 3000 and grid.nfev >= grid.stats["nfevals"]


def test_a_solution_that_blows_up_is_a_failure_not_an_exception():
    """ẏ = y², y(0) = 1 leaves every bound at t = 1: CVODES fails, the rows from there are NaN."""
    t, y = ca.SX.sym("t"), ca.SX.sym("y")
    grid = integrator.grid_integration(ca.Function("blow", [t, y], [y ** 2]), np.array([1.0]),
                                       np.linspace(0.0, 2.0, 5), rtol=1e-8, atol=1e-10)
    assert not grid.success and grid.message.startswith("CVODES failed")
    assert np.isnan(grid.y[-1]).all() and grid.y[0, 0] == 1.0


@pytest.mark.parametrize("times", [[0.0], [0.0, 0.5, 0.5], [1.0, 0.0]])
def test_output_times_must_increase(times):
    with pytest.raises(ValueError, match="times: expected at least two increasing output times"):
        integrator.grid_integration(_linear_ode(-np.eye(1)), np.ones(1), np.array(times), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("trajectory", [
    sim.ConstantTarget([0.3, -0.2, 0.1]),
    sim.RestToRest([0.1, 0.2, -0.3], [0.4, -0.1, 0.2], 0.6, t0=0.05),
    sim.Sinusoid([0.1, 0.0, 0.2], [0.05, 0.02, 0.1], [1.5, 0.5, 3.0], phase=[0.0, 0.3, 1.0]),
])
def test_each_trajectory_expression_is_its_jet(trajectory):
    """The CasADi twin of a trajectory gives ``jet(t).ravel()``, before the start, inside and after the end; its
    ``jets`` batch gives ``jet`` exactly."""
    t = ca.SX.sym("t")
    fn = ca.Function("x_d", [t], [trajectory.expression(ca, t)])
    times = np.linspace(-0.1, 0.9, 201)
    for tt in times:
        ref = trajectory.jet(tt).ravel()
        np.testing.assert_allclose(np.asarray(fn(tt)).ravel(), ref, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(ref).max()))
    # and its batch, the post-processing's: the same numbers as one jet a time
    assert np.array_equal(trajectory.jets(times), np.array([trajectory.jet(tt) for tt in times]))


@pytest.fixture
def ur5_example(ur5_cartesian):
    gains = sim.GainSet([1500.0] * 3 + [60.0] * 3, [90.0] * 3 + [3.0] * 3, *torque_gains(ur5_cartesian))
    x0 = ur5_cartesian.task_position(UR5_Q0)
    sc = sim.Scenario(sim.RestToRest(x0, x0 + np.array([0.05, -0.04, 0.03, 0.1, -0.05, 0.08]), 0.2, t0=0.02),
                      UR5_Q0, 0.3, samples=61)
    return ur5_cartesian, gains, sc


def test_the_ur5_loop_by_cvodes_is_the_lsoda_trajectory(ur5_example):
    """The default integration (CVODES on the compiled loop) and solve_ivp's LSODA give the same states and
    signals to what the tolerances allow; the τ_d, τ̇_d the loop gives equal the backend's batches."""
    plant, gains, sc = ur5_example
    controller = sim.Decoupling(plant, gains)
    fast = sim.simulate(plant, controller, sc)
    ref = sim.simulate(plant, controller, sc, method="LSODA")
    assert fast.integrator == "CVODES BDF" and ref.integrator == "solve_ivp LSODA"
    assert fast.success and ref.success and fast.summary()["integrator"] == "CVODES BDF"
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=5e-9)
    np.testing.assert_allclose(fast.tau, ref.tau, rtol=0, atol=5e-6)
    np.testing.assert_allclose(fast.tau_d_dot, ref.tau_d_dot, rtol=0, atol=1e-6 * np.abs(ref.tau_d_dot).max())
    np.testing.assert_allclose(fast.x_ideal, ref.x_ideal, rtol=0, atol=5e-9)
    for res in (fast, ref):             # z(0) = 0 and the exact cascade (13): z stays at the integration error
        assert np.abs(res.z).max() < 1e-8 * np.abs(res.tau_d).max()
    assert fast.nfev > 0


def test_the_loop_gives_the_model_torques_of_the_backend(ur5_example):
    """``grid_odes``' third function: τ_d and τ̇_d at states, as the Python batches compute them."""
    plant, gains, sc = ur5_example
    controller = sim.Decoupling(plant, gains)
    res = sim.simulate(plant, controller, sc, method="LSODA", ideal=False)
    fn = closed_loop.closed_loop_function(plant, controller, sc)
    Y = np.hstack([res.q, res.q_dot, res.theta, res.theta_dot])
    tau_d, tau_d_dot = fn.grid_odes(plant, controller, sc)[2](res.t, Y)
    scale = np.abs(res.tau_d).max()
    np.testing.assert_allclose(tau_d, res.tau_d, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(tau_d_dot, res.tau_d_dot, rtol=0, atol=1e-10 * np.abs(res.tau_d_dot).max())


def test_a_law_without_jets_has_no_model_torques_from_the_loop(ur5_example, single_joint):
    """The SP law's loop does not compute τ̇_d: the post-processing's batch gives it, as on the reference path."""
    plant, gains, sc = ur5_example
    controller = sim.SingularPerturbation(plant, gains)
    assert closed_loop.closed_loop_function(plant, controller, sc).grid_odes(plant, controller, sc)[2] is None
    gains = table1_gains()
    controller = sim.SingularPerturbation(single_joint, gains)
    sc = sim.Scenario(STEP, [np.deg2rad(9.0)], 1.0, samples=201)
    res = sim.simulate(single_joint, controller, sc)
    ref = sim.simulate(single_joint, controller, sc, method="LSODA")
    assert res.integrator == "CVODES BDF" and res.success
    np.testing.assert_allclose(res.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.tau_d_dot, ref.tau_d_dot, rtol=0, atol=1e-6 * np.abs(ref.tau_d_dot).max())


def test_a_divergence_is_located_by_solve_ivp(single_joint):
    """The SP law diverges at 6 Hz: an output sample of the CVODES run is outside the bounds, so solve_ivp with
    its terminal event runs again and reports the same divergence as LSODA alone."""
    sc = sim.Scenario(STEP, [np.deg2rad(9.0)], 2.0, samples=401)
    controller = sim.SingularPerturbation(single_joint, table1_gains(wq_hz=6.0))
    res = sim.simulate(single_joint, controller, sc)
    ref = sim.simulate(single_joint, controller, sc, method="LSODA")
    assert res.diverged and res.status == 1
    assert res.integrator == "solve_ivp LSODA (after CVODES: a divergence bound crossed)"
    assert res.message == ref.message and res.t[-1] == ref.t[-1]


def test_a_bound_crossed_at_one_output_sample_is_located(ur5_example):
    """A speed limit at half the motion's peak joint speed: the CVODES run crosses it, so the reference path runs
    again and stops where LSODA alone stops."""
    plant, gains, sc = ur5_example
    controller = sim.Decoupling(plant, gains)
    free = sim.simulate(plant, controller, sc, ideal=False)
    assert free.integrator == "CVODES BDF"
    limit = 0.5 * float(np.max(np.abs(free.q_dot)))
    res = sim.simulate(plant, controller, sc, ideal=False, speed_limit=limit)
    ref = sim.simulate(plant, controller, sc, ideal=False, speed_limit=limit, method="LSODA")
    assert res.diverged and res.integrator.startswith("solve_ivp LSODA (after CVODES: ")
    assert res.message == ref.message and f"|q_dot| < {limit:.3g} rad/s" in res.message
    assert 0.02 < res.t[-1] < 0.2


def test_a_diverging_loop_fails_cvodes_quietly(ur5_example, capfd):
    """The SP law diverges on the UR5 at these gains: CVODES runs out of steps, says nothing on stderr, and the
    reference path reports the divergence."""
    plant, gains, sc = ur5_example
    res = sim.simulate(plant, sim.SingularPerturbation(plant, gains), sc, ideal=False)
    assert res.diverged and res.integrator.startswith("solve_ivp LSODA (after CVODES: ")
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""


def test_where_the_grid_does_not_apply_solve_ivp_says_why(single_joint):
    gains = table1_gains()
    pushed = sim.Scenario(STEP, [np.deg2rad(9.0)], 0.2, force=sim.ConstantForce([2.0]), samples=21)
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), pushed)
    assert res.success and res.integrator == "solve_ivp LSODA (the external force ConstantForce is given in Python)"

    class Plain:                                    # a user's trajectory without an expression
        constant, rate = True, 0.0

        def jet(self, t):
            return STEP.jet(t)

    res = sim.simulate(single_joint, sim.Decoupling(single_joint, gains),
                       sim.Scenario(Plain(), [np.deg2rad(9.0)], 0.2, samples=21))
    assert res.success and res.integrator == "solve_ivp LSODA (the trajectory Plain has no expression)"
    named = sim.simulate(single_joint, sim.Decoupling(single_joint, gains),
                         sim.Scenario(STEP, [np.deg2rad(9.0)], 0.2, samples=21), method="Radau")
    assert named.integrator == "solve_ivp Radau"


def test_a_crossing_between_output_samples_is_not_lost_when_the_target_comes_back():
    """Three output samples over 2 s and a sinusoidal target: the error leaves a tight bound at once and the frozen
    state is inside it again at every output sample; the latch still sends the run to solve_ivp, which stops
    where LSODA alone stops (a review's case)."""
    one = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    sc = sim.Scenario(sim.Sinusoid([0.2], [0.3], 2.0), [0.2], 2.0, samples=3)
    gains = table1_gains()
    res = sim.simulate(one, sim.Decoupling(one, gains), sc, divergence_limit=0.0635, ideal=False)
    ref = sim.simulate(one, sim.Decoupling(one, gains), sc, divergence_limit=0.0635, ideal=False, method="LSODA")
    assert ref.diverged and ref.t[-1] < 0.1
    assert res.diverged and res.integrator == "solve_ivp LSODA (after CVODES: a divergence bound crossed)"
    assert res.message == ref.message and res.t[-1] == ref.t[-1]


def test_the_loop_still_runs_when_its_cache_directory_changes_or_is_emptied(single_joint, tmp_path, monkeypatch):
    """CasADi loads the library the loop was loaded from, not the current cache directory's; where that file is
    gone, solve_ivp runs and says why (a review's case: both raised)."""
    gains = table1_gains()
    sc = sim.Scenario(sim.RestToRest([0.1], [0.4], 0.3), [0.1], 0.5, samples=11)
    controller = sim.Decoupling(single_joint, gains)
    assert sim.simulate(single_joint, controller, sc).integrator == "CVODES BDF"
    with sim.configured(cache=str(tmp_path / "elsewhere")):          # the loop stays loaded from where it was
        assert sim.simulate(single_joint, controller, sc).integrator == "CVODES BDF"
        assert sim.simulate(single_joint, controller, sc, method="LSODA").success
    loop = closed_loop.closed_loop_function(single_joint, controller, sc)._calls["loop"]
    monkeypatch.setattr(loop, "file", str(tmp_path / "emptied" / "closed_loop.so"))   # its file removed
    res = sim.simulate(single_joint, controller, sc)
    assert res.success and res.integrator == "solve_ivp LSODA (CasADi cannot load the compiled loop's library)"


def test_a_trajectory_that_overrides_jet_does_not_inherit_its_parents_twins(single_joint):
    """A subclass of a built-in trajectory that changes ``jet`` alone: its parent's expression and batch are of
    another trajectory, so solve_ivp and the per-sample jets run, and the result is the subclass's (a review's
    case: the target was the parent's)."""

    class Raised(sim.ConstantTarget):
        def jet(self, t):
            out = super().jet(t)
            out[0] += 0.2
            return out

    target = Raised([0.1])
    assert sim.own_twin(target, "expression") is None and sim.own_twin(target, "jets") is None
    assert sim.own_twin(sim.ConstantTarget([0.1]), "jets") is not None
    sc = sim.Scenario(target, [0.25], 1.0, samples=51)
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains()), sc)
    assert res.integrator == "solve_ivp LSODA (the trajectory Raised has no expression)"
    np.testing.assert_allclose(res.x_d[:, 0], 0.3, rtol=0, atol=1e-15)
    assert abs(res.q[-1, 0] - 0.3) < 1e-6 and res.final_error < 1e-6


def test_without_cvodes_solve_ivp_runs_and_says_why(single_joint, monkeypatch):
    monkeypatch.setattr(ca, "has_integrator", lambda name: False)
    sc = sim.Scenario(STEP, [np.deg2rad(9.0)], 0.2, samples=21)
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains()), sc)
    assert res.success and res.integrator == "solve_ivp LSODA (this CasADi has no CVODES)"


def test_a_speed_crossing_between_output_samples_is_located():
    """A cosine target whose joint speed is zero at each of the three output samples and peaks between them: a
    speed limit at half the peak is crossed only between samples, so only CVODES' latch sees it; solve_ivp then
    stops where LSODA alone stops."""
    one = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    target = sim.Sinusoid([0.2], [0.3], 2.0, phase=np.pi / 2)
    sc = sim.Scenario(target, [0.5], 2.0, samples=3)
    gains = table1_gains()
    free = sim.simulate(one, sim.Decoupling(one, gains), sc, ideal=False, method="LSODA")
    assert free.success and np.max(np.abs(free.q_dot)) < 0.1            # at the samples the arm is (nearly) at rest
    limit = 0.5 * 0.3 * 2 * np.pi * 2.0                                  # half the target's peak speed
    res = sim.simulate(one, sim.Decoupling(one, gains), sc, ideal=False, speed_limit=limit)
    ref = sim.simulate(one, sim.Decoupling(one, gains), sc, ideal=False, speed_limit=limit, method="LSODA")
    assert ref.diverged and res.diverged and res.message == ref.message
    assert res.integrator == "solve_ivp LSODA (after CVODES: a divergence bound crossed)"


def test_a_torque_error_crossing_between_output_samples_is_located(single_joint):
    """ż(0) ≠ 0 from a motor speed, z(0) = 0, and the run ends half a period of the torque loop (13) later, where z is
    0 again: both output samples have z ≈ 0 and the peak between them crosses a torque-error limit at half of it,
    which only CVODES' latch sees; solve_ivp then stops where LSODA alone stops."""
    gains = table1_gains()
    period = 2 * np.pi / abs(np.linalg.eigvals(sim.torque_loop_matrix(single_joint, gains))[0].imag)
    q0 = np.deg2rad(10.0)
    sc = sim.Scenario(sim.ConstantTarget([q0]), [q0], period / 2, theta_dot0=[0.05], samples=2)
    dense = sim.Scenario(sim.ConstantTarget([q0]), [q0], period / 2, theta_dot0=[0.05], samples=401)
    peak = np.abs(sim.simulate(single_joint, sim.Decoupling(single_joint, gains), dense, ideal=False).z).max()
    ends = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), sc, ideal=False, method="LSODA")
    assert np.abs(ends.z).max() < 1e-6 * peak and peak > 1.0
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), sc, ideal=False, torque_error_limit=peak / 2)
    ref = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), sc, ideal=False, torque_error_limit=peak / 2,
                       method="LSODA")
    assert ref.diverged and res.diverged and res.message == ref.message
    assert res.integrator == "solve_ivp LSODA (after CVODES: a divergence bound crossed)"
