"""Ball arithmetic of the implemented-loop proof: every enclosure contains what it claims, against an independent
float computation (CasADi's own evaluator, scipy's expm, numpy's eigenvalues) at random points."""

import itertools

import casadi as ca
import numpy as np
import pytest
from flint import arb, arb_mat
from scipy.linalg import expm

from flexcert import sim
from flexcert.verify import balls


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _program(fn):
    return balls.BallProgram(fn)


def test_a_ball_program_evaluates_as_casadi_does_and_encloses_a_box(rng):
    q = ca.SX.sym("q", 2)
    expr = ca.vertcat(ca.sin(q[0]) * ca.cos(q[1]) ** 2 - ca.sqrt(2 + q[0] ** 2) / (3 + q[1]), ca.atan2(q[1], 2 + q[0]),
                      ca.fabs(q[0] - q[1]), 2 * q[0], ca.exp(-q[1]) + ca.tan(q[0] / 4))
    f = ca.Function("f", [q], [expr])
    prog = _program(f)
    x = rng.uniform(-1, 1, 2)
    val = prog([arb(float(v)) for v in x])
    assert np.allclose([float(v.mid()) for v in val], np.array(f(x)).ravel(), rtol=1e-14, atol=1e-15)
    lo, hi = np.array([-0.3, 0.2]), np.array([0.1, 0.9])
    box = prog([balls.interval_ball(a, b) for a, b in zip(lo, hi)])
    for _ in range(200):
        y = np.array(f(rng.uniform(lo, hi))).ravel()
        assert all(b.contains(float(v)) for b, v in zip(box, y))


@pytest.mark.parametrize("lo,hi", [(-0.5, 1.0), (-7.0, 0.1), (-1e-300, 3.3)])
def test_squares_and_absolute_values_of_balls_around_zero_stay_nonnegative(lo, hi):
    a = balls.interval_ball(lo, hi)
    top = max(lo * lo, hi * hi)
    for f, high in ((balls._sq, top), (balls._fabs, max(-lo, hi))):
        b = f(a)
        assert b.contains(0.0) and b.contains(high)
        assert float(b.lower()) >= -1e-8 * high and float(b.upper()) <= high * (1 + 1e-8)
    assert balls._sq(arb(-2.0)).contains(4.0) and balls._fabs(arb(-2.0)).contains(2.0)
    assert balls._sq(balls.interval_ball(-3.0, -2.0)) > 0 and balls._sq(balls.interval_ball(-3.0, -2.0)).contains(9.0)


def test_an_operation_without_ball_arithmetic_is_refused():
    x = ca.SX.sym("x")
    with pytest.raises(NotImplementedError, match="OP_FLOOR"):
        _program(ca.Function("f", [x], [ca.floor(x)]))


def test_the_mean_value_form_encloses_and_is_tighter_than_the_direct_evaluation(rng):
    robot = sim.planar_2r(task="cartesian")
    from flexcert.sim.autodiff import symbolic_model

    sym = symbolic_model(robot)
    q = ca.SX.sym("q", 2)
    J = sym.task_jacobian(q)
    expr = ca.vec(ca.mtimes([J.T, ca.DM(np.diag([900.0, 900.0])), J]))      # invariant under a rotation of q1
    value = _program(ca.Function("v", [q], [expr]))
    deriv = _program(ca.Function("d", [q], [ca.jacobian(expr, q)]))
    lo, hi = np.array([0.3, 1.0]), np.array([0.35, 1.05])
    mv = balls.enclose(value, deriv, lo, hi)
    direct = value([balls.interval_ball(a, b) for a, b in zip(lo, hi)])
    f = ca.Function("f", [q], [expr])
    for _ in range(100):
        y = np.array(f(rng.uniform(lo, hi))).ravel()
        assert all(b.contains(float(v)) for b, v in zip(mv, y))
    assert max(float(b.rad()) for b in mv) < 0.7 * max(float(b.rad()) for b in direct)


def test_the_zero_order_hold_encloses_scipys_expm_at_random_points_of_the_ball(rng):
    n, m = 4, 2
    A0, B0 = rng.normal(size=(n, n)) * 200, rng.normal(size=(n, m)) * 50
    rad = 0.5
    A = np.array([[arb(float(a), rad) for a in row] for row in A0], dtype=object)
    B = np.array([[arb(float(b), rad) for b in row] for row in B0], dtype=object)
    period = arb(1) / arb(1000.0)
    Phi, Gamma = balls.zero_order_hold_enclosure(A, B, period)
    for _ in range(100):
        Ai = A0 + rng.uniform(-rad, rad, A0.shape)
        Bi = B0 + rng.uniform(-rad, rad, B0.shape)
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = Ai, Bi
        E = expm(aug * 1e-3)
        assert balls.contains(Phi, E[:n, :n]) and balls.contains(Gamma, E[:n, n:])


