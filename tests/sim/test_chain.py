"""The Taylor models behind box coverage: exact derivatives at the centre, valid and tight third-order
remainders, the chart bound, the Taylor-model arithmetic itself, the reach."""

import numpy as np
import pytest

from flexcert import sim

UR5_LO = np.array([-0.3, -1.5, 1.1, -1.9, 1.2, -1.87])
UR5_HI = np.array([0.3, -0.9, 1.7, -1.3, 1.8, -1.27])


def _ur5(task):
    return sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.1] * 6, task=task, tip="tool0")


ROBOTS = {
    "planar-2r position": lambda: sim.planar_2r(task="cartesian"),
    "planar-3r pose": lambda: sim.planar_3r(task="cartesian"),
    "ur5 zyx": lambda: _ur5("cartesian"),
    "panda extended": lambda: sim.UrdfRobot("builtin:panda", [1e4] * 7, [0.1] * 7, task="cartesian", tip="panda_link8",
                                            extra_joint=3),
}
PANDA_C = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.78])


def _centres(name, rng, N):
    if name.startswith("ur5"):
        return rng.uniform(UR5_LO, UR5_HI, (N, 6))
    if name.startswith("panda"):
        return rng.uniform(PANDA_C - 0.3, PANDA_C + 0.3, (N, 7))
    return rng.uniform(-np.pi, np.pi, (N, ROBOTS[name]().n))



@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_centre_derivatives_match_central_differences(name):
    robot = ROBOTS[name]()
    rng = np.random.default_rng(3)
    c = _centres(name, rng, 4)
    cb = robot.jacobian_cell_bounds(c, np.full(c.shape, 0.01))
    eps = 1e-5
    for b in range(c.shape[0]):
        np.testing.assert_allclose(cb.J[b], robot.task_jacobian(c[b]), atol=1e-14)
        for i in range(robot.n):
            e = np.zeros(robot.n)
            e[i] = eps
            fd = (robot.task_jacobian(c[b] + e) - robot.task_jacobian(c[b] - e)) / (2 * eps)
            np.testing.assert_allclose(cb.dJ[b, i], fd, atol=2e-9)
            hi = robot.jacobian_cell_bounds((c[b] + e)[None], np.zeros((1, robot.n))).dJ[0]
            lo = robot.jacobian_cell_bounds((c[b] - e)[None], np.zeros((1, robot.n))).dJ[0]
            np.testing.assert_allclose(cb.d2J[b, i], (hi - lo) / (2 * eps), atol=5e-9)
        np.testing.assert_allclose(cb.d2J[b], np.swapaxes(cb.d2J[b], 0, 1), atol=1e-13)    # ∂_i∂_j = ∂_j∂_i


def _taylor_errors(robot, cb, centres, h, rng, draws):
    """(cell, J(q) − J(c) − Σδ_k∂_kJ(c) − ½Σδ_iδ_j∂_i∂_jJ(c)) at ``draws`` points q = c + δ of each cell, corners and
    inner points in turn."""
    for b in range(centres.shape[0]):
        for t in range(draws):
            scale = 1.0 if t % 2 == 0 else rng.uniform(0.0, 1.0, robot.n)          # corners and inner points
            d = rng.choice([-1.0, 1.0], robot.n) * h[b] * scale
            taylor = cb.J[b] + np.einsum("i,imn->mn", d, cb.dJ[b]) + 0.5 * np.einsum("i,j,ijmn->mn", d, d, cb.d2J[b])
            yield b, robot.task_jacobian(centres[b] + d) - taylor


def _remainder_ratios(robot, centres, h, rng, draws=30):
    """Per row block, max over points of the cells (corners and inside) of
    ‖J(q) − J(c) − Σδ_k∂_kJ(c) − ½Σδ_iδ_j∂_i∂_jJ(c)‖₂ / (the block's remainder bound)."""
    cb = robot.jacobian_cell_bounds(centres, h)
    worst = np.zeros(len(cb.blocks))
    for b, err in _taylor_errors(robot, cb, centres, h, rng, draws):
        for k, (rows, rem) in enumerate(cb.blocks):
            e = np.linalg.norm(err[rows], 2)
            if rem[b] == 0.0:                                 # a constant block (the planar angle row, q_k)
                assert e < 1e-12
                continue
            worst[k] = max(worst[k], e / rem[b])
    return worst, cb


@pytest.mark.parametrize("name,half", [("planar-2r position", 0.3), ("planar-3r pose", 0.2), ("ur5 zyx", 0.08),
                                       ("ur5 zyx", 0.02), ("panda extended", 0.04)])
