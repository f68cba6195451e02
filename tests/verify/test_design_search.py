"""`verify.design`'s search, attacked (a fresh-context review): a fake screen and a fake certificate drive it
through non-monotone, degenerate and adversarial cases; `check` asserts the contract on every one (only a
certified set is returned, exactly the one proven; the answer within the tolerance of a refusal; nothing left
untried that could beat it)."""

import dataclasses
import importlib
import math
import warnings
from types import SimpleNamespace

import pytest

from flexcert import sim, tuning, verify
from helpers import decode_design_gains, design_family

design_module = importlib.import_module("flexcert.verify.design")
ROBOT = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
REGION = verify.Box([-3.1416], [3.1416], samples=200)
STIFFNESS = tuning.Interval(0.8, 1.2)
IMPLEMENTED = dict(rate_hz=1000.0, delay_samples=1, plant=tuning.PlantError(stiffness_scale=STIFFNESS))
GRID = dict(torque_bandwidth_range_hz=(10.0, 40.0), torque_damping_range=(0.2, 0.8), torque_grid=(2, 2))
A, B, C, D = (10.0, 0.2), (10.0, 0.8), (40.0, 0.2), (40.0, 0.8)


def make(b, torque_bandwidth_hz=18.0, torque_damping_ratio=0.2):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tuning.TuningWarning)
        return design_family(b, torque_bandwidth_hz, torque_damping_ratio)


decode = decode_design_gains


def width(plant):
    if plant is None:
        return 0.0
    lo, hi = plant.ranges(1)["stiffness_scale"]
    return round(float(hi[0] - lo[0]), 9)


def limit(L):
    """A screen margin positive below L."""
    return lambda b, *_: L / b - 1


@pytest.fixture(scope="module")
def base():
    return design_module.certify(ROBOT, make(2.0), REGION)


@pytest.fixture
def fake(monkeypatch, base):
    """state.screen(b, key, starts, width) -> margin; state.proof(b, key, width) -> verdict."""
    state = SimpleNamespace(screen=lambda *a: 1.0, proof=lambda *a: "certified", screens=[], proofs=[],
                            max_proofs=2000)

    def implemented_samples(robot, gains, controller, timing, error, lo, hi, qs, starts=3):
        b, key = decode(gains)
        w = width(error)
        state.screens.append((b, key, starts, w))
        return verify.ImplementedSamples(1, float(state.screen(b, key, starts, w)), [0.0], [1.0], "fake")

    def certify(robot, gains, region=None, **options):
        b, key = decode(gains)
        w = width(options.get("plant"))
        state.proofs.append((b, key, w))
        if len(state.proofs) > state.max_proofs:
            raise RuntimeError(f"more than {state.max_proofs} proofs: the bisection does not terminate")
        verdict = state.proof(b, key, w)
        return dataclasses.replace(base, verdict=verdict, certified=verdict == "certified", gains=gains.to_dict())

    monkeypatch.setattr(design_module, "implemented_samples", implemented_samples)
    monkeypatch.setattr(design_module, "certify", certify)
    return state


def run(lo=5.0, hi=100.0, grid=False, tolerance=verify.DESIGN_TOLERANCE, **kw):
    options = {**IMPLEMENTED, **(GRID if grid else {}), **kw}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tuning.TuningWarning)
        result = verify.design(ROBOT, make, (lo, hi), REGION, tolerance=tolerance, **options)
    check(result, lo, hi, tolerance)
    return result