def test_the_fréchet_derivative_of_the_hold_matches_differences(rng):
    n, m = 3, 1
    A0, B0, dA = rng.normal(size=(n, n)) * 300, rng.normal(size=(n, m)) * 30, rng.normal(size=(n, n)) * 100
    jetA = balls.BallJet(balls.to_arb_mat(A0), [balls.to_arb_mat(dA)])
    jetB = balls.BallJet.constant(B0, 1)
    Phi, Gamma = balls.zero_order_hold_jet(jetA, jetB, arb(1) / arb(1000.0))
    eps = 1e-6
    diff = (expm((A0 + eps * dA) * 1e-3) - expm((A0 - eps * dA) * 1e-3)) / (2 * eps)
    mid = balls.midpoints(balls.from_arb_mat(Phi.derivs[0]))
    assert np.allclose(mid, diff, rtol=1e-6, atol=1e-8)
    assert balls.contains(balls.from_arb_mat(Phi.value), expm(A0 * 1e-3), 1e-14)


@pytest.mark.parametrize("shift,expected", [(0.5, True), (0.0, False), (-0.5, False)])
def test_positive_definiteness_holds_only_for_every_matrix_of_the_ball(rng, shift, expected):
    X = rng.normal(size=(6, 6))
    S = X @ X.T
    lam = np.linalg.eigvalsh(S)[0]
    # the ball around S − (λ_min − shift)I reaches down to λ_min = shift − radius·6
    base = S - (lam - shift) * np.eye(6)
    ball = np.array([[arb(float(v), 0.01) for v in row] for row in base], dtype=object)
    assert balls.certainly_positive_definite(ball)[0] is expected


def test_the_norm_bounds_hold_for_every_matrix_in_the_ball(rng):
    X = rng.normal(size=(5, 5))
    Y = arb_mat([[arb(float(v), 0.05) for v in row] for row in X])
    up = float(balls.norm_upper(Y))
    sym = arb_mat([[arb(float(v), 0.05) for v in row] for row in X + X.T])
    up_sym = float(balls.symmetric_norm_upper(sym))
    low = float(balls.gershgorin_lower(sym))
    for _ in range(200):
        E = rng.uniform(-0.05, 0.05, X.shape)
        assert np.linalg.norm(X + E, 2) <= up
        Es = 0.5 * (E + E.T)
        ev = np.linalg.eigvalsh(X + X.T + Es)
        assert np.abs(ev).max() <= up_sym and ev.min() >= low


def test_a_ball_containing_a_singular_matrix_has_no_inverse():
    singular = balls.BallJet(arb_mat([[arb(0, 1), arb(1)], [arb(1), arb(1)]]), [])
    with pytest.raises(ZeroDivisionError):
        balls.JetOps.inverse(singular)


def test_jets_differentiate_products_and_inverses(rng):
    A0, dA = rng.normal(size=(3, 3)) + 3 * np.eye(3), rng.normal(size=(3, 3))
    A = balls.BallJet(balls.to_arb_mat(A0), [balls.to_arb_mat(dA)])
    inv = balls.JetOps.inverse(A)
    prod = A @ inv @ A.T - 2.0 * A
    eps = 1e-6

    def f(t):
        At = A0 + t * dA
        return At @ np.linalg.inv(At) @ At.T - 2 * At

    diff = (f(eps) - f(-eps)) / (2 * eps)
    assert np.allclose(balls.midpoints(balls.from_arb_mat(prod.derivs[0])), diff, atol=1e-6)
    stacked = balls.JetOps.hstack([A, np.eye(3)])
    assert stacked.shape == (3, 6) and balls.midpoints(balls.from_arb_mat(stacked.derivs[0]))[:, 3:].max() == 0.0


@pytest.mark.parametrize("signs", list(itertools.product((1, -1), repeat=2)))
def test_scalar_jets_follow_the_quotient_rule(signs):
    a = balls.ScalarJet(arb(2.0 * signs[0]), [arb(1), None])
    b = balls.ScalarJet(arb(3.0 * signs[1]), [None, arb(1)])
    q = a / b
    assert q.value.contains(2.0 * signs[0] / (3.0 * signs[1]))
    assert q.derivs[0].contains(1 / (3.0 * signs[1]))
    assert q.derivs[1].contains(-2.0 * signs[0] / (3.0 * signs[1]) ** 2)


def test_a_ball_with_a_positive_definite_midpoint_but_an_indefinite_member_is_not_positive_definite():
    """The midpoint I is positive definite, but the ball holds [[1, 1.5], [1.5, 1]] (eigenvalue −0.5): the radii count."""
    assert np.linalg.eigvalsh(np.array([[1.0, 1.5], [1.5, 1.0]]))[0] < 0
    wide = np.array([[arb(1), arb(0, 1.5)], [arb(0, 1.5), arb(1)]], dtype=object)
    assert not balls.certainly_positive_definite(wide)[0]
    narrow = np.array([[arb(1), arb(0, 0.5)], [arb(0, 0.5), arb(1)]], dtype=object)     # every member ≥ 0.5 I
    assert balls.certainly_positive_definite(narrow)[0]


def test_the_norm_bound_holds_for_a_matrix_whose_two_norm_exceeds_its_row_sums():
    """[[1, 0], [1, 0]] has ‖X‖₂ = √2 but row sums 1 (and [[1, 1], [0, 0]] column sums 1)."""
    for X in (np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([[1.0, 1.0], [0.0, 0.0]])):
        assert float(balls.norm_upper(balls.to_arb_mat(X))) >= np.linalg.norm(X, 2)
