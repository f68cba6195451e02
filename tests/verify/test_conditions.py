"""Conditions as printed: the JSON carries exactly the numbers the verdict used."""

import numpy as np
import pytest

from flexcert import sim, verify
from helpers import table1_gains


@pytest.mark.parametrize("value,threshold,sense,passed", [(2.0, 1.0, ">", True), (1.0, 1.0, ">", False),
                                                          (1.0, 1.0, ">=", True), (0.5, 1.0, ">=", False)])
def test_condition_to_dict_is_the_condition(value, threshold, sense, passed):
    c = verify.Condition("x", value, threshold, "detail", sense, violation="why")
    d = c.to_dict()
    assert c.passed is passed and d["passed"] is passed
    assert d["margin"] == c.margin == pytest.approx(value - threshold)
    assert d["finding"] == c.finding and d["value"] == value and d["threshold"] == threshold
    assert d["finding"] == ("detail" if passed else "why")


@pytest.mark.parametrize("case", ["lemma-2", "sdp"])
def test_the_certificate_Q_is_the_lyapunov_residual_of_its_P(case):
    if case == "lemma-2":
        robot, gains, region = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), table1_gains(), None
    else:
        robot = sim.planar_2r(task="cartesian")
        gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24, 45.24], [-7209.0, -3876.0])
        region = verify.Box([-0.6, 0.6], [0.9, 2.2], samples=100)
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "certified"
    A = cert.A
    Q = -(A.T @ cert.P + cert.P @ A)
    np.testing.assert_allclose(cert.Q, 0.5 * (Q + Q.T), rtol=0, atol=1e-12 * np.linalg.norm(Q))
    np.testing.assert_allclose(cert.to_dict()["matrices"]["Q"], cert.Q, rtol=0, atol=0)
    assert cert.lmi.iterations >= 1