def check(result, lo, hi, tol):
    """The contract's invariants, on every scenario."""
    if not result.success:
        assert result.status == 1 and result.gains is None and result.certificate is None
        assert result.bandwidth_hz is None
        assert result.message.startswith(f"nothing in [{lo:g}, {hi:g}] Hz certifies")
        return
    assert result.status == 0
    assert result.certificate.verdict == "certified" and result.certificate.certified
    b, key = decode(result.gains)
    assert b == pytest.approx(result.bandwidth_hz, rel=1e-9)
    torque = result.torque or {}
    if "torque_bandwidth_hz" in torque:
        assert key[0] == pytest.approx(torque["torque_bandwidth_hz"])
    if "torque_damping_ratio" in torque:
        assert key[1] == pytest.approx(torque["torque_damping_ratio"])
    assert result.certificate.gains == result.gains.to_dict()
    assert lo <= result.bandwidth_hz <= hi, f"answer {result.bandwidth_hz} outside [{lo}, {hi}]"
    mine = [h for h in result.history if h["stage"] == "proof" and all(h.get(k) == v for k, v in torque.items())]
    assert any(h["passed"] and h["bandwidth_hz"] == result.bandwidth_hz for h in mine)
    refused_above = [h["bandwidth_hz"] for h in mine if not h["passed"] and h["bandwidth_hz"] > result.bandwidth_hz]
    chosen = design_module._chosen(result)
    if result.refused_hz is not None:
        assert result.refused_hz > result.bandwidth_hz, (result.refused_hz, result.bandwidth_hz)
        assert result.refused_hz / result.bandwidth_hz - 1 <= tol
        assert result.refused_hz == min(refused_above)
    else:
        sr = chosen["screen_refused_hz"]
        assert result.bandwidth_hz == hi or (sr is not None and sr / result.bandwidth_hz - 1 <= tol), (
            result.bandwidth_hz, sr)
    # nothing left untried that the screen allows to beat the answer by more than the tolerance
    for c in result.candidates:
        if c["proof_tried"]:
            continue
        cap = hi if c["screen_refused_hz"] is None else c["screen_refused_hz"]
        assert cap <= result.bandwidth_hz * (1 + tol), c


# -- found by the review (fixed) ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tolerance, screen_at", [(0.5, 6.0), (verify.DESIGN_TOLERANCE, 5.01)])
def test_the_answer_is_never_below_the_range(fake, tolerance, screen_at):
    """The screen refuses just above lo: the proof starts at screen_limit·(1 − tol/2) < lo, and that bandwidth
    (outside the searched range) is returned."""
    fake.screen = limit(screen_at)
    result = run(lo=5.0, hi=100.0, tolerance=tolerance)
    assert result.success and result.bandwidth_hz >= 5.0


def test_refused_is_never_below_the_answer(fake):
    """Non-monotone certificate (refuses just below lo, proves lo): the start point below lo is refused, lo is
    proven and returned with refused_hz < bandwidth_hz."""
    fake.screen = limit(5.5)
    fake.proof = lambda b, *_: "certified" if b >= 5.0 else "not-certified"
    result = run(lo=5.0, hi=100.0, tolerance=0.5)
    assert result.success
    assert result.refused_hz is None or result.refused_hz > result.bandwidth_hz


@pytest.mark.parametrize("tolerance", [1e-16, 1e-17])
def test_a_tolerance_finer_than_floats_resolve_is_refused(fake, tolerance):
    """Below the float spacing the proof's bisection could not reach the tolerance its message would claim."""
    with pytest.raises(sim.InputError, match="expected a fraction in \\[1e-09, 1\\)") as info:
        run(tolerance=tolerance)
    assert info.value.field == "tolerance"


def test_the_finest_tolerance_terminates_within_it(fake):
    fake.screen = lambda *a: 1.0                      # screen passes all: top = hi is refused
    fake.proof = lambda b, *_: "certified" if b <= 40.0 else "not-certified"
    result = run(tolerance=1e-9)
    assert result.success and 40.0 * (1 - 1e-9) <= result.bandwidth_hz <= 40.0 < result.refused_hz


def test_a_string_is_not_a_bandwidth_range(fake):
    with pytest.raises(sim.InputError, match="expected") as info:
        verify.design(ROBOT, make, "15", REGION, **IMPLEMENTED)      # accepted as (1, 5) Hz
    assert info.value.field == "bandwidth_range_hz"


def test_a_bad_width_factor_is_an_input_error(fake):
    with pytest.raises(sim.InputError, match="expected") as info:
        verify.design_widths(ROBOT, make, (5.0, 100.0), REGION, factors=("wide",), **IMPLEMENTED)
    assert info.value.field == "factors"


