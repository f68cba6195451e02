"""certify with the loop as implemented: a local, linearized condition that can fail, labelled as such."""

import numpy as np
import pytest

from flexcert import sim, tuning, verify
from flexcert.sim import InputError
from helpers import table1_gains


@pytest.fixture
def joint():
    return sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)


def test_a_gain_set_too_fast_for_the_sampled_loop_is_not_certified(joint):
    ok = verify.certify(joint, table1_gains(wq_hz=60.0), rate_hz=1000.0, delay_samples=1)
    bad = verify.certify(joint, table1_gains(wq_hz=90.0), rate_hz=1000.0, delay_samples=1)
    assert ok.verdict == "certified" and bad.verdict == "not-certified"
    assert [c.name for c in bad.failed] == ["implemented_loop_stable"]
    imp = ok.margins["implemented_loop"]
    assert imp["configurations"] > 100 and 0 < imp["margin_min"] < 0.05
    # the worst configuration's margin is the linear analysis there
    ref = tuning.loop_stability(joint, table1_gains(wq_hz=60.0), "decoupling", imp["worst_q"], sim.Timing(1000.0, 1))
    assert imp["margin_min"] == pytest.approx(ref.margin, rel=1e-12)
    assert "not UGAS" in ok.scope["time"]
    assert any(g.startswith("Implemented loop (local, linearized)") for g in ok.guarantees)


def test_a_stiffer_true_joint_fails_where_the_model_passes(joint):
    gains = table1_gains(wq_hz=70.0)
    assert verify.certify(joint, gains, rate_hz=1000.0, delay_samples=1).verdict == "certified"
    cert = verify.certify(joint, gains, rate_hz=1000.0, delay_samples=1, plant=tuning.PlantError(stiffness_scale=1.2))
    assert cert.verdict == "not-certified" and "implemented_loop_stable" in [c.name for c in cert.failed]
    assert "stiffness × [1.2]" in cert.failed[0].finding or "stiffness × 1.2" in cert.failed[0].detail


def test_the_continuous_perfect_model_adds_no_implemented_condition(joint):
    cert = verify.certify(joint, table1_gains())
    assert "implemented_loop_stable" not in [c.name for c in cert.conditions]
    assert cert.margins["implemented_loop"] is None and cert.scope["model"].startswith("perfect model")


@pytest.mark.parametrize("kwargs,match", [(dict(delay_samples=1), "delay_samples: a delay needs a controller rate"),
                                          (dict(rate_hz=1e3, delay_samples=2), "delay_samples: expected 0 or 1"),
                                          (dict(plant={"stiffness_scale": 1.2}), "plant: expected a flexcert.tuning")])
def test_implementation_options_are_validated(joint, kwargs, match):
    with pytest.raises(InputError, match=match):
        verify.certify(joint, table1_gains(), **kwargs)


def test_the_scope_names_the_implementation_even_when_the_lmi_is_not_solved(joint):
    cert = verify.certify(joint, table1_gains(), rate_hz=60.0)       # the sampled torque loop fails first
    assert cert.verdict == "not-certified" and cert.P is None
    assert "not UGAS" in cert.scope["time"] and cert.margins["implemented_loop"]["margin_min"] < 0
    assert cert.gamma_at_rest is None and cert.margins["gamma_at_rest"] is None
