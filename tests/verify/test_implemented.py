"""certify with the loop as implemented: a local, linearized condition that can fail, labelled as such."""

import math

import numpy as np
import pytest
from flint import arb, arb_mat

from flexcert import sim, tuning, verify
from flexcert.sim import InputError
from flexcert.verify import balls
from flexcert.verify import implemented as imp
from helpers import table1_gains


@pytest.fixture
def joint():
    return sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)


def test_a_gain_set_too_fast_for_the_sampled_loop_is_not_certified(joint):
    ok = verify.certify(joint, table1_gains(wq_hz=60.0), rate_hz=1000.0, delay_samples=1)
    bad = verify.certify(joint, table1_gains(wq_hz=90.0), rate_hz=1000.0, delay_samples=1)
    assert ok.verdict == "certified" and bad.verdict == "not-certified"
    assert [c.name for c in bad.failed] == ["implemented_loop_stable", "implemented_loop_coverage"]
    assert ok.implemented["coverage"] == "global" and ok.implemented["margin"] > 0
    imp = ok.margins["implemented_loop"]
    assert imp["configurations"] > 100 and 0 < imp["margin_min"] < 0.05
    # the worst configuration's margin is the linear analysis there
    ref = tuning.loop_stability(joint, table1_gains(wq_hz=60.0), "decoupling", imp["worst_q"], sim.Timing(1000.0, 1))
    assert imp["margin_min"] == pytest.approx(ref.margin, rel=1e-12)
    assert "not UGAS" in ok.scope.time
    assert any(g.startswith("Implemented loop (local, linearized)") for g in (s.text for s in ok.guarantees))


def test_a_stiffer_true_joint_fails_where_the_model_passes(joint):
    gains = table1_gains(wq_hz=70.0)
    assert verify.certify(joint, gains, rate_hz=1000.0, delay_samples=1).verdict == "certified"
    cert = verify.certify(joint, gains, rate_hz=1000.0, delay_samples=1, plant=tuning.PlantError(stiffness_scale=1.2))
    assert cert.verdict == "not-certified" and "implemented_loop_stable" in [c.name for c in cert.failed]
    assert "stiffness × [1.2]" in cert.failed[0].finding or "stiffness × 1.2" in cert.failed[0].detail


def test_the_continuous_perfect_model_adds_no_implemented_condition(joint):
    cert = verify.certify(joint, table1_gains())
    assert "implemented_loop_stable" not in [c.name for c in cert.conditions]
    assert cert.margins["implemented_loop"] is None and cert.scope.model.startswith("perfect model")


@pytest.mark.parametrize("kwargs,match", [(dict(delay_samples=1), "delay_samples: a delay needs a controller rate"),
                                          (dict(rate_hz=1e3, delay_samples=2), "delay_samples: expected 0 or 1"),
                                          (dict(plant={"stiffness_scale": 1.2}), "plant: expected a flexcert.sim.PlantError")])
def test_implementation_options_are_validated(joint, kwargs, match):
    with pytest.raises(InputError, match=match):
        verify.certify(joint, table1_gains(), **kwargs)


def test_the_scope_names_the_implementation_even_when_the_lmi_is_not_solved(joint):
    cert = verify.certify(joint, table1_gains(), rate_hz=60.0)       # the sampled torque loop fails first
    assert cert.verdict == "not-certified" and cert.P is None
    assert "not UGAS" in cert.scope.time and cert.margins["implemented_loop"]["margin_min"] < 0
    assert cert.gamma_at_rest is None and cert.margins["gamma_at_rest"] is None


# -- the implemented loop proven over the box and the parameter set (DESIGN §13) ---------------------------------

M, MGL, K, B = 2.5, 49.05, 12000.0, 0.5
TIMING = sim.Timing(1000.0, 1)
STIFFNESS_20 = tuning.PlantError(stiffness_scale=tuning.Interval(0.8, 1.2))


