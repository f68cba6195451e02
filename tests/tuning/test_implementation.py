"""The loop as implemented (DESIGN §7): sampled data, delay and model error, linearized."""

import numpy as np
import pytest

from flexcert import sim, tuning
from flexcert.sim import InputError, Timing
from helpers import table1_gains

Q_EQ = np.array([0.1745])


@pytest.fixture
def joint():
    return sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)


def _spec(bw):
    return table1_gains(wq_hz=bw)


@pytest.mark.parametrize("controller", ["decoupling", "singular-perturbation"])
def test_perfect_continuous_loop_is_the_controllers_own_linearization(controller):
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24, 45.24], [-7209.0, -3876.0])
    q = np.array([0.2, 1.4])
    A = tuning.implemented_loop(robot, gains, controller, q)
    ref = sim.make_controller(controller, robot, gains).linearize(q)
    np.testing.assert_allclose(A, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


@pytest.mark.parametrize("controller,timing,reference", [
    ("singular-perturbation", Timing(), 4.755),
    ("singular-perturbation", Timing(1000.0, 1), 6.715),
    ("decoupling", Timing(1000.0, 1), 74.98),
])
def test_reference_bandwidth_limits(joint, controller, timing, reference):
    """Table I single joint linearized at q = 0.1745 (the issue's reference numbers, to 0.5 %)."""
    limit = tuning.bandwidth_limit(joint, _spec, controller, Q_EQ, timing)
    assert limit == pytest.approx(reference, rel=5e-3)
    # on both sides of the limit
    assert tuning.loop_stability(joint, _spec(0.98 * limit), controller, Q_EQ, timing).stable
    assert not tuning.loop_stability(joint, _spec(1.02 * limit), controller, Q_EQ, timing).stable


def test_decoupling_has_no_limit_in_continuous_time(joint):
    assert tuning.bandwidth_limit(joint, _spec, "decoupling", Q_EQ, Timing()) is None


def test_sampled_margin_is_a_spectral_radius(joint):
    s = tuning.loop_stability(joint, _spec(3.5), "decoupling", Q_EQ, Timing(1000.0, 1))
    M = tuning.implemented_loop(joint, _spec(3.5), "decoupling", Q_EQ, Timing(1000.0, 1))
    assert M.shape == (5, 5)                                    # (δq, δq̇, δτ, δτ̇) and the held command
    assert s.margin == pytest.approx(1 - np.abs(np.linalg.eigvals(M)).max(), abs=1e-15) and s.stable


def test_over_compensated_gravity_gives_a_lower_band_edge(joint):
    """A model twice as heavy as the robot over-compensates gravity: low stiffness is unstable."""
    bws = np.geomspace(0.05, 300, 120)
    perfect = tuning.stable_bands(joint, _spec, bws, "decoupling", Q_EQ, Timing(1000.0, 1))
    assert len(perfect) == 1 and perfect[0][0] == pytest.approx(0.05) and perfect[0][1] == pytest.approx(74.98, rel=5e-3)
    light = tuning.stable_bands(joint, _spec, bws, "decoupling", Q_EQ, Timing(1000.0, 1),
                                tuning.PlantError(link_mass_scale=0.5))
    assert 0.3 < light[0][0] < 0.5
    # in continuous time the decoupling loop with that error is still unstable below the edge
    assert not tuning.loop_stability(joint, _spec(0.2), "decoupling", Q_EQ, Timing(),
                                     tuning.PlantError(link_mass_scale=0.5)).stable


def test_a_stiffer_joint_than_modelled_lowers_the_limit(joint):
    limits = [tuning.bandwidth_limit(joint, _spec, "decoupling", Q_EQ, Timing(1000.0, 1),
                                     tuning.PlantError(stiffness_scale=s)) for s in (0.8, 1.0, 1.2)]
    assert limits[0] > limits[1] > limits[2] > 0


def test_plant_error_is_validated():
    with pytest.raises(InputError, match="stiffness_scale"):
        tuning.PlantError(stiffness_scale=[1.0, -0.2])
    with pytest.raises(InputError, match="link_mass_scale"):
        tuning.PlantError(link_mass_scale=float("nan"))


@pytest.mark.parametrize("kwargs,match", [
    (dict(stiffness_scale=tuning.Interval(0.8, 1.2)), None),
    (dict(stiffness_scale=[1.0, tuning.Interval(0.5, 2.0)], link_mass_scale=tuning.Interval(0.9, 1.0)), None),
    (dict(stiffness_scale=tuning.Interval(-0.1, 1.2)), "stiffness_scale: expected positive finite"),
    (dict(payload_mass=tuning.Interval(-1.0, 2.0)), "payload_mass: expected finite masses >= 0"),
    (dict(link_mass_scale=[tuning.Interval(0.9, 1.1), 1.0]), "link_mass_scale: expected one number or interval"),
    (dict(motor_inertia_scale="x"), "motor_inertia_scale: expected numbers or intervals"),
])
def test_plant_intervals_are_validated(kwargs, match):
    if match is None:
        assert not tuning.PlantError(**kwargs).is_point
    else:
        with pytest.raises(InputError, match=match):
            tuning.PlantError(**kwargs)


@pytest.mark.parametrize("lo,hi,match", [(1.2, 0.8, "interval: expected lo <= hi"),
                                         (float("nan"), 1.0, "interval: expected finite numbers"),
                                         (True, 1.0, "interval: expected finite numbers")])
def test_an_interval_is_validated(lo, hi, match):
    with pytest.raises(InputError, match=match):
        tuning.Interval(lo, hi)


def test_an_interval_of_plants_has_a_centre_vertices_a_scaling_and_no_single_plant(joint):
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.8, 1.4), payload_mass=tuning.Interval(0.0, 2.0))
    r = error.ranges(1)
    assert r["stiffness_scale"][0].tolist() == [0.8] and r["stiffness_scale"][1].tolist() == [1.4]
    assert error.centre(1).ranges(1)["stiffness_scale"][0].tolist() == [1.1] and error.centre(1).is_point
    wide = error.scaled(2.0, 1).ranges(1)                  # about the model's value 1 (and 0 kg), nested
    assert wide["stiffness_scale"][0][0] == pytest.approx(0.6) and wide["stiffness_scale"][1][0] == pytest.approx(1.8)
    assert wide["payload_mass"][1][0] == pytest.approx(4.0) and wide["payload_mass"][0][0] == 0.0
    assert error.scaled(1.0, 1).to_dict() == error.to_dict()
    assert error.to_dict()["stiffness_scale"] == {"interval": [0.8, 1.4]}
    with pytest.raises(InputError, match="plant: an interval of plants has no single true plant"):
        error.plant(joint)
    shifted = tuning.PlantError(stiffness_scale=tuning.Interval(1.1, 1.3)).scaled(0.5, 1).ranges(1)
    assert shifted["stiffness_scale"][0][0] == pytest.approx(1.1) and shifted["stiffness_scale"][1][0] == pytest.approx(1.2)