def test_third_order_remainder_holds_and_is_not_loose(name, half):
    robot = ROBOTS[name]()
    rng = np.random.default_rng(7)
    centres = _centres(name, rng, 20)
    worst, cb = _remainder_ratios(robot, centres, np.full(centres.shape, half), rng)
    assert np.all(worst <= 1.0)                                                # a bound
    # and not a loose one: the Euler block's floors (0.2 and more) fail the degree-two Euler rows, which attain
    # 0.13 (ur5 at 0.08), 0.17 (ur5 at 0.02) and 0.09 (panda)
    floor = {("planar-2r position", 0.3): [0.8], ("planar-3r pose", 0.2): [0.6], ("ur5 zyx", 0.08): [0.3, 0.2],
             ("ur5 zyx", 0.02): [0.3, 0.4], ("panda extended", 0.04): [0.2, 0.2]}[name, half]
    assert np.all(worst[:len(floor)] >= floor)


def test_remainder_shrinks_like_the_cube_of_the_cell():
    robot = ROBOTS["ur5 zyx"]()
    c = np.array([[0.1, -1.2, 1.4, -1.6, 1.5, -1.57]])
    rem = [np.array([r[0] for _, r in robot.jacobian_cell_bounds(c, np.full((1, 6), half)).blocks])
           for half in (0.04, 0.02)]
    ratio = rem[0] / rem[1]                  # 2³ = 8 for the position block; the Euler block's cubic part (8) plus
    assert 7.9 < ratio[0] < 10.0             # its remainder of degree four (16): between them, and a bound of
    assert 8.5 < ratio[1] < 16.0             # degree two (4) fails


def test_chart_lower_bound_holds_over_the_cell():
    robot = ROBOTS["ur5 zyx"]()
    rng = np.random.default_rng(9)
    c = rng.uniform(UR5_LO, UR5_HI, (10, 6))
    h = np.full((10, 6), 0.1)
    cb = robot.jacobian_cell_bounds(c, h)
    beta_c = robot.kinematics_batch(c)[0][:, 4]
    np.testing.assert_allclose(cb.chart_center, np.cos(beta_c), atol=1e-13)
    for b in range(10):
        qs = c[b] + h[b] * rng.choice([-1.0, 1.0], (64, 6)) * rng.uniform(0.0, 1.0, (64, 6))
        cos_beta = np.cos(robot.kinematics_batch(qs)[0][:, 4])
        assert cos_beta.min() >= cb.chart_lower[b] > 0.0
    # a cell reaching over cos β = 0 has no Euler bound: infinite remainder, no positive chart bound
    far = robot.jacobian_cell_bounds(c[:1], np.full((1, 6), 2.0))
    assert far.chart_lower[0] == 0.0 and far.blocks[1][1][0] == np.inf


def test_taylor_model_arithmetic_on_known_functions():
    """sin, products, composition with 1/u: the polynomial is the Taylor polynomial and the remainder holds."""
    from flexcert.sim.chain import _TaylorModel

    rng = np.random.default_rng(4)
    N, n = 50, 2
    c, h = rng.uniform(-1, 1, (N, n)), rng.uniform(0.0, 0.3, (N, n))
    one = _TaylorModel.constant(np.ones((N,)), h)
    s0 = one.times_univariate(0, 1.0, 0.0, h[:, 0] ** 3 / 6)               # sin δ_0 ≈ δ_0
    c1 = one.times_univariate(1, 0.0, 0.5, h[:, 1] ** 4 / 24)              # 1 − cos δ_1 ≈ δ_1²/2
    prod = (s0 + one) * (one - c1)                                          # (1 + sin δ_0) cos δ_1
    u = (prod * prod).shift(np.full(N, 2.0))                                # 2 + (1 + sin δ_0)² cos² δ_1
    inv = u.compose((1 / u.c0, -1 / u.c0 ** 2, 2 / u.c0 ** 3), lambda lo, hi: 6 / lo ** 4)
    f = lambda d: 1.0 / (2.0 + ((1 + np.sin(d[..., 0])) * np.cos(d[..., 1])) ** 2)
    for tm, g in ((prod, lambda d: (1 + np.sin(d[..., 0])) * np.cos(d[..., 1])), (inv, f)):
        for _ in range(40):
            d = h * rng.uniform(-1, 1, (N, n))
            poly = tm.c0 + np.einsum("Ni,Ni->N", tm.c1, d) + np.einsum("Ni,Nij,Nj->N", d, tm.c2, d)
            assert np.all(np.abs(g(d) - poly) <= tm.rem * (1 + 1e-12) + 1e-15)
    # by hand: 1/(3 + 2δ_0 + δ_0² − δ_1² + …) = 1/3 − (2/9)δ_0 + (1/27)δ_0² + (1/9)δ_1² + (degree ≥ 3)
    np.testing.assert_allclose(inv.c0, 1 / 3, rtol=1e-14)
    np.testing.assert_allclose(inv.c1, np.broadcast_to([-2 / 9, 0.0], (N, 2)), atol=1e-15)
    np.testing.assert_allclose(inv.c2, np.broadcast_to([[1 / 27, 0.0], [0.0, 1 / 9]], (N, 2, 2)), atol=1e-15)