def _single_joint_loop_by_hand(f_hz, law, s, q, rate=1000.0):
    """The linearized single joint at 1 kHz with one sample of delay, written out by hand in scalars (Table I torque
    loop, ξ_q = 0.7, true stiffness s·k) and held by scipy's expm: independent of flexcert.tuning."""
    from scipy.linalg import expm

    w, wz = 2 * math.pi * f_hz, 2 * math.pi * 18.0
    kd, dd, ks, kt = M * w * w, 2 * M * 0.7 * w, 2 * 0.2 * wz, wz ** 2 - K / B
    G, k_true = MGL * math.cos(q), s * K
    dq, dv, dtau, dtaud = np.eye(4)
    qdd, qddd = (dtau - G * dq) / M, (dtaud - G * dv) / M
    taud = (G - kd) * dq - dd * dv
    taud_dot = (G - kd) * dv - dd * qdd
    taud_ddot = (G - kd) * qdd - dd * qddd
    if law == "decoupling":
        u = taud + (B / K) * (taud_ddot - ks * (dtaud - taud_dot) - kt * (dtau - taud))
    else:
        u = taud + (B / K) * (-ks * dtaud - kt * (dtau - taud))
    aug = np.zeros((5, 5))
    aug[:4, :4] = np.array([dv, qdd, dtaud, -(k_true / B) * dtau - k_true * qdd])
    aug[3, 4] = k_true / B
    E = expm(aug / rate)
    out = np.zeros((5, 5))
    out[:4, :] = E[:4, :]
    out[4, :4] = u + B * qdd
    return out


def _bandwidth_limit_by_hand(law, scales):
    """Largest impedance bandwidth stable for every stiffness scale and every set point (grid of q; the worst are
    q = 0 and ±π, both on it), by bisection."""
    qs = np.linspace(-math.pi, math.pi, 25)

    def stable(f):
        return all(max(abs(np.linalg.eigvals(_single_joint_loop_by_hand(f, law, s, q)))) < 1 for s in scales for q in qs)

    lo, hi = 0.5, 200.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@pytest.fixture(scope="module")
def table1_limits():
    """(nominal, robust) impedance bandwidth limits per controller, 1 kHz + one sample of delay, stiffness ±20 %."""
    out = {law: (_bandwidth_limit_by_hand(law, [1.0]), _bandwidth_limit_by_hand(law, np.linspace(0.8, 1.2, 9)))
           for law in ("singular-perturbation", "decoupling")}
    assert out["decoupling"][0] == pytest.approx(74.98, abs=0.01)          # DESIGN §7's nominal limits
    assert out["singular-perturbation"][0] == pytest.approx(6.715, abs=0.005)
    return out


def test_the_hand_linearization_is_the_toolkits_at_random_points():
    rng = np.random.default_rng(3)
    joint = sim.SingleJoint(M, MGL, K, B)
    for law in ("singular-perturbation", "decoupling"):
        for _ in range(5):
            f, s, q = rng.uniform(2, 80), rng.uniform(0.8, 1.2), rng.uniform(-3, 3)
            ours = tuning.implemented_loop(joint, table1_gains(wq_hz=f), law, [q], TIMING,
                                           tuning.PlantError(stiffness_scale=s))
            assert np.allclose(ours, _single_joint_loop_by_hand(f, law, s, q), rtol=1e-9, atol=1e-9)


@pytest.mark.heavy
@pytest.mark.parametrize("law", ["singular-perturbation", "decoupling"])
def test_table1_a_little_below_the_robust_limit_is_certified_and_between_the_limits_is_not(joint, table1_limits, law):
    nominal, robust = table1_limits[law]
    assert robust < 0.95 * nominal                                   # the interval matters
    ok = verify.certify(joint, table1_gains(wq_hz=0.97 * robust), rate_hz=1000.0, delay_samples=1, controller=law,
                        plant=STIFFNESS_20, parameter_scaling=False)
    assert ok.verdict == "certified" and ok.implemented["coverage"] == "global", ok.failed
    assert ok.implemented["margin"] > 0 and ok.implemented["cells"] >= 1
    between = 0.5 * (robust + nominal)
    assert verify.certify(joint, table1_gains(wq_hz=between), rate_hz=1000.0, delay_samples=1, controller=law).verdict \
        == "certified"                                               # the nominal plant alone would pass
    bad = verify.certify(joint, table1_gains(wq_hz=between), rate_hz=1000.0, delay_samples=1, controller=law,
                         plant=STIFFNESS_20, parameter_scaling=False)
    assert bad.verdict == "not-certified" and "implemented_loop_stable" in [c.name for c in bad.failed]
    worst = bad.implemented["worst_q"]
    s_worst = 0.8 if law == "singular-perturbation" else 1.2       # softer joints break SP, stiffer ones decoupling
    assert max(abs(np.linalg.eigvals(_single_joint_loop_by_hand(between, law, s_worst, worst[0])))) > 1


