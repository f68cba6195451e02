"""Torque-sensor noise and quantization in sampled-data simulation (DESIGN §7)."""

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import InputError, Timing
from helpers import table1_gains


def _run(sensor, timing=Timing(1000.0, 1)):
    model = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    plant = sim.true_plant(model, sensor=sensor)
    sc = sim.Scenario(sim.ConstantTarget([0.1745]), [0.17], 0.3, samples=301)
    return sim.simulate(plant, sim.Decoupling(model, table1_gains(), timing), sc, ideal=False)


def test_the_sensor_reader_is_seeded_and_quantizes():
    read = sim.TorqueSensor(noise=0.5, noise_rate=10.0, resolution=0.25, seed=3).reader()
    a = [read(np.array([10.0]), np.array([0.0])) for _ in range(200)]
    again = sim.TorqueSensor(noise=0.5, noise_rate=10.0, resolution=0.25, seed=3).reader()
    b = [again(np.array([10.0]), np.array([0.0])) for _ in range(200)]
    taus = np.array([x[0][0] for x in a])
    assert np.array_equal(taus, [x[0][0] for x in b])                          # reproducible
    np.testing.assert_allclose(taus / 0.25, np.round(taus / 0.25), atol=1e-12)  # quantized
    assert 0.3 < taus.std() < 0.7 and abs(taus.mean() - 10.0) < 0.15
    exact = sim.TorqueSensor().reader()
    assert exact(np.array([1.2345]), np.array([2.0])) == (pytest.approx(1.2345), pytest.approx(2.0))


def test_noise_perturbs_the_motion_and_the_loop_stays_stable():
    clean, noisy = _run(None), _run(sim.TorqueSensor(noise=0.2, noise_rate=20.0, resolution=0.05, seed=1))
    assert clean.success and noisy.success and not noisy.diverged
    assert np.abs(noisy.q - clean.q).max() > 1e-7                             # the sensor is in the loop
    assert noisy.final_error < 1e-3


def test_sensor_effects_need_a_sampled_controller():
    with pytest.raises(InputError, match="^plant.sensor: torque-sensor noise and quantization need a sampled"):
        _run(sim.TorqueSensor(noise=0.1), Timing())
    with pytest.raises(InputError, match="^noise: expected a finite number >= 0"):
        sim.TorqueSensor(noise=-1.0)
