"""The Certificate as a Python user sees it: a short repr, plain to_dict(), and its scope."""

import json

import numpy as np

from flexcert import sim, verify
from helpers import table1_gains


def test_repr_is_a_short_summary(single_joint):
    cert = verify.certify(single_joint, table1_gains())
    text = repr(cert)
    assert text == f"Certificate(certified, coverage='global', gamma={cert.gamma:.4g}, failed=[])"
    refused = verify.certify(single_joint, table1_gains(), rate_hz=60.0)
    assert repr(refused).startswith("Certificate(not certified, coverage=")
    assert "failed=['sampled_torque_loop_schur', 'lmi_solver_status']" in repr(refused) and len(repr(refused)) < 200


def test_to_dict_is_plain_json_with_the_scope(single_joint):
    d = verify.certify(single_joint, table1_gains(), rate_hz=1000.0).to_dict()
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert d["scope"]["time"].startswith("continuous time; the torque loop alone is also checked as sampled data "
                                         "at 1000 Hz")
    assert d["scope"]["configurations"].startswith("every configuration")
    assert all(isinstance(c["passed"], bool) and "finding" in c for c in d["conditions"])


def test_scope_of_a_sampled_box_says_samples_are_not_a_proof():
    robot = sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.5] * 6, "cartesian", "tool0")
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.4] * 6, [-9208.8] * 6)
    region = verify.Region([-0.3, -1.5, 1.1, -1.9, 1.2, -1.87], [0.3, -0.9, 1.7, -1.3, 1.8, -1.27], samples=200)
    cert = verify.certify(robot, gains, region)
    assert cert.coverage == "samples"
    assert cert.scope["configurations"] == f"the {cert.region['samples']} sampled configurations of the box only: " \
                                           "evidence, not a proof between samples"