def test_ur5_reach_bounds_the_distance_from_each_axis_to_the_flange():
    robot = _ur5("cartesian")
    chain = robot.dynamics.serial_chain()
    model, data = robot.dynamics.model, robot.dynamics.data
    import pinocchio as pin

    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        p = data.oMf[robot.dynamics.frame].translation
        dist = [np.linalg.norm(p - data.oMi[j].translation) for j in range(1, 7)]
        assert np.all(np.array(dist) <= chain.reach)
    assert not chain.parallel_axes and chain.reach[0] == pytest.approx(1.2396, abs=1e-3)


def test_a_chain_the_bounds_do_not_cover_has_no_serial_chain():
    # a tip frame on an intermediate joint is not the chain's end: no bound is claimed
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(sim.builtin_urdf("ur5")))
    fid = model.getFrameId("forearm_link")
    assert sim.PinocchioDynamics(model, fid).serial_chain() is None
    assert sim.PinocchioDynamics(model, None).serial_chain() is None


def test_taylor_model_products_and_rotations_cover_large_cells():
    """On cells too large for the truncated terms to be small (h = 1), every remainder term is needed:
    a product of two pure remainders, a rotation by up to 1 rad, and 1/u composed over a wide range."""
    from flexcert.sim.chain import _TaylorModel

    h = np.ones((1, 1))
    pure = _TaylorModel(np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1, 1)), np.array([0.5]), h)
    assert (pure * pure).rem[0] >= 0.25                                       # |r_a r_b| ≤ rem_a rem_b
    axis = np.array([[0.0, 0.0, 1.0]])
    v = _TaylorModel.constant(np.array([[1.0, 0.0, 0.3]]), h).rotate(0, axis)
    u = _TaylorModel.constant(np.full(1, 2.0), h) + _TaylorModel(np.zeros(1), np.ones((1, 1)), np.zeros((1, 1, 1)),
                                                                  np.zeros(1), h)                   # u = 2 + δ
    inv = u.compose((np.full(1, 0.5), np.full(1, -0.25), np.full(1, 0.25)), lambda lo, hi: 6.0 / lo ** 4)
    for d in np.linspace(-1.0, 1.0, 21):
        exact = np.array([np.cos(d), np.sin(d), 0.3])
        poly = v.c0[0] + v.c1[0, 0] * d + v.c2[0, 0, 0] * d * d
        assert np.all(np.abs(exact - poly) <= v.rem[0] + 1e-15)
        assert abs(1.0 / (2.0 + d) - (inv.c0[0] + inv.c1[0, 0] * d + inv.c2[0, 0, 0] * d * d)) <= inv.rem[0] + 1e-15


def test_a_block_remainder_that_is_not_a_number_is_infinite():
    from flexcert.sim.chain import _block_remainder

    rem = np.array([[[1e-3, np.nan]], [[3e-4, 4e-4]]])
    out = _block_remainder(rem)
    assert out[0] == np.inf and out[1] == pytest.approx(5e-4)


# --- the bound code against independent computations (issue: unsound one-line edits must fail a test) ---------

def _tm_value(tm, b, delta):
    """c0 + c1·δ + δᵀc2δ of cell b at the offset δ (a second evaluation, by loops)."""
    n = delta.size
    v = tm.c0[b].copy()
    for i in range(n):
        v = v + tm.c1[b, i] * delta[i]
        for j in range(n):
            v = v + tm.c2[b, i, j] * delta[i] * delta[j]
    return v


def test_the_taylor_model_product_remainder_is_attained_with_every_term():
    from flexcert.sim.chain import _TaylorModel

    rng = np.random.default_rng(3)
    N, n = 4, 3
    h = rng.uniform(0.05, 0.3, (N, n))

    def model():
        c2 = rng.uniform(0, 1, (N, n, n))
        return _TaylorModel(rng.uniform(0.5, 2, N), rng.uniform(0, 1, (N, n)), 0.5 * (c2 + c2.transpose(0, 2, 1)),
                            rng.uniform(0.01, 0.2, N), h)

    a, b = model(), model()
    prod = a * b
    for cell in range(N):
        # every coefficient positive, δ = +h and both remainders at +rem: the product's error is the bound
        fa = _tm_value(a, cell, h[cell]) + a.rem[cell]
        fb = _tm_value(b, cell, h[cell]) + b.rem[cell]
        error = fa * fb - _tm_value(prod, cell, h[cell])
        assert error == pytest.approx(prod.rem[cell], rel=1e-12)
        for _ in range(200):                                    # and the bound holds everywhere in the cell
            d = rng.uniform(-1, 1, n) * h[cell]
            ra, rb = rng.uniform(-1, 1, 2) * (a.rem[cell], b.rem[cell])
            err = (_tm_value(a, cell, d) + ra) * (_tm_value(b, cell, d) + rb) - _tm_value(prod, cell, d)
            assert abs(err) <= prod.rem[cell] * (1 + 1e-12)