def test_an_interval_whose_lower_vertex_fails_is_not_certified_though_the_nominal_and_upper_pass(joint):
    f = 6.0                                                          # SP: between its robust (5.55) and nominal (6.71) limit
    gains = table1_gains(wq_hz=f)
    law = "singular-perturbation"
    for s, stable in ((1.0, True), (1.2, True), (0.8, False)):
        assert bool(max(abs(np.linalg.eigvals(_single_joint_loop_by_hand(f, law, s, 0.0)))) < 1) is stable
    for point in (1.0, 1.2):
        cert = verify.certify(joint, gains, rate_hz=1000.0, delay_samples=1, controller=law,
                              plant=tuning.PlantError(stiffness_scale=point))
        assert cert.verdict == "certified", point
    cert = verify.certify(joint, gains, rate_hz=1000.0, delay_samples=1, controller=law, plant=STIFFNESS_20)
    assert cert.verdict == "not-certified" and cert.implemented["worst_plant"].startswith("stiffness × 0.8")


@pytest.fixture(scope="module")
def stiff_2r():
    """A Cartesian 2R whose loop at 1 kHz with one sample of delay is unstable at one corner of its box, (0.9, 0.6),
    and stable at the 400 region samples the thinned check used to look at."""
    robot = sim.planar_2r(task="cartesian")
    s = 10.775
    gains = sim.GainSet(np.diag([900.0 * s * s] * 2), np.diag([60.0 * s] * 2), [45.24, 45.24], [-7209.0, -3876.0])
    return robot, gains, verify.Box([-0.6, 0.6], [0.9, 2.2], samples=2000)


def test_a_box_stable_at_the_thinned_samples_but_unstable_at_a_corner_is_not_certified(stiff_2r):
    robot, gains, region = stiff_2r
    from flexcert.verify.region import evaluate_samples

    qs = evaluate_samples(robot, gains, region).q
    thinned = qs[np.linspace(0, qs.shape[0] - 1, 400).astype(int)]
    assert not any(np.allclose(q, [0.9, 0.6]) for q in thinned)
    assert min(tuning.loop_stability(robot, gains, "decoupling", q, TIMING).margin for q in thinned) > 0
    assert tuning.loop_stability(robot, gains, "decoupling", [0.9, 0.6], TIMING).margin < 0
    cert = verify.certify(robot, gains, region, rate_hz=1000.0, delay_samples=1, max_cells=20000)
    assert cert.verdict == "not-certified"
    assert "implemented_loop_stable" in [c.name for c in cert.failed]
    assert np.allclose(cert.implemented["worst_q"], [0.9, 0.6])


def test_the_proof_finds_an_instability_strictly_inside_the_box_and_away_from_its_corners_and_centre(joint):
    """Half the link mass the model assumes: the controller over-compensates gravity, and with K_d = 15 the loop is
    unstable near the bottom, |q| < 0.277; the box's corners and centre are stable, so only the search finds it."""
    gains = sim.GainSet([15.0], [2 * 0.7 * math.sqrt(15.0 * M)], [2 * 0.2 * 2 * math.pi * 18.0],
                        [(2 * math.pi * 18.0) ** 2 - K / B])
    error = tuning.PlantError(link_mass_scale=0.5)
    from flexcert.verify.implemented import cover_implemented, loop_margin

    def margin(q):
        return loop_margin(joint, gains, "decoupling", sim.Timing(), error, [q], [1, 1, 0.5, 0])

    assert margin(0.0) < 0 and margin(0.27) < 0 < margin(0.29)
    assert all(margin(q) > 0 for q in (-0.4, 1.1, 2.6))
    cov = cover_implemented(joint, gains, "decoupling", sim.Timing(), error, [-0.4], [2.6], max_cells=200)
    assert cov.coverage == "samples" and cov.violation is not None and not cov.proven
    assert abs(cov.violation["q"][0]) < 0.277 and cov.violation["margin"] < 0
    assert margin(cov.violation["q"][0]) == pytest.approx(cov.violation["margin"], rel=1e-12)
    fine = cover_implemented(joint, gains, "decoupling", sim.Timing(), error, [0.35], [2.6], max_cells=2000)
    assert fine.coverage == "box" and 0 < fine.margin <= margin(0.35)    # never more than the truth at the edge


