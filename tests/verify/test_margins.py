"""Margins, not knife edges: the certified P tolerates the parameter changes it reports, and no more."""

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.verify.margins import _perturbed_A, tolerated_changes
from helpers import table1_gains, joint_space_2r


def _Q_of(A, P):
    Q = -(A.T @ P + P @ A)
    return 0.5 * (Q + Q.T)


def _n_holds(Q, S):
    n = S.shape[0]
    R = np.linalg.inv(Q)[:n, :n]
    return np.linalg.eigvalsh(Q).min() > 0 and np.linalg.eigvalsh(S - 0.5 * (R + R.T)).min() > 0


@pytest.fixture(scope="module")
def joint_cert():
    robot, gains = joint_space_2r()
    return robot, gains, verify.certify(robot, gains)


def test_reported_tolerances_hold_and_are_tight(joint_cert):
    robot, gains, cert = joint_cert
    tol = cert.margins["tolerated_relative_change"]
    S = 2 * gains.Dd
    rng = np.random.default_rng(9)
    for group in ("K", "B", "Ks", "Kt"):
        rho = tol[group]
        assert 1e-3 < rho < 0.99, group
        # inside: random and vertex changes keep Q' ≻ 0 and N ≻ 0 with the same P
        for delta in list(rng.uniform(-rho, rho, (20, 2))) + [np.array([rho, -rho]) * 0.999]:
            assert _n_holds(_Q_of(_perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, group, delta), cert.P), S)
        # just outside: some vertex fails
        assert not all(_n_holds(_Q_of(_perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, group, 1.02 * rho * np.array(v)),
                                      cert.P), S)
                       for v in ((1, 1), (1, -1), (-1, 1), (-1, -1)))


def test_a_small_stiffness_change_no_longer_breaks_the_certified_P(single_joint):
    """The red team: with the knife-edge P, raising the joint stiffness by 0.1 % made Q indefinite."""
    gains = table1_gains()
    cert = verify.certify(single_joint, gains)
    assert cert.margins["tolerated_relative_change"]["K"] > 1e-3
    A2 = _perturbed_A(single_joint.K, single_joint.B, gains.Ks, gains.Kt, "K", np.array([1e-3]))
    assert _n_holds(_Q_of(A2, cert.P), 2 * gains.Dd)


def test_the_perturbed_torque_loop_matrix_by_hand():
    K, B = np.array([100.0, 200.0]), np.array([2.0, 4.0])
    Ks, Kt = np.diag([3.0, 5.0]), np.diag([-10.0, 7.0])
    A = _perturbed_A(K, B, Ks, Kt, "B", np.array([1.0, 0.0]))          # b₁ doubled
    np.testing.assert_array_equal(A[2:, :2], -np.diag([-10.0 + 100.0 / 4.0, 7.0 + 50.0]))
    A = _perturbed_A(K, B, Ks, Kt, "Ks", np.array([0.0, -0.5]))
    np.testing.assert_array_equal(A[2:, 2:], -np.diag([3.0, 2.5]))


def test_a_knife_edge_P_tolerates_nothing():
    # the Lemma-2 infimum itself has Q only semidefinite: no change is tolerated
    robot = sim.SingleJoint(2.5, 0.0, 12000.0, 0.5)
    gains = table1_gains()
    A = sim.torque_loop_matrix(robot, gains)
    P = verify.joint_space_lyapunov_bound(A, 2 * gains.Dd)
    tol = tolerated_changes(robot.K, robot.B, gains.Ks, gains.Kt, P, _Q_of(A, P) + 1e-30 * np.eye(2), 1.0)
    assert tol["K"] == 0.0 and tol["Kt"] == 0.0


def test_jacobian_tolerance_is_reported_for_a_global_certificate(joint_cert):
    _, gains, cert = joint_cert
    dJ = cert.margins["tolerated_jacobian_change"]
    assert dJ["condition_ratio"] > 1.0 and dJ["absolute"] > 0
    W_L, W_R = verify.coverage_weights(gains.Dd, cert.Q)
    # J = I + ΔJ with ‖ΔJ‖ just below the tolerance keeps σ_min(W_L J W_R) > 1
    rng = np.random.default_rng(1)
    for _ in range(20):
        E = rng.normal(size=(2, 2))
        J = np.eye(2) + 0.999 * dJ["absolute"] * E / np.linalg.norm(E, 2)
        assert np.linalg.svd(W_L @ J @ W_R, compute_uv=False)[-1] > 1.0


def test_more_gamma_slack_buys_more_tolerance(single_joint):
    gains = table1_gains()
    tolerances, ratios = [], []
    for slack in (0.01, 0.1, 0.5):
        cert = verify.certify(single_joint, gains, gamma_slack=slack)
        assert cert.verdict == "certified"
        ratios.append(cert.margins["gamma_to_infimum"])
        tolerances.append(cert.margins["tolerated_relative_change"]["K"])
        assert ratios[-1] <= 1 + slack + 1e-12
    assert tolerances[0] < tolerances[1] < tolerances[2] and tolerances[2] > 0.05
    with pytest.raises(sim.InputError, match="gamma_slack"):
        verify.certify(single_joint, gains, gamma_slack=0.0)


def test_the_condition_ratio_of_a_global_certificate_is_the_generalized_eigenvalue(joint_cert):
    """c = λ_min of the pencil (2D_d, (Q⁻¹)_zz) for J = I, by scipy (a second method), named as holding for every
    configuration."""
    import scipy.linalg

    robot, gains, cert = joint_cert
    assert cert.coverage == "global"
    n = robot.n
    R = np.linalg.inv(cert.Q)[:n, :n]
    expected = scipy.linalg.eigh(2 * gains.Dd, 0.5 * (R + R.T), eigvals_only=True).min()
    dJ = cert.margins["tolerated_jacobian_change"]
    assert dJ["condition_ratio"] == pytest.approx(expected, rel=1e-9)
    assert dJ["ratio_from"] == "every configuration (one block)"


def test_a_samples_only_certificate_says_its_jacobian_tolerance_holds_at_the_samples_only():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), [45.24, 45.24], [-7209.0, -3876.0])
    cert = verify.certify(robot, gains, verify.Box([-0.6, 0.6], [0.9, 2.2], samples=300), max_cells=3,
                          accept_samples=True)
    assert cert.verdict == "samples-only" and cert.coverage == "samples"
    assert cert.margins["tolerated_jacobian_change"]["ratio_from"] == "at the samples only"