def test_the_deviation_bound_is_the_stated_triangle_sum_and_holds():
    from flexcert.sim.chain import taylor_deviation_bound

    rng = np.random.default_rng(4)
    N, n, m = 3, 3, 2
    dJ = rng.normal(size=(N, n, m, n))
    d2J = rng.normal(size=(N, n, n, m, n))
    d2J = 0.5 * (d2J + d2J.transpose(0, 2, 1, 3, 4))
    rem = rng.uniform(0, 0.1, N)
    h = rng.uniform(0.01, 0.2, (N, n))
    got = taylor_deviation_bound(dJ, d2J, rem, h)
    for c in range(N):                       # the docstring's formula, by loops: spectral norms, Frobenius for ∂²
        lin = sum(h[c, k] * np.linalg.svd(dJ[c, k], compute_uv=False)[0] for k in range(n))
        quad = 0.5 * sum(h[c, i] * h[c, j] * np.sqrt(np.sum(d2J[c, i, j] ** 2)) for i in range(n) for j in range(n))
        assert got[c] == pytest.approx(lin + quad + rem[c], rel=1e-12)
        for _ in range(300):                 # ≥ ‖J(c+δ) − J(c)‖₂ for J quadratic in δ plus a remainder of norm rem
            d = rng.uniform(-1, 1, n) * h[c]
            dev = np.einsum("k,kab->ab", d, dJ[c]) + 0.5 * np.einsum("i,j,ijab->ab", d, d, d2J[c])
            R = rng.normal(size=(m, n))
            dev = dev + rem[c] * R / np.linalg.norm(R, 2)
            assert np.linalg.norm(dev, 2) <= got[c] * (1 + 1e-12)


@pytest.mark.parametrize("lo, hi", [(0.3, 0.9), (0.05, 0.2), (0.7, 0.71), (1.0, 3.0), (2.5, 4.0)])
def test_third_derivative_bounds_against_sympy_on_the_interval(lo, hi):
    import sympy as sp

    from flexcert.sim.chain import _inverse_third, _rsqrt_third

    u = sp.symbols("u", positive=True)
    for f, bound in ((1 / u, _inverse_third), (u ** sp.Rational(-1, 2), _rsqrt_third)):
        third = sp.lambdify(u, sp.diff(f, u, 3))
        grid = np.linspace(lo, hi, 2001)
        true_sup = float(np.max(np.abs(third(grid))))
        got = float(bound(np.array([lo]), np.array([hi]))[0])
        assert true_sup <= got <= true_sup * (1 + 1e-12)       # attained at lo: sound and not loose
    assert np.isinf(_inverse_third(np.array([0.0]), np.array([1.0]))[0])
    assert np.isinf(_rsqrt_third(np.array([-0.1]), np.array([1.0]))[0])
    assert np.isinf(_inverse_third(np.array([0.0]), np.array([1.0]))[0])     # the sup is unbounded at u = 0
    assert np.isinf(_rsqrt_third(np.array([0.0]), np.array([1.0]))[0])


# --- Taylor models of degree three (the orientation rows of a ZYX task) ---------------------------------------

def _cubic_value(tm, b, delta):
    """c0 + c1·δ + δᵀc2δ + Σ_{i≤j≤k} c3_m δ_iδ_jδ_k of cell b at δ, by loops (m counts the monomials in
    lexicographic order)."""
    n = delta.size
    v = _tm_value(tm, b, delta)
    m = 0
    for i in range(n):
        for j in range(i, n):
            for k in range(j, n):
                v = v + tm.c3[b, m] * delta[i] * delta[j] * delta[k]
                m += 1
    assert m == tm.c3.shape[1]
    return v