# -- scenarios (all invariants of point 1/2 checked in run) ----------------------------------------------------

def test_everything_certifies_gives_the_top_of_the_range(fake):
    """kills: `_screened_limit` returning (hi, None) instead of (inf, None), or top = hi·(1 − tol/2)."""
    result = run(lo=5.0, hi=100.0)
    assert result.bandwidth_hz == 100.0 and result.refused_hz is None and result.screen_limit_hz is None
    assert "the top of the range" in result.message


def test_a_single_torque_loop_is_screened_with_the_local_search_to_the_fine_tolerance(fake):
    """kills: starts=0 for a single candidate; the coarse 2 % tolerance for a single candidate."""
    fake.screen = lambda b, key, starts, w: (45.0 if starts else 60.0) / b - 1
    result = run(lo=5.0, hi=100.0)
    assert {s for _, _, s, _ in fake.screens} == {3}
    assert result.screen_limit_hz <= 45.0 < result.bandwidth_hz / 0.995 * 1.001 + 1e-9
    assert result.candidates[0]["screen_refused_hz"] / result.screen_limit_hz - 1 <= 1e-3
    assert 45.0 * (1 - 1e-3) * (1 - 0.005) <= result.bandwidth_hz < 45.0


def test_samples_only_is_not_certified(fake):
    """kills: accepting any verdict but "not-certified" (cert.verdict != "not-certified")."""
    fake.proof = lambda b, *_: "certified" if b <= 40.0 else "samples-only"
    result = run()
    assert result.bandwidth_hz <= 40.0 and result.refused_hz > 40.0


def test_non_monotone_proof(fake):
    """Proven on [lo, 20] ∪ [30, 35]: the bisection may settle at either edge, never on a refused point."""
    fake.proof = lambda b, *_: "certified" if b <= 20.0 or 30.0 <= b <= 35.0 else "not-certified"
    result = run()
    assert result.bandwidth_hz <= 20.0 or 30.0 <= result.bandwidth_hz <= 35.0


def test_screen_passes_where_the_proof_fails_everywhere(fake):
    fake.screen = limit(60.0)
    fake.proof = lambda *a: "not-certified"
    result = run()
    assert not result.success and "the certificate refuses 5 Hz" in result.message
    result = run(grid=True)
    assert not result.success and "torque loops of the grid" in result.message


def test_proof_refuses_exactly_at_its_start(fake):
    fake.screen = limit(50.0)
    starts = []

    def proof(b, *_):
        if not starts:
            starts.append(b)
        return "certified" if b < starts[0] else "not-certified"

    fake.proof = proof
    result = run()
    assert result.refused_hz == pytest.approx(starts[0], rel=1e-12)


@pytest.mark.parametrize("tolerance", [1e-9, 0.3, 0.99])
def test_extreme_tolerances(fake, tolerance):
    fake.screen = limit(60.0)
    fake.proof = lambda b, *_: "certified" if b <= 40.0 else "not-certified"
    run(tolerance=tolerance)


def test_a_refinement_that_drops_a_candidate_does_not_stop_the_search(fake):
    """A proven to 50; B's coarse screen 58 drops to 40 when refined; C (screen 55, proven to 55) must still be
    tried. kills: `continue` -> `break` after the refinement."""
    screens = {A: 60.0, B: 58.0, C: 55.0, D: 30.0}
    proofs = {A: 50.0, B: 40.0, C: 55.0, D: 30.0}
    fake.screen = lambda b, key, starts, w: (40.0 if key == B and starts else screens[key]) / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= proofs[key] else "not-certified"
    result = run(grid=True)
    assert result.torque == {"torque_bandwidth_hz": C[0], "torque_damping_ratio": C[1]}
    assert result.bandwidth_hz >= 55.0 * (1 - 1e-3) * (1 - 0.005)


def test_equal_screened_limits(fake):
    screens = {A: 50.0, B: 50.0, C: 50.0, D: 50.0}
    proofs = {A: 30.0, B: 45.0, C: 49.0, D: 20.0}
    fake.screen = lambda b, key, starts, w: screens[key] / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= proofs[key] else "not-certified"
    result = run(grid=True)
    assert result.torque == {"torque_bandwidth_hz": C[0], "torque_damping_ratio": C[1]}