@pytest.mark.parametrize("law", ["singular-perturbation", "decoupling"])
def test_the_loop_enclosure_contains_the_linearization_at_random_points_of_random_cells(joint, law):
    from flexcert.verify import balls
    from flexcert.verify.implemented import LoopEnclosure

    rng = np.random.default_rng(11)
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.8, 1.2), motor_inertia_scale=tuning.Interval(0.9, 1.1),
                              link_mass_scale=tuning.Interval(0.7, 1.3))
    gains = table1_gains(wq_hz=4.0 if law == "singular-perturbation" else 40.0)
    enclosure = LoopEnclosure(joint, gains, law, TIMING, error)
    for _ in range(4):
        c = np.array([rng.uniform(-3, 3), rng.uniform(0.85, 1.15), rng.uniform(0.92, 1.08), rng.uniform(0.8, 1.2), 0.0])
        h = np.array([0.05, 0.02, 0.01, 0.05, 0.0]) * rng.uniform(0.2, 1.0)
        lo, hi = c - h, c + h
        jet = enclosure.loop(lo, hi)
        for _ in range(10):
            x = rng.uniform(lo, hi)
            x[-1] = 0.0
            A = _single_joint_general(gains, law, x)
            assert balls.contains(balls.from_arb_mat(jet.value), A, 1e-9)
            eps = 1e-6
            for slot, k in enumerate(np.flatnonzero(hi > lo)):
                e = np.zeros(5)
                e[k] = eps
                diff = (_single_joint_general(gains, law, x + e) - _single_joint_general(gains, law, x - e)) / (2 * eps)
                assert balls.contains(balls.from_arb_mat(jet.derivs[slot]), diff, 1e-5)


def _single_joint_general(gains, law, x):
    """The toolkit's float loop with stiffness, motor inertia and link mass scales (x = q, θ)."""
    return tuning.implemented_loop(sim.SingleJoint(M, MGL, K, B), gains, law, [x[0]], TIMING,
                                   tuning.PlantError(stiffness_scale=x[1], motor_inertia_scale=x[2],
                                                     link_mass_scale=x[3]))


def test_a_samples_only_implemented_loop_never_certifies(joint):
    gains = table1_gains(wq_hz=5.3)
    kwargs = dict(rate_hz=1000.0, delay_samples=1, controller="singular-perturbation", plant=STIFFNESS_20,
                  implemented_cells=2)
    cert = verify.certify(joint, gains, **kwargs)
    assert cert.verdict == "not-certified" and [c.name for c in cert.failed] == ["implemented_loop_coverage"]
    assert cert.implemented["coverage"] == "samples" and "cell budget" in cert.implemented["reason"]
    lenient = verify.certify(joint, gains, accept_samples=True, **kwargs)
    assert lenient.verdict == "samples-only" and not lenient.certified and lenient.guarantees[0].text.startswith("Evidence")


def test_a_decoupling_certificate_with_its_implemented_loop_at_samples_only_is_samples_only(joint):
    """The continuous certificate is global, the implemented loop (near its robust limit, 2 cells of budget) only at
    its evidence points: with accept_samples the verdict is samples-only, never certified."""
    gains = table1_gains(wq_hz=60.0)
    kwargs = dict(rate_hz=1000.0, delay_samples=1, plant=STIFFNESS_20, implemented_cells=2)
    cert = verify.certify(joint, gains, accept_samples=True, **kwargs)
    assert cert.coverage == "global" and cert.implemented["coverage"] == "samples"
    assert cert.verdict == "samples-only" and not cert.certified
    assert cert.guarantees[0].text.startswith("Evidence only") and "implemented loop at its evidence points" in \
        cert.guarantees[0].text


@pytest.mark.heavy
def test_the_singular_perturbation_certificate_says_local_and_claims_no_ugas(joint):
    cert = verify.certify(joint, table1_gains(wq_hz=4.0), rate_hz=1000.0, delay_samples=1,
                          controller="singular-perturbation", plant=STIFFNESS_20, parameter_scaling=False)
    assert cert.verdict == "certified" and cert.P is None and cert.gamma is None
    text = " ".join(g.text for g in cert.guarantees)
    assert "No UGAS, passivity or error bound is claimed" in text and "UGAS:" not in text
    assert "stiffness × [0.8, 1.2]" in text and "1000 Hz, delay 1" in text and "every set point" in text
    assert cert.scope.controller.startswith("singular-perturbation torque controller (10)")
    d = cert.to_dict()
    assert d["implemented"]["controller"] == "singular-perturbation" and d["coverage"] == "global"