def test_degree_three_models_are_the_taylor_polynomial_and_their_remainders_hold():
    """sin and 1 − cos through a rotation, a product and 1/u, u^−½ composed: the cubic polynomial is the
    Taylor polynomial of the function (against sympy) and the remainder holds at points of the cells."""
    import sympy as sp

    from flexcert.sim.chain import _inverse_series_factor, _rsqrt_series_factor, _TaylorModel

    rng = np.random.default_rng(11)
    N, n = 6, 2
    h = rng.uniform(0.05, 0.4, (N, n))
    axis = np.tile([0.0, 0.0, 1.0], (N, 1))
    v = _TaylorModel.constant(np.tile([1.0, 0.0, 0.3], (N, 1)), h, degree=3).rotate(0, axis)   # (cos δ0, sin δ0, .3)
    w = _TaylorModel.constant(np.tile([0.0, 1.0, 0.0], (N, 1)), h, degree=3).rotate(1, np.tile([1.0, 0, 0], (N, 1)))
    u = (v[0] * w[1]).shift(np.full(N, 1.5))                                   # 1.5 + cos δ0 cos δ1
    assert u.degree == 3
    d = 4                                                                      # derivatives up to the third
    inv = u.compose(tuple(sp.lambdify("u", sp.diff(1 / sp.Symbol("u"), "u", k))(u.c0) for k in range(d)),
                    _inverse_series_factor)
    rsq = u.compose(tuple(sp.lambdify("u", sp.diff(sp.Symbol("u") ** sp.Rational(-1, 2), "u", k))(u.c0)
                          for k in range(d)), _rsqrt_series_factor)
    x, y = sp.symbols("x y")
    exact = {"u": 1.5 + sp.cos(x) * sp.cos(y)}
    exact["inv"], exact["rsq"] = 1 / exact["u"], exact["u"] ** sp.Rational(-1, 2)
    for name, tm in (("u", u), ("inv", inv), ("rsq", rsq)):        # every cell has its centre at δ = 0
        f = sp.lambdify((x, y), exact[name])
        series = sp.Poly(sp.series(sp.series(exact[name], x, 0, 4).removeO(), y, 0, 4).removeO(), x, y)
        taylor = sp.lambdify((x, y), sum(float(cf) * x ** i * y ** j
                                         for (i, j), cf in zip(series.monoms(), series.coeffs()) if i + j <= 3))
        for b in range(N):
            for _ in range(30):
                delta = rng.uniform(-1, 1, n) * h[b]
                assert _cubic_value(tm, b, delta) == pytest.approx(taylor(*delta), abs=1e-13), name
                assert abs(f(*delta) - _cubic_value(tm, b, delta)) <= tm.rem[b] * (1 + 1e-12) + 1e-15
    # the cubic term: sin δ0 = δ0 − δ0³/6 in the second component of v
    assert v.c3[0, 0, 1] == pytest.approx(-1.0 / 6.0, abs=1e-15)                   # the monomial δ0³