def test_a_screen_that_passes_the_whole_range_for_one_candidate(fake):
    screens = {A: math.inf, B: 60.0, C: 20.0, D: math.inf}
    proofs = {A: 40.0, B: 60.0, C: 20.0, D: 10.0}
    fake.screen = lambda b, key, starts, w: screens[key] / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= proofs[key] else "not-certified"
    result = run(grid=True)
    assert result.torque == {"torque_bandwidth_hz": B[0], "torque_damping_ratio": B[1]}
    tried = {(c["torque_bandwidth_hz"], c["torque_damping_ratio"]) for c in result.candidates if c["proof_tried"]}
    assert tried == {A, B, D}       # the screen lets A and D reach the top of the range; C cannot beat 59 Hz


def test_a_refined_screen_that_passes_the_whole_range(fake):
    fake.screen = lambda b, key, starts, w: 1.0 if key == A else -1.0
    result = run(grid=True)
    assert result.bandwidth_hz == 100.0 and result.torque == {"torque_bandwidth_hz": A[0], "torque_damping_ratio": A[1]}


def test_a_refined_screen_that_refuses_lo(fake):
    fake.screen = lambda b, key, starts, w: -1.0 if starts else 1.0
    result = run(grid=True)
    assert not result.success and "the screen refuses 5 Hz" in result.message and not fake.proofs


def test_degenerate_torque_ranges(fake):
    fake.screen = limit(60.0)
    fake.proof = lambda b, *_: "certified" if b <= 40.0 else "not-certified"
    result = run(torque_bandwidth_range_hz=(18.0, 18.0), torque_damping_range=(0.2, 0.2), torque_grid=(5, 5))
    assert len(result.candidates) == 1 and {s for *_, s, _ in fake.screens} == {3}


# -- design_widths ---------------------------------------------------------------------------------------------

def _widths_fake(fake):
    """The screen and the proof limits narrow with the stiffness interval's width w (0.4 at factor 1)."""
    fake.screen = lambda b, key, starts, w: (60.0 - 50.0 * w) / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= 59.0 - 50.0 * w else "not-certified"


@pytest.mark.parametrize("factors", [(0.0,), (1.0,), (0.0, 1.0, 2.0)])
@pytest.mark.parametrize("with_reuse", [False, True])
def test_design_widths(fake, factors, with_reuse):
    """kills: the reuse taken for every factor; the unscaled plant passed to design; factor 0 refused."""
    _widths_fake(fake)
    reuse = run() if with_reuse else None
    out = verify.design_widths(ROBOT, make, (5.0, 100.0), REGION, factors, reuse=reuse, **IMPLEMENTED)
    assert [w.factor for w in out] == list(factors)
    for w in out:
        width_ = 0.4 * w.factor
        assert w.success and (59.0 - 50.0 * width_) * 0.99 <= w.bandwidth_hz <= 59.0 - 50.0 * width_, w
        assert w.screen_limit_hz <= 60.0 - 50.0 * width_ < w.screen_refused_hz
        if w.factor == 1.0 and reuse is not None:
            assert w.bandwidth_hz == reuse.bandwidth_hz
    assert out[0].deviation == ({} if factors[0] == 0 else {"stiffness_scale": pytest.approx(20.0)})


def test_design_widths_reuses_a_grid_design(fake):
    _widths_fake(fake)
    reuse = run(grid=True)
    out = verify.design_widths(ROBOT, make, (5.0, 100.0), REGION, (0.0, 1.0), torque=reuse.torque, reuse=reuse,
                               **IMPLEMENTED)
    assert out[1].bandwidth_hz == reuse.bandwidth_hz
    assert out[1].screen_refused_hz == design_module._chosen(reuse)["screen_refused_hz"]
    assert {k for _, k, w in fake.proofs if w == 0.0} == {(reuse.torque["torque_bandwidth_hz"],
                                                         reuse.torque["torque_damping_ratio"])}


