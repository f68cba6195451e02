"""The fastest gain set that is proven robust to the robot as implemented (DESIGN §14).

A spec fixes the shape of the impedance (the ratios of its modes' bandwidths, the damping ratios, the torque
loop); :func:`design` searches the common scale of the impedance bandwidths, within a range, for the fastest
gain set whose **full certificate** (:func:`~flexcert.verify.certify`: the continuous certificate over the box
for the decoupling controller, and the implemented loop over the box × the parameter set) holds.

The search is cheap first and rigorous last: a screen (the linearized implemented loop at the box's corners ×
the parameter set's vertices and at sampled set points, :func:`~flexcert.verify.implemented_samples`) finds
the screened limit by bisection; then the certificate decides, from the screened limit down, by bisection
between a proven and a refused bandwidth. Only a certified set is returned; a bandwidth the screen passes and
the proof refuses is recorded in the history, never returned.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from flexcert.sim import GainSet, InputError, RobotModel, require_type

from .certificate import Certificate, certify
from .options import CertifyOptions
from .stages import claimed_set, implemented_box
from .implemented import implemented_samples
from .region import Region

__all__ = ["DesignResult", "DesignWidth", "design", "design_widths", "DESIGN_TOLERANCE", "TORQUE_GRID"]

#: the answer lies within this fraction below the slowest bandwidth refused (by the screen's counterexample or
#: the certificate); the proof starts this half of it below the screened limit, where its cells are few
DESIGN_TOLERANCE = 0.01
_MIN_TOLERANCE = 1e-9
#: grid points of a free torque-loop bandwidth and damping ratio
TORQUE_GRID = (4, 3)
#: the screen's bisection stops at this relative width (at the coarser one on a grid of torque loops, refined for
#: the candidates the certificate is tried on)
_SCREEN_TOLERANCE = 1e-3
_GRID_TOLERANCE = 2e-2
#: set points of the screen besides the box's corners
_SCREEN_SAMPLES = 64


@dataclass
class DesignResult:
    """Outcome of :func:`design`.

    Attributes
    ----------
    success : bool
        A certified gain set was found.
    status : int
        0: found; 1: nothing in the range certifies.
    message : str
    gains : GainSet or None
        The fastest certified set found (None without success).
    certificate : Certificate or None
        Its certificate.
    bandwidth_hz : float or None
        Its fastest impedance mode (the searched scale).
    screen_limit_hz : float or None
        Where the screen puts the limit (evidence, not proof); None when the screen passes the whole range.
    refused_hz : float or None
        The slowest bandwidth above ``bandwidth_hz`` that the proof refused (the answer is within
        :data:`DESIGN_TOLERANCE` of it), None when none was refused.
    history : list of dict
        Every evaluation: ``{"bandwidth_hz", "stage" ("screen" or "proof"), "passed", "detail"}``, with the
        free torque-loop parameters of the candidate.
    elapsed : float
        Seconds.
    torque : dict or None
        The free torque-loop parameters of the answer (``torque_bandwidth_hz``, ``torque_damping_ratio``), None
        when the torque loop is the spec's.
    candidates : list of dict
        One per torque loop of the grid: its parameters, ``screen_limit_hz``, ``screen_refused_hz``,
        ``proof_tried``, ``proven_hz`` and ``refused_hz``.
    """

    success: bool
    status: int
    message: str
    gains: GainSet | None = None
    certificate: Certificate | None = None
    bandwidth_hz: float | None = None
    screen_limit_hz: float | None = None
    refused_hz: float | None = None
    history: list = field(default_factory=list)
    elapsed: float = 0.0
    torque: dict | None = None
    candidates: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"success": self.success, "status": self.status, "message": self.message,
                "gains": None if self.gains is None else self.gains.to_dict(),
                "bandwidth_hz": self.bandwidth_hz, "screen_limit_hz": self.screen_limit_hz,
                "refused_hz": self.refused_hz, "history": list(self.history), "elapsed": self.elapsed,
                "torque": self.torque, "candidates": list(self.candidates),
                "certificate": None if self.certificate is None else self.certificate.to_dict()}


def design(robot: RobotModel, make_gains, bandwidth_range_hz, region: Region | None = None, *,
           torque_bandwidth_range_hz=None, torque_damping_range=None, torque_grid=TORQUE_GRID, progress=None,
           tolerance: float = DESIGN_TOLERANCE, input_sha256: str | None = None, **certify_options) -> DesignResult:
    """The fastest certified gain set of a one-parameter family, or of a coarse grid of them (DESIGN §14).

    Parameters
    ----------
    robot : RobotModel
    make_gains : callable
        ``make_gains(b) -> GainSet``: the spec tuned with its fastest impedance mode at ``b`` Hz (the other
        modes, the damping ratios and the torque loop as the spec says). With a free torque loop it is called
        ``make_gains(b, torque_bandwidth_hz=w, torque_damping_ratio=z)`` (only the free ones are passed).
    bandwidth_range_hz : (float, float)
        The range of ``b`` searched.
    region : Region, optional
        The box of the certificate (as :func:`~flexcert.verify.certify`).
    torque_bandwidth_range_hz, torque_damping_range : (float, float), optional
        Free torque-loop bandwidth (every joint's, Hz) and damping ratio: a coarse grid of ``torque_grid`` points
        (geometric in the bandwidth, uniform in the damping, ends included) is screened, and the certificate is
        tried from the candidate with the highest screened limit down, while one can still beat the best proven
        bandwidth by more than ``tolerance``.
    torque_grid : (int, int)
        Grid points of the torque bandwidth and the damping ratio.
    tolerance : float
        The answer is within this fraction below the slowest refused bandwidth (or is the top of the range) of
        its own torque loop.
    **certify_options
        Those of :func:`~flexcert.verify.certify` (``rate_hz``, ``delay_samples``, ``plant``, ``controller``, ...):
        what "the robot as implemented" is.

    Returns
    -------
    DesignResult
    """
    start = time.perf_counter()
    require_type(robot, RobotModel, "robot")
    if not callable(make_gains):
        raise InputError("make_gains", f"expected a function of the bandwidth returning a GainSet, got "
                                       f"{type(make_gains).__name__}")
    if region is not None:
        require_type(region, Region, "region")
    lo, hi = _bandwidth_range(bandwidth_range_hz, "bandwidth_range_hz")
    if not _MIN_TOLERANCE <= tolerance < 1:      # finer than ~1e-16 the bisection cannot reach it in floats
        raise InputError("tolerance", f"expected a fraction in [{_MIN_TOLERANCE:g}, 1), got {tolerance!r}")
    opts = CertifyOptions(**certify_options)
    history: list = []
    candidates = [_Candidate(torque) for torque in _torque_candidates(torque_bandwidth_range_hz,
                                                                       torque_damping_range, torque_grid)]
    coarse = _SCREEN_TOLERANCE if len(candidates) == 1 else _GRID_TOLERANCE
    for c in candidates:
        c.family = _family(make_gains, c.torque)
        c.screen = _Screen(robot, c.family, region, opts, history, c.torque, starts=0 if len(candidates) > 1 else 3)
        c.screen_limit, c.screen_refused = _screened_limit(c.screen, lo, hi, coarse)
    best = None
    for c in sorted((c for c in candidates if c.screen_limit is not None), key=lambda c: -c.screen_limit):
        if not c.may_beat(best, hi, tolerance):
            continue
        if len(candidates) > 1:           # refine the coarse limit of the one tried, with the local search
            _refine(c, lo, hi)
            if c.screen_limit is None or not c.may_beat(best, hi, tolerance):
                continue
        _prove_family(c, robot, region, history, lo, hi, tolerance, progress, input_sha256, certify_options)
        if c.found is not None and (best is None or c.bandwidth > best.bandwidth):
            best = c
    elapsed = time.perf_counter() - start
    table = [c.to_dict() for c in candidates]
    if best is None:
        return DesignResult(False, 1, _nothing_certifies(candidates, lo, hi, history), history=history,
                            candidates=table, screen_limit_hz=_finite(max(
                                (c.screen_limit for c in candidates if c.screen_limit is not None), default=None)),
                            elapsed=elapsed)
    gains, cert = best.found
    return DesignResult(True, 0, f"the fastest certified impedance bandwidth is {best.bandwidth:.6g} Hz "
                                 f"{_torque_words(best.torque)}({best.bound(tolerance)})", gains, cert,
                        float(best.bandwidth), _finite(best.screen_limit), best.refused, history, elapsed,
                        dict(best.torque) or None, table)


def _torque_candidates(bandwidth_range, damping_range, grid) -> list[dict]:
    """The grid of free torque-loop parameters (``[{}]`` when none is free)."""
    try:
        nb, nz = grid
    except (TypeError, ValueError):
        raise InputError("torque_grid", f"expected two point counts, got {grid!r}") from None
    if not all(isinstance(k, (int, np.integer)) or (isinstance(k, float) and k.is_integer()) for k in (nb, nz)):
        raise InputError("torque_grid", f"expected two whole numbers, got {grid!r}")
    nb, nz = int(nb), int(nz)
    if nb < 1 or nz < 1:
        raise InputError("torque_grid", f"expected counts >= 1, got {grid!r}")
    axes = []
    if bandwidth_range is not None:
        a, b = _bandwidth_range(bandwidth_range, "torque_bandwidth_range_hz", equal=True)
        axes.append([("torque_bandwidth_hz", float(w)) for w in np.geomspace(a, b, nb if b > a else 1)])
    if damping_range is not None:
        a, b = _bandwidth_range(damping_range, "torque_damping_range", equal=True)
        axes.append([("torque_damping_ratio", float(z)) for z in np.linspace(a, b, nz if b > a else 1)])
    return [dict(point) for point in itertools.product(*axes)]


def _family(make_gains, torque: dict):
    return (lambda b: make_gains(b, **torque)) if torque else make_gains


def _torque_words(torque: dict) -> str:
    parts = [f"{torque['torque_bandwidth_hz']:.4g} Hz" if "torque_bandwidth_hz" in torque else "",
             f"ξ_z {torque['torque_damping_ratio']:.3g}" if "torque_damping_ratio" in torque else ""]
    words = ", ".join(p for p in parts if p)
    return f"with the torque loop at {words} " if words else ""


class _Candidate:
    """One torque loop of the grid: its screened limit and, once tried, its proven bandwidth."""

    def __init__(self, torque: dict):
        self.torque, self.family, self.screen = torque, None, None
        self.screen_limit = self.screen_refused = None
        self.found = self.bandwidth = self.refused = None
        self.tried = False

    def may_beat(self, best, hi: float, tolerance: float) -> bool:
        """False when the screen shows the loop unstable at a point of the claim at or below the best proven
        bandwidth × (1 + tolerance): this torque loop cannot improve on it by more than the tolerance."""
        cap = hi if self.screen_refused is None else self.screen_refused
        return best is None or cap > best.bandwidth * (1 + tolerance)

    def bound(self, tolerance: float) -> str:
        if self.refused is not None:
            return f"within {100 * tolerance:g} % of {self.refused:.6g} Hz, which the certificate refuses"
        if self.screen_refused is not None:
            return (f"{100 * (1 - self.bandwidth / self.screen_refused):.2g} % below {self.screen_refused:.6g} Hz, "
                    "where the linearized loop as implemented is unstable at a set point and plant of the claim")
        return "the top of the range"

    def to_dict(self) -> dict:
        return {**self.torque, "screen_limit_hz": _finite(self.screen_limit),
                "screen_refused_hz": _finite(self.screen_refused), "proof_tried": self.tried,
                "proven_hz": None if self.bandwidth is None else float(self.bandwidth), "refused_hz": self.refused}


def _refine(c: _Candidate, lo: float, hi: float) -> None:
    """The screen of a grid point again, with its local search, to :data:`_SCREEN_TOLERANCE`: it may refuse
    where the coarse screen (its corners and samples only) passed."""
    c.screen.starts = 3
    if c.screen_refused is None:
        c.screen_limit, c.screen_refused = _screened_limit(c.screen, lo, hi)
    elif c.screen(c.screen_limit):
        c.screen_limit, c.screen_refused = _bisect(c.screen, c.screen_limit, c.screen_refused, _SCREEN_TOLERANCE)
    else:
        c.screen_limit, c.screen_refused = _screened_limit(c.screen, lo, c.screen_limit)


def _prove_family(c: _Candidate, robot, region, history, lo, hi, tolerance, progress, input_sha256, options):
    """The certificate decides on one candidate: from just below its screened limit down, by bisection between a
    proven and a refused bandwidth (sets ``c.found``, ``c.bandwidth``, ``c.refused``)."""
    c.tried = True

    def prove(b):
        gains = c.family(b)
        cert = certify(robot, gains, region, input_sha256=input_sha256, **options)
        failed = ", ".join(x.name for x in cert.failed) or cert.verdict
        history.append({"bandwidth_hz": float(b), **c.torque, "stage": "proof", "passed": cert.verdict == "certified",
                        "detail": cert.verdict if cert.verdict == "certified" else f"{cert.verdict}: {failed}"})
        if progress:
            progress("design", len(history), 0)
        return (gains, cert) if cert.verdict == "certified" else None

    top = hi if c.screen_limit == math.inf else max(lo, c.screen_limit * (1 - 0.5 * tolerance))
    found = prove(top)
    if found is None:
        refused, low = top, lo
        found = None if top <= lo else prove(low)
        if found is None:
            c.refused = float(low)
            return
        while refused / low - 1 > tolerance:
            mid = math.sqrt(low * refused)
            if not low < mid < refused:        # adjacent floats: a tolerance finer than their spacing
                break
            attempt = prove(mid)
            if attempt is None:
                refused = mid
            else:
                low, found = mid, attempt
        top, c.refused = low, float(refused)
    c.found, c.bandwidth = found, float(top)


def _nothing_certifies(candidates, lo, hi, history) -> str:
    head = f"nothing in [{lo:g}, {hi:g}] Hz certifies"
    if len(candidates) > 1:
        head += f" with any of the {len(candidates)} torque loops of the grid"
    proofs = [h for h in history if h["stage"] == "proof"]
    if not proofs:
        return f"{head}: the screen refuses {lo:g} Hz ({history[-1]['detail']})"
    return f"{head}: the certificate refuses {lo:g} Hz ({proofs[-1]['detail']})"


@dataclass
class DesignWidth:
    """The design repeated with the parameter set widened or narrowed (:func:`design_widths`).

    Attributes
    ----------
    factor : float
        The ``[plant]`` intervals scaled about the model by this factor (1: the set designed for).
    plant : str
        The set in words.
    deviation : dict
        ``{quantity: largest deviation from the model}`` over the set (``%`` for the scales, kg for the payload),
        for the quantities that vary.
    success : bool
    bandwidth_hz, screen_limit_hz, screen_refused_hz, refused_hz : float or None
        As in :class:`DesignResult` (``screen_refused_hz``: the slowest bandwidth the screen refuses, a point
        where the linearized loop as implemented is unstable).
    message : str
    """

    factor: float
    plant: str
    deviation: dict
    success: bool
    bandwidth_hz: float | None
    screen_limit_hz: float | None
    screen_refused_hz: float | None
    refused_hz: float | None
    message: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def design_widths(robot: RobotModel, make_gains, bandwidth_range_hz, region: Region | None = None,
                  factors=(0.0, 0.5, 1.0, 1.5, 2.0), *, torque: dict | None = None, reuse: DesignResult | None = None,
                  progress=None, tolerance: float = DESIGN_TOLERANCE, **certify_options) -> list[DesignWidth]:
    """The fastest certified bandwidth against the width of the parameter set (DESIGN §14): :func:`design`
    with ``plant`` scaled about the model by each factor (:meth:`~flexcert.sim.PlantError.scaled`), the
    torque loop fixed (``torque``: the free parameters :func:`design` chose).

    ``reuse`` is the design at factor 1 (not repeated).
    """
    from flexcert.sim import PlantError

    plant = certify_options.pop("plant", None) or PlantError()
    family = _family(make_gains, torque or {})
    out = []
    for f in factors:
        try:
            f = float(f)
        except (TypeError, ValueError):
            raise InputError("factors", f"expected numbers >= 0, got {f!r}") from None
        if not (math.isfinite(f) and f >= 0):
            raise InputError("factors", f"expected factors >= 0, got {f!r}")
        scaled = plant.scaled(f, robot.n)
        r = reuse if (reuse is not None and f == 1.0) else design(
            robot, family, bandwidth_range_hz, region, progress=progress, tolerance=tolerance, plant=scaled,
            **certify_options)
        c = _chosen(r)
        out.append(DesignWidth(f, scaled.describe(), _deviation(scaled, robot.n), r.success, r.bandwidth_hz,
                               c.get("screen_limit_hz"), c.get("screen_refused_hz"), r.refused_hz, r.message))
    return out


def _chosen(result: DesignResult) -> dict:
    """The candidate of ``result`` whose torque loop was returned (the first without one)."""
    for c in result.candidates:
        if all(c.get(k) == v for k, v in (result.torque or {}).items()):
            return c
    return {}


def _deviation(error, n: int) -> dict:
    """The largest deviation from the model of each varying quantity (% of the model's value, kg for a payload)."""
    out = {}
    for name, (lo, hi) in error.ranges(n).items():
        if np.array_equal(lo, hi) and np.all(lo == (0.0 if name == "payload_mass" else 1.0)):
            continue
        ref = 0.0 if name == "payload_mass" else 1.0
        dev = float(np.max(np.maximum(np.abs(lo - ref), np.abs(hi - ref))))
        out[name] = dev if name == "payload_mass" else 100.0 * dev
    return out


def _finite(value):
    return None if value is None or value == math.inf else float(value)


def _bandwidth_range(value, name: str, equal: bool = False) -> tuple[float, float]:
    if isinstance(value, (str, bytes)):
        raise InputError(name, f"expected [lo, hi], got {value!r}")
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise InputError(name, f"expected [lo, hi], got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo and (lo <= hi if equal else lo < hi)):
        raise InputError(name, f"expected 0 < lo {'<=' if equal else '<'} hi (finite), got [{lo!r}, {hi!r}]")
    return lo, hi


class _Screen:
    """The linearized implemented loop at the box's corners × the parameter set's vertices and at sampled set
    points (evidence): passes where every margin is positive."""

    def __init__(self, robot, make_gains, region, opts: CertifyOptions, history: list, torque: dict, starts: int = 3):
        self.robot, self.make_gains, self.history, self.torque, self.starts = robot, make_gains, history, torque, starts
        self.controller, self.loop, self.region = opts.controller, opts.implemented_loop, region

    def box(self, gains):
        region, global_case = claimed_set(self.robot, gains, self.region)
        lo, hi = implemented_box(self.robot, region, global_case)
        rng = np.random.default_rng(0)
        return lo, hi, rng.uniform(lo, hi, (_SCREEN_SAMPLES, self.robot.n))

    def __call__(self, b: float) -> bool:
        if self.loop is None:     # the continuous loop with the perfect model: the certificate alone decides
            return True
        gains = self.make_gains(b)
        lo, hi, qs = self.box(gains)
        ev = implemented_samples(self.robot, gains, self.controller, *self.loop, lo, hi, qs,
                                 starts=self.starts)
        self.history.append({"bandwidth_hz": float(b), **self.torque, "stage": "screen", "passed": ev.margin > 0,
                             "detail": f"margin {ev.margin:.3g} at q = {np.round(ev.worst_q, 4).tolist()}, "
                                       f"{ev.worst_plant}"})
        return ev.margin > 0


def _screened_limit(screen: _Screen, lo: float, hi: float, tolerance: float = _SCREEN_TOLERANCE):
    """(the largest bandwidth in [lo, hi] the screen passes, the smallest it refuses): (inf, None) when it passes
    all of it, (None, lo) when not even lo; by bisection (the stable band from lo is taken to be an interval: the
    screen is evidence, the proof decides). A refusal is a point where the linearized loop is unstable."""
    if not screen(lo):
        return None, lo
    if screen(hi):
        return math.inf, None
    return _bisect(screen, lo, hi, tolerance)


def _bisect(screen: _Screen, a: float, b: float, tolerance: float):
    """From a passed ``a`` and a refused ``b`` to a relative width ``tolerance``."""
    while b / a - 1 > tolerance:
        mid = math.sqrt(a * b)
        a, b = (mid, b) if screen(mid) else (a, mid)
    return a, b