def test_the_degree_three_product_remainder_is_attained_with_every_term():
    from flexcert.sim.chain import _TaylorModel

    rng = np.random.default_rng(13)
    N, n = 3, 3                                 # three offsets: a monomial δ_0δ_1δ_2 splits three ways
    h = rng.uniform(0.1, 0.4, (N, n))

    def model():
        c2 = rng.uniform(0, 1, (N, n, n))
        return _TaylorModel(rng.uniform(0.5, 2, N), rng.uniform(0, 1, (N, n)), 0.5 * (c2 + c2.transpose(0, 2, 1)),
                            rng.uniform(0.01, 0.2, N), h, c3=rng.uniform(0, 1, (N, n * (n + 1) * (n + 2) // 6)))

    a, b = model(), model()
    prod = a * b
    for cell in range(N):
        # every coefficient positive, δ = +h, both remainders at +rem: the error is the bound (degrees 4 to 6
        # bounded by products of the parts' bounds, attained there)
        fa = _cubic_value(a, cell, h[cell]) + a.rem[cell]
        fb = _cubic_value(b, cell, h[cell]) + b.rem[cell]
        assert fa * fb - _cubic_value(prod, cell, h[cell]) == pytest.approx(prod.rem[cell], rel=1e-12)
        for _ in range(100):
            d = rng.uniform(-1, 1, n) * h[cell]
            ra, rb = rng.uniform(-1, 1, 2) * (a.rem[cell], b.rem[cell])
            err = (_cubic_value(a, cell, d) + ra) * (_cubic_value(b, cell, d) + rb) - _cubic_value(prod, cell, d)
            assert abs(err) <= prod.rem[cell] * (1 + 1e-12)
    # truncation to degree two moves Σ|sym c3|hhh into the remainder, which then holds for the cubic model
    two = prod.truncated()
    assert two.degree == 2 and np.all(two.rem > prod.rem)
    for _ in range(100):
        d = rng.uniform(-1, 1, n) * h[0]
        assert abs(_cubic_value(prod, 0, d) - _tm_value(two, 0, d)) <= (two.rem[0] - prod.rem[0]) * (1 + 1e-12)


def test_a_degree_three_rotation_covers_a_large_cell_and_the_degrees_do_not_mix_silently():
    from flexcert.sim.chain import _TaylorModel

    h = np.ones((1, 1))
    v = _TaylorModel.constant(np.array([[1.0, 0.0, 0.3]]), h, degree=3).rotate(0, np.array([[0.0, 0.0, 1.0]]))
    for d in np.linspace(-1.0, 1.0, 41):
        exact = np.array([np.cos(d), np.sin(d), 0.3])
        poly = v.c0[0] + v.c1[0, 0] * d + v.c2[0, 0, 0] * d * d + v.c3[0, 0] * d ** 3
        assert np.all(np.abs(exact - poly) <= v.rem[0] + 1e-15)
    # sin to degree five (1/120) and 1 − cos to degree four (1/24): the remainders of a unit vector at h = 1
    np.testing.assert_allclose(v.rem[0], [1 / 24, 1 / 120, 0.0], atol=1e-15)
    two = _TaylorModel.constant(np.ones(1), h)
    with pytest.raises(ValueError, match="s3 must be 0"):
        two.times_univariate(0, 1.0, 0.0, np.ones(1), s3=-1 / 6)
    with pytest.raises(ValueError, match="degree 2 composes with 3 derivatives, got 4"):
        two.shift(np.ones(1)).compose((1.0, 1.0, 1.0, 1.0), lambda lo, hi: 1.0)


@pytest.mark.parametrize("u0, D", [(0.6, 0.3), (0.125, 0.075), (0.705, 0.005), (2.0, 1.0), (0.93, 0.5)])
def test_the_degree_three_composition_remainders_hold_and_beat_the_lagrange_form(u0, D):
    """K·D⁴/4! bounds |φ(u0 + Δ) − T₃(Δ)| over |Δ| ≤ D for φ = 1/u and u^−½ (sympy's Taylor polynomial on a fine
    grid, Δ = −D included, where the remainder is largest), is within 1/(1 − D/u0) of it at Δ = −D (not loose),
    and is below the Lagrange bound sup|φ⁗|·D⁴/4! on [u0 − D, u0 + D]."""
    import sympy as sp

    from flexcert.sim.chain import _inverse_series_factor, _rsqrt_series_factor

    u, x = sp.symbols("u x", positive=True)
    lo, hi = np.array([u0 - D]), np.array([u0 + D])
    for f, factor in ((1 / u, _inverse_series_factor), (u ** sp.Rational(-1, 2), _rsqrt_series_factor)):
        taylor = sum(sp.diff(f, u, k).subs(u, u0) * x ** k / sp.factorial(k) for k in range(4))
        err = sp.lambdify(x, f.subs(u, u0 + x) - taylor, "mpmath")
        grid = np.linspace(-D, D, 801)
        worst = max(abs(float(err(float(d)))) for d in grid)
        bound = float(factor(lo, hi)[0]) * D ** 4 / 24.0
        assert worst <= bound * (1 + 1e-12)                    # attained at Δ = −D by 1/u (to rounding)
        assert bound <= worst / (1 - D / u0) * (1 + 1e-9)
        lagrange = float(np.max(np.abs(sp.lambdify(u, sp.diff(f, u, 4))(np.linspace(u0 - D, u0 + D, 2001)))))
        assert bound <= lagrange * D ** 4 / 24.0 * (1 + 1e-12)
    assert _inverse_series_factor(np.array([0.0]), np.array([1.0]))[0] == np.inf      # u may reach 0: no bound


@pytest.mark.parametrize("degree", [2, 3])
def test_the_univariate_factor_remainder_is_attained_with_every_term(degree):
    """``s(δ_j)·model`` with every coefficient positive, δ = +h and both remainders at their bounds: the error of
    the kept polynomial is the stated remainder (a dropped term of it fails), and it holds inside the cell."""
    from flexcert.sim.chain import _TaylorModel

    rng = np.random.default_rng(17)
    N, n, j = 3, 3, 1
    h = rng.uniform(0.2, 0.6, (N, n))
    c2 = rng.uniform(0, 1, (N, n, n))
    model = _TaylorModel(rng.uniform(0.5, 2, N), rng.uniform(0, 1, (N, n)), 0.5 * (c2 + c2.transpose(0, 2, 1)),
                         rng.uniform(0.01, 0.2, N), h,
                         c3=rng.uniform(0, 1, (N, n * (n + 1) * (n + 2) // 6)) if degree == 3 else None)
    s1, s2, s3 = 0.7, 0.4, (0.3 if degree == 3 else 0.0)
    rs = rng.uniform(0.01, 0.1, N)
    base = _TaylorModel.constant(rng.uniform(-1, 1, N), h, degree)
    out = model.times_univariate(j, s1, s2, rs, s3=s3, plus=base)
    value = _cubic_value if degree == 3 else _tm_value
    for cell in range(N):
        hj = h[cell, j]
        s = s1 * hj + s2 * hj ** 2 + s3 * hj ** 3 + rs[cell]
        exact = s * (value(model, cell, h[cell]) + model.rem[cell]) + base.c0[cell]
        assert exact - value(out, cell, h[cell]) == pytest.approx(out.rem[cell], rel=1e-12)
        for _ in range(100):
            d = rng.uniform(-1, 1, n) * h[cell]
            r, rm = rng.uniform(-1, 1) * rs[cell], rng.uniform(-1, 1) * model.rem[cell]
            s = s1 * d[j] + s2 * d[j] ** 2 + s3 * d[j] ** 3 + r
            err = s * (value(model, cell, d) + rm) + base.c0[cell] - value(out, cell, d)
            assert abs(err) <= out.rem[cell] * (1 + 1e-12)


def test_nested_degree_three_rotations_are_the_taylor_polynomial():
    """R_z(δ0) R_x(δ1) p at degree three against sympy's series: the cubic terms of a rotation of a model that
    already depends on δ (sin's δ³, (1 − cos)'s δ² times the first-order part) are kept exactly."""
    import sympy as sp

    from flexcert.sim.chain import _TaylorModel

    h = np.array([[0.5, 0.7]])
    p = np.array([[0.3, -0.8, 0.5]])
    tm = _TaylorModel.constant(p, h, degree=3).rotate(1, np.array([[1.0, 0.0, 0.0]]))
    tm = tm.rotate(0, np.array([[0.0, 0.0, 1.0]]))
    x, y = sp.symbols("x y")
    Rz = sp.Matrix([[sp.cos(x), -sp.sin(x), 0], [sp.sin(x), sp.cos(x), 0], [0, 0, 1]])
    Rx = sp.Matrix([[1, 0, 0], [0, sp.cos(y), -sp.sin(y)], [0, sp.sin(y), sp.cos(y)]])
    exact = Rz * Rx * sp.Matrix(p[0].tolist())
    rng = np.random.default_rng(19)
    for comp in range(3):
        series = sp.Poly(sp.series(sp.series(exact[comp], x, 0, 4).removeO(), y, 0, 4).removeO(), x, y)
        taylor = sp.lambdify((x, y), sum(float(cf) * x ** i * y ** j
                                         for (i, j), cf in zip(series.monoms(), series.coeffs()) if i + j <= 3))
        f = sp.lambdify((x, y), exact[comp])
        for _ in range(40):
            d = rng.uniform(-1, 1, 2) * h[0]
            got = _cubic_value(tm, 0, d)[comp]
            assert got == pytest.approx(taylor(*d), abs=1e-13)
            assert abs(f(*d) - got) <= tm.rem[0, comp] * (1 + 1e-12)


@pytest.mark.parametrize("name, half", [("ur5 zyx", 0.08), ("panda extended", 0.04), ("planar-3r pose", 0.2)])
def test_the_entry_remainders_hold_entry_by_entry_and_give_the_block_bounds(name, half):
    robot = ROBOTS[name]()
    rng = np.random.default_rng(29)
    centres = _centres(name, rng, 10)
    h = np.full(centres.shape, half)
    cb = robot.jacobian_cell_bounds(centres, h)
    rho = cb.entry_remainder
    assert rho.shape == cb.J.shape
    for rows, rem in cb.blocks:                                   # ‖·‖_F of a block's entry bounds, as stated
        np.testing.assert_allclose(rem, np.sqrt(np.sum(rho[:, rows] ** 2, axis=(1, 2))), rtol=1e-11)
    worst = 0.0
    for b, err in _taylor_errors(robot, cb, centres, h, rng, 30):
        err = np.abs(err)
        assert np.all(err <= rho[b] * (1 + 1e-12) + 1e-15)
        worst = max(worst, np.max(err / np.where(rho[b] > 0, rho[b], np.inf)))
    assert worst > 0.3                                            # attained within a factor of three somewhere


def test_the_orientation_degree_changes_only_the_euler_remainder():
    """Degree two and three: the same J, ∂J, ∂²J and position block at the centres (exact either way), a smaller
    Euler remainder at degree three, both bounds (the degree-two one is the region of attraction's)."""
    robot = ROBOTS["ur5 zyx"]()
    rng = np.random.default_rng(41)
    c = _centres("ur5 zyx", rng, 8)
    h = np.full(c.shape, 0.06)
    two, three = (robot.jacobian_cell_bounds(c, h, orientation_degree=d) for d in (2, 3))
    for field in ("J", "dJ", "d2J", "chart_center"):
        np.testing.assert_allclose(getattr(two, field), getattr(three, field), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(two.blocks[0][1], three.blocks[0][1], rtol=1e-12)
    assert np.all(three.blocks[1][1] < 0.7 * two.blocks[1][1])
    with pytest.raises(ValueError, match="orientation_degree: expected 2 or 3, got 4"):
        robot.jacobian_cell_bounds(c, h, orientation_degree=4)


@pytest.mark.parametrize("degree", [2, 3])
@pytest.mark.parametrize("u0, D", [(0.6, 0.3), (0.2, 0.15), (0.9, 0.05)])
def test_the_euler_compositions_on_an_exactly_linear_argument(degree, u0, D):
    """u = u0 + δ with no remainder: 1/u and u^−½ composed with the very derivative tables and remainder factors
    the ZYX rows use are their Taylor polynomials (sympy) and the remainder holds; 1/u's is attained at δ = −D,
    so a factorial or a power off in the composition fails (and so does a wrong derivative in a table)."""
    import sympy as sp

    from flexcert.sim import chain

    h = np.array([[D]])
    _linear = chain._TaylorModel(np.array([u0]), np.ones((1, 1)), np.zeros((1, 1, 1)), np.zeros(1), h,
                                 None if degree == 2 else np.zeros((1, 1)))
    x = sp.Symbol("x")
    d = degree + 1
    for f, table, factors in ((1 / (u0 + x), chain._inverse_derivatives, chain.INVERSE_REMAINDER),
                              ((u0 + x) ** sp.Rational(-1, 2), chain._rsqrt_derivatives, chain.RSQRT_REMAINDER)):
        tm = _linear.compose(tuple(np.array([v]) for v in table(u0)[:d]), factors[d])
        poly = sp.lambdify(x, sp.series(f, x, 0, d).removeO())
        exact = sp.lambdify(x, f)
        value = _cubic_value if degree == 3 else _tm_value
        for delta in np.linspace(-D, D, 41):
            got = value(tm, 0, np.array([delta]))
            assert got == pytest.approx(float(poly(delta)), abs=1e-12)
            assert abs(float(exact(delta)) - got) <= tm.rem[0] * (1 + 1e-12) + 1e-16
        if f == 1 / (u0 + x) and degree == 3:
            assert abs(float(exact(-D)) - value(tm, 0, np.array([-D]))) == pytest.approx(tm.rem[0], rel=1e-9)


def test_the_degree_three_euler_rows_hold_entry_by_entry_before_truncation():
    """The ZYX rows of degree three against the analytic Jacobian at the 64 corners of small cells, entry by entry,
    before their cubic part joins the remainder: a wrong cubic coefficient leaves an O(h³) error that the O(h⁴)
    remainder does not cover."""
    import itertools

    from flexcert.sim import chain

    robot = ROBOTS["ur5 zyx"]()
    rng = np.random.default_rng(2)
    c = rng.uniform(-np.pi, np.pi, (40, 6))
    c = c[np.abs(np.cos(robot.kinematics_batch(c)[0][:, 4])) > 0.3][:12]
    h = np.full(c.shape, 0.02)
    frame = robot.dynamics.terms(c, None, frozenset(("frame",)))[3]
    _, ang, x_axis = chain.chain_taylor_models(frame, h, orientation_degree=3)
    rows, _, _ = chain.euler_zyx_taylor_models(ang, x_axis)
    worst = 0.0
    for b in range(c.shape[0]):
        for s in itertools.product((-1.0, 1.0), repeat=6):
            d = np.array(s) * h[b]
            J = robot.task_jacobian(c[b] + d)
            for r, tm in enumerate(rows):
                err = np.abs(J[3 + r] - _cubic_value(tm, b, d))
                assert np.all(err <= tm.rem[b] * (1 + 1e-9) + 1e-14)
                worst = max(worst, float(np.max(err / np.maximum(tm.rem[b], 1e-300))))
    assert worst > 0.2                                        # and the remainder is not loose by more than 5×


@pytest.mark.parametrize("moving", [(5,), (4, 5), (0,), (3, 4, 5)])
def test_the_remainders_hold_on_cells_where_few_joints_move(moving):
    """Cells wide in a few joints only, where the bounds are tightest (the exact remainder reaches 0.98 of the
    bound): valid there too, up to the float rounding of J itself (1e-14; with the last joint alone the position
    block's exact remainder is 0, the tip being on its axis, and the coverage's FLOAT_ERROR covers the rest)."""
    robot = ROBOTS["ur5 zyx"]()
    rng = np.random.default_rng(43)
    centres = _centres("ur5 zyx", rng, 10)
    h = np.zeros(centres.shape)
    h[:, list(moving)] = 0.25
    cb = robot.jacobian_cell_bounds(centres, h)
    worst = 0.0
    for b, err in _taylor_errors(robot, cb, centres, h, rng, 40):
        for rows, rem in cb.blocks:
            e = np.linalg.norm(err[rows], 2)
            assert e <= rem[b] * (1 + 1e-9) + 1e-14
            if rem[b] > 1e-10:
                worst = max(worst, e / rem[b])
    assert worst > 0.5


def test_sums_of_degree_three_models_keep_both_cubic_parts_and_cross_keeps_the_remainder_non_negative():
    from flexcert.sim.chain import _TaylorModel

    rng = np.random.default_rng(47)
    N, n, M = 2, 3, 10
    h = np.full((N, n), 0.3)
    a, b = (_TaylorModel(rng.normal(size=N), rng.normal(size=(N, n)), np.zeros((N, n, n)), np.zeros(N), h,
                         c3=rng.normal(size=(N, M))) for _ in range(2))
    two = _TaylorModel.constant(rng.normal(size=N), h)                   # a degree-two model joins as cubic zero
    d = rng.uniform(-1, 1, n) * h[0]
    for out, sign in ((a + b, 1.0), (a - b, -1.0)):
        assert _cubic_value(out, 0, d) == pytest.approx(_cubic_value(a, 0, d) + sign * _cubic_value(b, 0, d),
                                                        abs=1e-13)
    assert _cubic_value(a + two, 0, d) == pytest.approx(_cubic_value(a, 0, d) + two.c0[0], abs=1e-13)
    v = _TaylorModel.constant(np.zeros((1, 3)), np.full((1, 1), 0.1))
    v.rem = np.array([[1.0, 1.0, 0.0]])
    out = v.cross(np.array([[0.0, 0.0, 1.0]]))                          # one axis per cell: the product by [a]×
    np.testing.assert_allclose(out.rem, [[1.0, 1.0, 0.0]])
    out = v.cross(np.array([[0.0, 0.0, -1.0]]))
    np.testing.assert_allclose(out.rem, [[1.0, 1.0, 0.0]])
