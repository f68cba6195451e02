import math

import numpy as np
import pytest
import scipy.linalg

from flexcert import sim
from flexcert import verify
from helpers import table1_gains


def by_name(conds):
    return {c.name: c for c in conds}


def test_table1_torque_loop_passes_with_negative_Kt(single_joint):
    c = by_name(verify.torque_loop_conditions(single_joint, table1_gains()))
    assert all(c[k].passed for k in ("torque_damping_Ks", "torque_stiffness_Kt_plus_KBinv", "torque_loop_hurwitz"))
    # Hurwitz margin is ξ_z ω_z exactly (poles of s² + 2ξω s + ω²)
    assert c["torque_loop_hurwitz"].value == pytest.approx(0.2 * 2 * math.pi * 18, rel=1e-12)
    assert not c["paper_Kt_positive"].passed and not c["paper_Kt_positive"].in_verdict


@pytest.mark.parametrize("Ks, Kt, failed", [
    ([45.0], [-24001.0], "torque_stiffness_Kt_plus_KBinv"),
    ([-1.0], [0.0], "torque_damping_Ks"),
])
def test_unstable_torque_loop_fails_the_right_condition(single_joint, Ks, Kt, failed):
    gains = sim.GainSet([1209.0], [76.97], Ks, Kt)
    c = by_name(verify.torque_loop_conditions(single_joint, gains))
    assert not c[failed].passed
    assert not c["torque_loop_hurwitz"].passed
    cert = verify.certify(single_joint, gains)
    assert not cert.certified and failed in [f.name for f in cert.failed]


def sampled_radius_reference(k, b, ks, kt, fs):
    """Independent: exact discretization via the matrix exponential of [[A_p, B_p], [0, 0]]."""
    T = 1.0 / fs
    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 0] = -k / b
    M[1, 2] = 1.0
    E = scipy.linalg.expm(M * T)
    Phi, Gam = E[:2, :2], E[:2, 2:]
    return np.max(np.abs(np.linalg.eigvals(Phi - Gam @ np.array([[kt, ks]]))))


@pytest.mark.parametrize("fs", [2000.0, 300.0, 60.0])
def test_sampled_torque_loop_radius(single_joint, fs):
    gains = table1_gains()
    rho = verify.discrete_torque_loop_radius(single_joint, gains, fs)
    ref = sampled_radius_reference(12000.0, 0.5, gains.Ks[0, 0], gains.Kt[0, 0], fs)
    assert rho == pytest.approx(ref, rel=1e-9)


def test_slow_controller_rate_is_refused(single_joint):
    gains = table1_gains()
    fast = by_name(verify.torque_loop_conditions(single_joint, gains, rate_hz=3000.0))
    slow = by_name(verify.torque_loop_conditions(single_joint, gains, rate_hz=60.0))
    assert fast["sampled_torque_loop_schur"].passed
    assert not slow["sampled_torque_loop_schur"].passed
    # at high rates the sampled loop approaches exp(A T): radius ≈ exp(−ξω/f_s)
    assert 1 - fast["sampled_torque_loop_schur"].value == pytest.approx(math.exp(-0.2 * 2 * math.pi * 18 / 3000), rel=1e-3)
