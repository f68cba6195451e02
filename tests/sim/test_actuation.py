"""Motor torque limits and friction of the true plant (DESIGN §7)."""

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import InputError
from helpers import table1_gains


def test_the_plant_applies_the_saturated_command_minus_friction():
    act = sim.MotorActuation(torque_limit=[50.0], viscous_friction=[0.3], coulomb_friction=[2.0],
                             coulomb_smoothing=0.01)
    model = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    plant = sim.true_plant(model, actuation=act)
    y = np.array([0.1, 0.2, 0.101, 0.5])                         # q, q̇, θ, θ̇
    tau = 12000.0 * (0.101 - 0.1)
    for tau_m, applied in ((80.0, 50.0), (-80.0, -50.0), (10.0, 10.0)):
        thdd = plant.rhs(0.0, y, np.array([tau_m]), np.zeros(1))[3]
        expected = (applied - 0.3 * 0.5 - 2.0 * np.tanh(0.5 / 0.01) - tau) / 0.5
        assert thdd == pytest.approx(expected, rel=1e-13)
    # the model itself has no actuation effects
    assert model.rhs(0.0, y, np.array([80.0]), np.zeros(1))[3] == pytest.approx((80.0 - tau) / 0.5, rel=1e-13)


def _applied_motor_torque(res, B):
    return B * np.gradient(res.theta_dot[:, 0], res.t) + res.tau[:, 0]


def test_a_torque_limit_bounds_what_the_motor_applies():
    model = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    gains = table1_gains()
    sc = sim.Scenario(sim.ConstantTarget([np.deg2rad(10.0)]), [np.deg2rad(9.0)], 0.6, samples=6001)
    free = sim.simulate(model, sim.Decoupling(model, gains), sc, ideal=False)
    peak = np.abs(_applied_motor_torque(free, 0.5)).max()
    limit = 0.5 * peak
    plant = sim.true_plant(model, actuation=sim.MotorActuation(torque_limit=limit))
    held = sim.simulate(plant, sim.Decoupling(model, gains), sc, ideal=False)
    assert held.success and held.final_error < 1e-3
    assert np.abs(_applied_motor_torque(held, 0.5)).max() <= limit * 1.01
    assert np.abs(held.q - free.q).max() > 1e-6                  # the limit changed the motion


@pytest.mark.parametrize("kwargs,field", [(dict(torque_limit=0.0), "torque_limit"),
                                          (dict(viscous_friction=-1.0), "viscous_friction"),
                                          (dict(coulomb_friction=float("nan")), "coulomb_friction"),
                                          (dict(coulomb_smoothing=0.0), "coulomb_smoothing")])
def test_actuation_is_validated(kwargs, field):
    with pytest.raises(InputError, match=f"^{field}: "):
        sim.MotorActuation(**kwargs)