@pytest.mark.heavy
def test_the_parameter_scaling_is_proven_at_its_lower_end_and_never_beyond_the_true_limit(joint):
    gains = table1_gains(wq_hz=60.0)
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.9, 1.1))
    from flexcert.verify.implemented import cover_implemented, largest_parameter_scaling

    qs = np.linspace(-0.5, 0.7, 7)

    def stable(s):
        return all(max(abs(np.linalg.eigvals(_single_joint_loop_by_hand(60.0, "decoupling", s, q)))) < 1 for q in qs)

    a, b = 1.0, 3.0                                                   # the stiffness at which 60 Hz breaks, by hand
    assert stable(a) and not stable(b) and stable(0.5)
    for _ in range(40):
        a, b = ((a + b) / 2, b) if stable((a + b) / 2) else (a, (a + b) / 2)
    true_factor = (a - 1.0) / 0.1                                     # [1 − 0.1f, 1 + 0.1f]: the upper end decides
    box = ([-0.5], [0.7])
    scaling = largest_parameter_scaling(joint, gains, "decoupling", TIMING, error, *box, upper=8.0, steps=5,
                                        max_cells=400)
    low, high = scaling["proven_factor"], scaling["refuted_or_open_factor"]
    assert 1.0 <= low < high <= 8.0
    assert low <= true_factor < 8.0 and low > 0.5 * true_factor       # sound, and not useless
    assert cover_implemented(joint, gains, "decoupling", TIMING, error.scaled(low, 1), *box, max_cells=400).proven
    assert error.scaled(2.0, 1).describe().startswith("stiffness × [0.8, 1.2]")


# -- the proof's own steps, on loops whose answer is known (from the review of the bounds) -----------------

SAMPLED, CONTINUOUS = sim.Timing(1000.0, 1), sim.Timing()


def _bound(a, directions, h, bound, timing, p=1.0):
    """_proof_bound on the 1 × 1 loop a + Σ δ_k D_k, |δ_k| ≤ h_k, with P = [[p]]."""
    return imp._proof_bound(arb_mat([[a]]), [arb_mat([[x]]) for x in directions], [arb(float(x)) for x in h],
                            np.array([[p]]), np.ones(1), bound, timing)[0]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_lyapunov_check_is_exact_on_a_scalar_sampled_loop(sign):
    """ρ = |0.5 + δ·(±1)| over |δ| ≤ h; the check asks ρ < 1 − bound = 0.9 for every δ."""
    assert _bound(0.5, [sign], [0.35], 0.1, SAMPLED)                       # worst 0.85 < 0.9
    assert not _bound(0.5, [sign], [0.42], 0.1, SAMPLED)                   # worst 0.92: r² = 0.81 < 0.8464 < r
    assert not _bound(0.5, [sign], [0.45], 0.1, SAMPLED)                   # worst 0.95 < 1 + bound
    assert not _bound(-0.5, [sign], [0.42], 0.1, SAMPLED)                  # the other vertex
    # the direction's own radius counts: D ∈ [0.8, 1.2] reaches 0.5 + 0.35·1.2 = 0.92
    assert not _bound(0.5, [arb(sign, 0.2)], [0.35], 0.1, SAMPLED)
    assert _bound(0.5, [arb(sign, 0.02)], [0.35], 0.1, SAMPLED)            # 0.857 < 0.9


def test_the_lyapunov_check_is_exact_on_a_scalar_continuous_loop():
    """max Re λ = −1 + h over |δ| ≤ h; the check asks it < −bound."""
    assert _bound(-1.0, [1.0], [0.5], 0.4, CONTINUOUS)
    assert not _bound(-1.0, [1.0], [0.5], 0.6, CONTINUOUS)                 # decays at 0.5 only
    assert not _bound(-1.0, [-1.0], [1.1], 0.0, CONTINUOUS)                # unstable at δ = −1.1
    # an unstable loop with an indefinite P satisfies −(AᵀP + PA) − 2αP ≻ 0: only P ≻ 0 refuses it
    assert not _bound(1.0, [], [], 0.1, CONTINUOUS, p=-1.0)
    assert not _bound(1.0, [1.0], [0.1], 0.1, CONTINUOUS, p=-1.0)


