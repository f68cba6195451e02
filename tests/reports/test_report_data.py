"""The report data's checks of a simulated run: the torque limit, the commanded torques."""

import numpy as np
import pytest

from flexcert import sim
from flexcert.reports.report_data import commanded_motor_torques, torque_limit_hits
from flexcert.sim import Timing, closed_loop
from helpers import table1_gains

MODEL = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
RISING = sim.Scenario(sim.RestToRest([0.17], [1.2], 0.5, t0=0.1), [0.17], 0.2, samples=21)   # τ_m still rising


def test_a_sampled_command_over_the_limit_that_is_never_applied_is_reported():
    """Found in review: with one sample of delay the command computed at the last sample is never applied, so the
    integrated excess misses it; the commands at the samples are evaluated for a sampled controller."""
    ctrl = sim.make_controller("decoupling", MODEL, table1_gains(), Timing(100.0, 1))
    free = sim.simulate(MODEL, ctrl, RISING, ideal=False)
    tau_m = commanded_motor_torques(ctrl, RISING, free)[:, 0]
    assert np.argmax(np.abs(tau_m)) == tau_m.size - 1
    limit = 0.5 * (abs(tau_m[-2]) + abs(tau_m[-3]))
    plant = sim.true_plant(MODEL, actuation=sim.MotorActuation(torque_limit=limit))
    res = sim.simulate(plant, ctrl, RISING, ideal=False)
    assert res.torque_limit_excess[0] == 0.0
    assert torque_limit_hits(MODEL, plant, ctrl, RISING, res) == ["q1"]


@pytest.mark.parametrize("law", sim.CONTROLLERS)
def test_the_commanded_torques_are_the_controllers_outputs(law, monkeypatch):
    """Compiled (the law's expressions) and from ``output`` (the Python law) alike, at every output sample."""
    ctrl = sim.make_controller(law, MODEL, table1_gains(), Timing(1000.0, 1))
    res = sim.simulate(MODEL, ctrl, RISING, ideal=False)
    compiled = commanded_motor_torques(ctrl, RISING, res)
    with monkeypatch.context() as m:
        m.setattr(closed_loop, "compiled_law", lambda c, s: None)
        python = commanded_motor_torques(ctrl, RISING, res)
    assert np.abs(python).max() > 10.0
    np.testing.assert_allclose(compiled, python, rtol=1e-10, atol=1e-10 * np.abs(python).max())