# -- inputs ----------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [(5.0, 5.0), (5.0, math.inf), (math.nan, 5.0)])
def test_a_degenerate_bandwidth_range_is_an_input_error(fake, value):
    """kills: `lo <= hi` accepted for the searched range (equal=True everywhere)."""
    with pytest.raises(sim.InputError, match="expected") as info:
        verify.design(ROBOT, make, value, REGION, **IMPLEMENTED)
    assert info.value.field == "bandwidth_range_hz"


@pytest.mark.parametrize("tolerance", [0.0, 1.0, -0.1, math.nan])
def test_a_tolerance_outside_0_1_is_an_input_error(fake, tolerance):
    with pytest.raises(sim.InputError, match="expected") as info:
        verify.design(ROBOT, make, (5.0, 100.0), REGION, tolerance=tolerance, **IMPLEMENTED)
    assert info.value.field == "tolerance"


@pytest.mark.parametrize("factors", [(-0.5,), (math.inf,), (math.nan,)])
def test_a_negative_width_factor_is_an_input_error(fake, factors):
    with pytest.raises(sim.InputError, match="expected") as info:
        verify.design_widths(ROBOT, make, (5.0, 100.0), REGION, factors, **IMPLEMENTED)
    assert info.value.field == "factors"


def test_the_answer_of_a_grid_reports_its_own_refusal(fake):
    """The best candidate is not the last one tried: refused_hz is its own. kills: `best.refused` -> `c.refused`,
    `best.screen_limit` -> `c.screen_limit`."""
    screens = {A: 60.0, B: 58.0, C: 20.0, D: 10.0}
    proofs = {A: 50.0, B: 40.0, C: 20.0, D: 10.0}
    fake.screen = lambda b, key, starts, w: screens[key] / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= proofs[key] else "not-certified"
    result = run(grid=True)
    assert result.torque == {"torque_bandwidth_hz": A[0], "torque_damping_ratio": A[1]}
    assert 50.0 < result.refused_hz <= 50.0 * 1.01 and 59.0 < result.screen_limit_hz <= 60.0


def test_a_candidate_whose_screen_refusal_allows_beating_the_best_is_tried(fake):
    """A (screen 80 Hz) is proven to 39.40 Hz; B's coarse screen passes 39.67 and refuses 40.14 Hz (> 39.40 × 1.01):
    B may beat A by more than the tolerance and must be tried (it reaches 39.8 Hz). kills: may_beat comparing the
    coarse screened limit instead of the screen's refusal."""
    screens = {A: 80.0, B: 40.0, C: 10.0, D: 10.0}
    proofs = {A: 39.5, B: 100.0, C: 10.0, D: 10.0}
    fake.screen = lambda b, key, starts, w: screens[key] / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= proofs[key] else "not-certified"
    result = run(grid=True)
    assert result.torque == {"torque_bandwidth_hz": B[0], "torque_damping_ratio": B[1]}
    assert result.bandwidth_hz > 39.7


def test_a_candidate_that_cannot_beat_the_best_by_the_tolerance_is_not_tried(fake):
    """(cost, not soundness) A is proven to 49.98 Hz; B's screen refuses 50.14 Hz < 49.98 × 1.01: not tried.
    kills: may_beat without the tolerance."""
    screens = {A: 80.0, B: 49.8, C: 10.0, D: 10.0}
    proofs = {A: 50.0, B: 100.0, C: 10.0, D: 10.0}
    fake.screen = lambda b, key, starts, w: screens[key] / b - 1
    fake.proof = lambda b, key, w: "certified" if b <= proofs[key] else "not-certified"
    result = run(grid=True)
    assert result.torque == {"torque_bandwidth_hz": A[0], "torque_damping_ratio": A[1]}
    tried = {(c["torque_bandwidth_hz"], c["torque_damping_ratio"]) for c in result.candidates if c["proof_tried"]}
    assert tried == {A}
    assert not [s for _, key, s, _ in fake.screens if key == B and s == 3]     # not even refined