def test_the_lyapunov_check_over_many_directions_uses_every_direction():
    """More than VERTEX_DIMENSIONS directions: the Gershgorin form of the check."""
    k = imp.VERTEX_DIMENSIONS + 1
    assert _bound(0.5, [1.0] * k, [0.02] * k, 0.1, SAMPLED)                # worst 0.64
    assert not _bound(0.5, [1.0] * k, [0.06] * k, 0.1, SAMPLED)            # worst 0.92
    assert not _bound(0.5, [1.0] + [0.0] * (k - 1), [0.45] + [0.01] * (k - 1), 0.1, SAMPLED)
    assert _bound(-1.0, [1.0] * k, [0.01] * k, 0.2, CONTINUOUS)               # −1 + 0.07 < −0.2
    assert not _bound(-1.0, [1.0] * k, [0.13] * k, 0.2, CONTINUOUS)         # −1 + 0.91 > −0.2


def _finite_difference(f, x, k, eps):
    e = np.zeros_like(x)
    e[k] = eps
    return (f(x + e) - f(x - e)) / (2 * eps)


@pytest.mark.parametrize("timing", [sim.Timing(1000.0), sim.Timing(500.0, 1), sim.Timing()],
                         ids=["no-delay", "delay", "continuous"])
def test_the_2r_loop_enclosure_with_a_payload_contains_the_loop_and_its_derivatives(timing):
    """The Cartesian 2R with every parameter an interval (payload too): the enclosure over a cell holds the float loop
    and its central differences at random points of the cell."""
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([300.0, 300.0]), np.diag([30.0, 30.0]), [45.24, 45.24], [-7209.0, -3876.0])
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.9, 1.1), motor_inertia_scale=tuning.Interval(0.9, 1.1),
                              link_mass_scale=tuning.Interval(0.8, 1.2), payload_mass=tuning.Interval(0.0, 0.5))
    law = "decoupling"
    enclosure = imp.LoopEnclosure(robot, gains, law, timing, error)
    assert enclosure.payload
    rng = np.random.default_rng(5)
    c = np.array([0.3, 1.2, 1.0, 0.95, 1.05, 1.0, 1.1, 0.25])
    h = np.array([0.02, 0.03, 0.02, 0.01, 0.02, 0.01, 0.02, 0.05])
    lo, hi = c - h, c + h
    jet = enclosure.loop(lo, hi)
    assert len(jet.derivs) == 8 and all(D is not None for D in jet.derivs)

    def loop(x):
        return imp._float_loop(robot, gains, law, timing, error, x[:2], x[2:])

    for _ in range(6):
        x = rng.uniform(lo, hi)
        A = loop(x)
        assert balls.contains(balls.from_arb_mat(jet.value), A, 1e-9)
        for k in range(8):
            diff = _finite_difference(loop, x, k, 1e-6)
            assert balls.contains(balls.from_arb_mat(jet.derivs[k]), diff, 1e-5), k
    centre = enclosure.loop(c, c, derivatives=False).value
    assert balls.contains(balls.from_arb_mat(centre), loop(c), imp.CONTAINMENT_SLACK)


def _recording(monkeypatch):
    """Record every cell _prove_cell proves (lo, hi, bound) and every (cell, h) _proof_bound is given."""
    proven, given = [], []
    prove_cell, proof_bound = imp._prove_cell, imp._proof_bound
    current = {}

    def prove(enclosure, cell, n, timing, solver):
        current["cell"] = cell
        out = prove_cell(enclosure, cell, n, timing, solver)
        if out[0]:
            proven.append((cell.lo.copy(), cell.hi.copy(), out[1]))
        return out

    def bound(A_c, D, h, P, d, b, timing):
        given.append((current["cell"], list(h)))
        return proof_bound(A_c, D, h, P, d, b, timing)

    monkeypatch.setattr(imp, "_prove_cell", prove)
    monkeypatch.setattr(imp, "_proof_bound", bound)
    return proven, given


