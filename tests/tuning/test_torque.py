"""The torque-loop tuning's edges: its warnings name the joints, bad specs name the field."""

import warnings

import numpy as np
import pytest

from flexcert import sim, tuning
from flexcert.sim import InputError


@pytest.fixture
def two_joints():
    return sim.planar_2r(task="joint", stiffness=(8000.0, 5000.0), motor_inertia=(0.5, 0.5))


def test_negative_Kt_warning_names_the_joints(two_joints):
    # joint 1: sqrt(k/b) = 126.5 rad/s = 20.1 Hz; joint 2: 100 rad/s = 15.9 Hz
    with pytest.warns(tuning.TuningWarning, match=r"K_t < 0 for joint\(s\) \[2\]"):
        tuning.torque_loop_gains(two_joints, [25.0, 10.0], 0.3)
    with pytest.warns(tuning.TuningWarning, match=r"joint\(s\) \[1, 2\]"):
        tuning.torque_loop_gains(two_joints, 5.0, 0.3)


def test_no_warning_when_Kt_is_zero_or_small_positive(two_joints):
    w_zero = np.sqrt(np.array([8000.0, 5000.0]) / 0.5) / (2 * np.pi)      # K_t = 0 exactly (to rounding)
    with warnings.catch_warnings():
        warnings.simplefilter("error", tuning.TuningWarning)
        Ks, Kt = tuning.torque_loop_gains(two_joints, w_zero * (1 + 1e-6), 0.3)   # K_t slightly positive
        assert np.all(np.diag(Kt) > 0) and np.all(np.diag(Kt) < 1.0)
    np.testing.assert_allclose(np.diag(Ks), 2 * 0.3 * 2 * np.pi * w_zero * (1 + 1e-6), rtol=1e-12)


@pytest.mark.parametrize("bandwidth,damping,match", [
    ([1.0, 2.0, 3.0], 0.3, "bandwidth_hz: expected 1 or 2 numbers, got 3"),
    (-1.0, 0.3, "bandwidth_hz: expected positive finite numbers"),
    (10.0, float("nan"), "damping_ratio: expected positive finite numbers"),
    ("fast", 0.3, "bandwidth_hz: expected 1 or 2 positive numbers, got 'fast'"),
])
def test_bad_torque_specs_name_the_field(two_joints, bandwidth, damping, match):
    with pytest.raises(InputError, match=match):
        tuning.torque_loop_gains(two_joints, bandwidth, damping)


def test_the_warning_lists_only_the_joints_with_negative_Kt(two_joints):
    # joint 1 just above its own frequency (0 < K_t < 1), joint 2 below it (K_t < 0)
    w1 = np.sqrt(8000.0 / 0.5) / (2 * np.pi) * (1 + 1e-6)
    with pytest.warns(tuning.TuningWarning, match=r"K_t < 0 for joint\(s\) \[2\]:"):
        _, Kt = tuning.torque_loop_gains(two_joints, [w1, 10.0], 0.3)
    assert 0 < Kt[0, 0] < 1 and Kt[1, 1] < 0
