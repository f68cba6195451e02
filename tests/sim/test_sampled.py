"""Sampled-data simulation (ZOH, delay) agrees with the linearized implemented loop on both sides of each limit."""

import numpy as np
import pytest

from flexcert import sim, tuning
from flexcert.sim import Timing
from helpers import table1_gains

Q_EQ = 0.1745


def _run(controller, bw, timing, duration=1.5):
    robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    gains = table1_gains(wq_hz=bw)
    linear = tuning.loop_stability(robot, gains, controller, [Q_EQ], timing)
    scenario = sim.Scenario(sim.ConstantTarget([Q_EQ]), [Q_EQ + 0.005], duration, samples=301)
    return linear, sim.simulate(robot, sim.make_controller(controller, robot, gains, timing), scenario)


@pytest.mark.heavy
@pytest.mark.parametrize("controller,bw,timing,stable", [
    ("singular-perturbation", 6.0, Timing(1000.0, 1), True),      # below its sampled limit 6.715 Hz
    ("singular-perturbation", 6.0, Timing(), False),              # above its continuous limit 4.755 Hz
    ("decoupling", 60.0, Timing(1000.0, 1), True),                # below 74.98 Hz
    ("decoupling", 90.0, Timing(1000.0, 1), False),               # above it
])
def test_nonlinear_sampled_simulation_agrees_with_the_linear_analysis(controller, bw, timing, stable):
    linear, res = _run(controller, bw, timing)
    assert linear.stable is stable
    if stable:
        assert res.success and not res.diverged and res.final_error < 1e-4
    else:
        assert res.diverged and "diverged" in res.message


def test_a_fast_sampled_loop_follows_the_continuous_one():
    _, fast = _run("decoupling", 3.5, Timing(10000.0, 0), duration=0.3)
    _, cont = _run("decoupling", 3.5, Timing(), duration=0.3)
    assert fast.success and cont.success
    np.testing.assert_allclose(fast.q, cont.q, atol=2e-5)


def test_one_sample_of_delay_holds_the_previous_command():
    """With a delay the first two intervals hold the first command: the motor starts identically."""
    _, now = _run("decoupling", 3.5, Timing(100.0, 0), duration=0.05)
    _, late = _run("decoupling", 3.5, Timing(100.0, 1), duration=0.05)
    first = now.t <= 0.02 + 1e-12
    np.testing.assert_allclose(late.theta[now.t <= 0.01 + 1e-12], now.theta[now.t <= 0.01 + 1e-12], rtol=0, atol=1e-12)
    assert np.abs(late.theta[first] - now.theta[first]).max() > 1e-9      # they part after the first sample


@pytest.mark.heavy
@pytest.mark.parametrize("bw,stable", [(60.0, True), (72.0, False)])
def test_a_stiffer_true_joint_agrees_with_the_mismatched_linearization(bw, stable):
    """The true joint 20 % stiffer than the model: the decoupling limit at 1 kHz + delay drops to 66.2 Hz."""
    model = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    plant = sim.true_plant(model, stiffness_scale=1.2)
    gains, timing = table1_gains(wq_hz=bw), Timing(1000.0, 1)
    linear = tuning.loop_stability(model, gains, "decoupling", [Q_EQ], timing, tuning.PlantError(stiffness_scale=1.2))
    assert linear.stable is stable
    scenario = sim.Scenario(sim.ConstantTarget([Q_EQ]), [Q_EQ + 0.005], 1.0, samples=201)
    res = sim.simulate(plant, sim.make_controller("decoupling", model, gains, timing), scenario)
    assert res.diverged is (not stable)