def _edge_case_joint():
    """The single joint of test_the_proof_finds_an_instability…: continuous, half the link mass, K_d = 15."""
    M, K, B = 2.5, 12000.0, 0.5
    gains = sim.GainSet([15.0], [2 * 0.7 * math.sqrt(15.0 * M)], [2 * 0.2 * 2 * math.pi * 18.0],
                        [(2 * math.pi * 18.0) ** 2 - K / B])
    return sim.SingleJoint(M, 49.05, K, B), gains


@pytest.mark.parametrize("case", ["continuous", "sampled"])
def test_the_proven_cells_tile_the_box_and_carry_the_reported_margin(monkeypatch, case):
    if case == "continuous":
        joint, gains = _edge_case_joint()
        law, timing = "decoupling", CONTINUOUS
        error = tuning.PlantError(link_mass_scale=tuning.Interval(0.48, 0.52))
        q_lo, q_hi = [0.4], [2.6]
    else:
        joint, gains = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), table1_gains(wq_hz=70.0)
        law, timing = "decoupling", SAMPLED
        error = tuning.PlantError(stiffness_scale=tuning.Interval(0.95, 1.05))
        q_lo, q_hi = [-0.5], [0.7]
    proven, given = _recording(monkeypatch)
    cov = imp.cover_implemented(joint, gains, law, timing, error, q_lo, q_hi, max_cells=400)
    assert cov.coverage == "box" and cov.cells == len(proven) >= 2
    # the proven cells lie in the box and their volumes add up to the box's: nothing left out, nothing counted twice
    lo0, hi0 = np.concatenate([q_lo, imp._theta_ranges(error, 1)[0]]), np.concatenate([q_hi, imp._theta_ranges(error, 1)[1]])
    free = hi0 > lo0
    assert all(np.all(lo >= lo0) and np.all(hi <= hi0) for lo, hi, _ in proven)
    volume = sum(float(np.prod((hi - lo)[free])) for lo, hi, _ in proven)
    assert volume == pytest.approx(float(np.prod((hi0 - lo0)[free])), rel=1e-12)
    # the reported margin is the weakest cell's, and each cell's claim holds at its corners and centre
    assert cov.margin == min(b for _, _, b in proven)
    for lo, hi, b in proven:
        for x in (lo, hi, 0.5 * (lo + hi)):
            assert imp.loop_margin(joint, gains, law, timing, error, x[:1], x[1:]) >= b
    # every half-width the Lyapunov check is given reaches the cell's faces
    assert given
    for cell, h in given:
        widths = [0.5 * (cell.hi[k] - cell.lo[k]) for k in np.flatnonzero(cell.hi > cell.lo)]
        assert len(h) <= len(widths) and all(float(x.upper()) >= w for x, w in zip(h, widths))


def test_a_box_spanning_a_period_in_one_joint_only_is_a_box_not_global(monkeypatch):
    """global means every set point: only when every joint spans a whole period."""
    from helpers import joint_space_2r

    robot, gains = joint_space_2r()
    top = float(np.nextafter(np.pi, 4.0))
    monkeypatch.setattr(imp, "_prove_cell", lambda enclosure, cell, n, timing, solver: (True, 0.25 * cell.margin, {}))
    cov = imp.cover_implemented(robot, gains, "decoupling", CONTINUOUS, tuning.PlantError(), [-top, 0.5], [top, 0.6],
                                max_cells=4)
    assert cov.coverage == "box" and "box" in cov.reason
    cov = imp.cover_implemented(robot, gains, "decoupling", CONTINUOUS, tuning.PlantError(), [-top, -top], [top, top],
                                max_cells=4)
    assert cov.coverage == "global"


def test_the_half_widths_of_a_cell_bound_the_distance_to_its_float_centre_exactly(monkeypatch):
    """c = fl((lo + hi)/2) need not be the real midpoint: for [0.1, 0.3] it lies 1.4e-17 above it, so the float
    half-width fl((hi − lo)/2) is short of c − lo; the h given to the Lyapunov check must cover both sides exactly."""
    from fractions import Fraction

    joint, gains = _edge_case_joint()
    error = tuning.PlantError(link_mass_scale=0.5)
    enclosure = imp.LoopEnclosure(joint, gains, "decoupling", CONTINUOUS, error)
    lo, hi = np.array([0.1, 1.0, 1.0, 0.5, 0.0]), np.array([0.3, 1.0, 1.0, 0.5, 0.0])
    c = 0.5 * (lo + hi)
    assert Fraction(c[0]) - Fraction(lo[0]) > Fraction(0.5 * (hi[0] - lo[0]))
    given = []
    monkeypatch.setattr(imp, "_proof_bound", lambda A_c, D, h, *rest: (given.append(h), (False, []))[1])
    imp._prove_cell(enclosure, imp._Cell(lo, hi, 1.0), 1, CONTINUOUS)
    assert given and all(len(h) == 1 for h in given)
    for (x,) in given:
        m, e = x.upper().man_exp()
        assert Fraction(int(m)) * Fraction(2) ** int(e) >= max(Fraction(c[0]) - Fraction(lo[0]),
                                                               Fraction(hi[0]) - Fraction(c[0]))


def test_a_point_cell_that_is_not_proven_leaves_the_box_open_instead_of_raising(monkeypatch):
    joint = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    monkeypatch.setattr(imp, "_proof_bound", lambda *args: (False, []))      # as for a margin of ~1e-15
    cov = imp.cover_implemented(joint, table1_gains(wq_hz=60.0), "decoupling", sim.Timing(1000.0, 1),
                                tuning.PlantError(), [0.0], [0.0], max_cells=5)
    assert cov.coverage == "samples" and not cov.proven and np.isnan(cov.margin)


def test_the_evidence_includes_every_corner_of_the_box_times_every_vertex_of_the_parameter_set(stiff_2r):
    robot, gains, region = stiff_2r
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.99, 1.01))
    ev = imp.implemented_samples(robot, gains, "decoupling", TIMING, error, region.q_min, region.q_max, qs=None,
                                 starts=0)
    assert ev.points == 5 * 5                      # (centre + 4 corners) × (centre + 4 vertices of the K scales)
    assert ev.margin < 0 and np.allclose(ev.worst_q, [0.9, 0.6]) and ev.worst_theta[:2] in ([0.99, 0.99],
                                                                                             [1.01, 1.01],
                                                                                             [0.99, 1.01],
                                                                                             [1.01, 0.99])


@pytest.mark.parametrize("seed", [0, 1])
def test_the_robust_lyapunov_matrix_decreases_at_every_sampled_vertex(seed):
    """The SDP's P (Kronecker form of AᵀPA) satisfies ρ²P − AᵀPA ⪰ I at each of the loops it is given, for
    non-normal loops where AᵀPA and APAᵀ differ (a transposed Kronecker factor would give the latter)."""
    rng = np.random.default_rng(seed)
    base = np.diag([0.9, 0.8, 0.5, 0.3]) + np.triu(rng.normal(0.0, 0.6, (4, 4)), 1)
    points = [base + 0.02 * rng.normal(size=(4, 4)) for _ in range(4)]
    bound = 0.25 * min(1.0 - max(abs(np.linalg.eigvals(A))) for A in points)
    P = imp._robust_lyapunov(points, bound, TIMING)
    assert P is not None
    rho2 = (1.0 - bound) ** 2
    for A in points:
        assert np.linalg.eigvalsh(rho2 * P - A.T @ P @ A).min() >= 1.0 - 1e-6
    assert np.linalg.eigvalsh(P).min() >= 1.0 - 1e-6
    # the wrong product would not do: for these loops APAᵀ ≠ AᵀPA
    assert max(np.abs(A @ P @ A.T - A.T @ P @ A).max() for A in points) > 1e-2 * np.abs(P).max()


def test_progress_reports_the_proven_share_of_the_set_points_and_parameters():
    joint = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    error = tuning.PlantError(stiffness_scale=tuning.Interval(0.95, 1.05))
    calls = []
    cov = imp.cover_implemented(joint, table1_gains(wq_hz=70.0), "decoupling", SAMPLED, error, [-0.5], [0.7],
                                max_cells=400, progress=lambda *a: calls.append(a))
    assert cov.coverage == "box" and cov.evaluated >= 3
    shares = [done for stage, done, total in calls if stage == "implemented-proven" and total == 1_000_000]
    assert len(shares) == cov.evaluated and shares == sorted(shares) and shares[0] < 1_000_000
    assert shares[-1] == 1_000_000                  # the proven cells are the whole of the set points × parameters
