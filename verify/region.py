"""Sampling a joint-space box: Jacobian, inertia and the per-sample LMI data (docs/theory.md §4 items 3-4)."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.stats import qmc

from flexcert.sim import GainSet, InputError, RobotModel

from .packed import SymmetricBatch, packed_size
from .spectra import sample_pass

__all__ = ["Region", "Box", "RegionSamples", "region_bounds", "sample_region", "evaluate_chunk", "evaluate_samples", "lmi_blocks",
           "rest_rates", "CHUNK_FIELDS"]


@runtime_checkable
class Region(Protocol):
    """A set R of joint configurations that a verdict is about (docs/architecture.md, "Regions").

    The sampled stages (the LMI's samples, the evidence) draw their configurations from the region itself:
    :meth:`fixed_points` and :meth:`sample_points`, every one of them inside :meth:`bounds` and :meth:`contains`
    (checked: a point outside is an input error). The rigorous stages (the coverage between samples, the region
    of attraction, the implemented loop's proof) work on :meth:`bounds`, the smallest box that contains the region.
    The guarantees are about that box: it is the R they name, and the certificate records it as ``region.box``.
    :class:`Box` is the first region; another shape is one class with these members.
    """

    samples: int
    seed: int

    @property
    def n(self) -> int: ...

    def bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    def fixed_points(self) -> np.ndarray: ...

    def sample_points(self, chunk: int) -> Iterator[np.ndarray]: ...

    def contains(self, qs) -> np.ndarray: ...

    def to_dict(self) -> dict: ...


@dataclass
class Box:
    """The box ``q_min ≤ q ≤ q_max`` in joint space, a :class:`Region`.

    Parameters
    ----------
    q_min, q_max : array_like (n,)
    samples : int
        Number of low-discrepancy (scrambled Sobol) samples, in addition to
        the 2ⁿ corners and the centre.
    seed : int
    """

    q_min: np.ndarray
    q_max: np.ndarray
    samples: int = 2000
    seed: int = 0

    def __post_init__(self):
        self.q_min = np.asarray(self.q_min, dtype=float).reshape(-1)
        self.q_max = np.asarray(self.q_max, dtype=float).reshape(-1)
        if self.q_min.shape != self.q_max.shape:
            raise InputError("q_max", f"expected {self.q_min.size} numbers like q_min, got {self.q_max.size}")
        if not (np.all(np.isfinite(self.q_min)) and np.all(np.isfinite(self.q_max))):
            raise InputError("q_min", "expected finite numbers")
        if np.any(self.q_max < self.q_min):
            raise InputError("q_max", "expected q_max >= q_min in every joint")
        if not isinstance(self.samples, (int, np.integer)) or self.samples < 1:
            raise InputError("samples", "expected a positive integer")
        self.samples = int(self.samples)

    @property
    def n(self) -> int:
        return self.q_min.size

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box itself."""
        return self.q_min, self.q_max

    def contains(self, qs) -> np.ndarray:
        """Whether each configuration of ``qs`` (..., n) lies in the box."""
        qs = np.asarray(qs, dtype=float)
        return np.all((qs >= self.q_min) & (qs <= self.q_max), axis=-1)

    def fixed_points(self) -> np.ndarray:
        """The centre and (up to 10 joints) the 2ⁿ corners of the box, without repeats."""
        lo, hi = self.q_min, self.q_max
        fixed = [0.5 * (lo + hi)]
        if self.n <= 10:
            fixed += [np.where(np.array(c, dtype=bool), hi, lo) for c in itertools.product((0, 1), repeat=self.n)]
        return np.unique(np.array(fixed), axis=0)

    def sample_points(self, chunk: int = 4096) -> Iterator[np.ndarray]:
        """``samples`` scrambled Sobol points of the box, in chunks of at most ``chunk``."""
        lo, hi = self.q_min, self.q_max
        sobol = qmc.Sobol(d=self.n, scramble=True, seed=self.seed)
        left = self.samples
        while left > 0:
            m = min(chunk, left)
            with warnings.catch_warnings():  # the last chunk need not be a power of two
                warnings.simplefilter("ignore", UserWarning)
                pts = sobol.random(m)
            yield lo + pts * (hi - lo)          # a zero-width range is a fixed coordinate
            left -= m

    def to_dict(self) -> dict:
        return {"q_min": self.q_min.tolist(), "q_max": self.q_max.tolist(), "samples": self.samples, "seed": self.seed}


def region_bounds(region: Region, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The region's bounds, checked: two arrays of ``n`` finite numbers with ``lo ≤ hi`` (an
    :class:`~flexcert.sim.InputError` naming ``region`` otherwise)."""
    if region.n != n:
        raise InputError("region", f"expected a region of {n} joints (one per joint), got {region.n}")
    try:
        lo, hi = (np.asarray(b, dtype=float) for b in region.bounds())
    except (TypeError, ValueError):
        raise InputError("region", "its bounds() are not two arrays of numbers") from None
    if lo.shape != (n,) or hi.shape != (n,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) \
            or np.any(hi < lo):
        raise InputError("region", f"its bounds() are not two arrays of {n} finite numbers with lower ≤ upper")
    return lo, hi


def sample_region(region: Region, chunk: int = 4096):
    """Yield chunks of configurations: the region's fixed points (a box's centre and corners), then its samples."""
    yield region.fixed_points()
    yield from region.sample_points(chunk)


@dataclass
class RegionSamples:
    """Per-sample data over a region.

    Attributes
    ----------
    q : ndarray (N, n)
    S : SymmetricBatch (N, n, n)
        ``2 Jᵀ D_d J`` at each sample (the data of the LMI), kept as lower triangles; ``S[i]`` is a full matrix.
    sigma_min : ndarray (N,)
        Smallest singular value of J.
    J_norm : ndarray (N,)
        ``‖J‖₂``.
    lam_min, lam_max : float
        Bounds of the eigenvalues of Λ = J⁻ᵀMJ⁻¹ over the samples: the smallest λ_min(Λ) and the largest λ_max(Λ)
        (inf where a J is singular).
    chart_margin : ndarray (N,)
        ``|cos β|`` for a ZYX Euler task (distance to the Euler singularity), else 1.
    rest_rate_norm : ndarray (N,)
        ``‖X‖_F`` of ``X = JᵀD_dJ M⁻¹``: a start at rest on the target with torque error z₀ has ``ż(0) = X z₀``
        (DESIGN §6, γ at rest; X itself is evaluated again where it is needed, :func:`rest_rates`). NaN where M is
        not positive definite.
    """

    q: np.ndarray
    S: SymmetricBatch
    sigma_min: np.ndarray
    J_norm: np.ndarray
    lam_min: float
    lam_max: float
    chart_margin: np.ndarray
    rest_rate_norm: np.ndarray | None = None
    evaluations: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.S, SymmetricBatch):
            self.S = SymmetricBatch.from_full(self.S)

    @property
    def count(self) -> int:
        return self.q.shape[0]

    def subset(self, keep) -> "RegionSamples":
        """The samples ``keep`` (the LMI data); the inertia bounds stay those of all samples."""
        return RegionSamples(self.q[keep], self.S.take(keep), self.sigma_min[keep], self.J_norm[keep], self.lam_min,
                             self.lam_max, self.chart_margin[keep],
                             None if self.rest_rate_norm is None else self.rest_rate_norm[keep], self.evaluations,
                             dict(self.extra))


#: fields of one evaluated chunk: per sample, except the Λ bounds (the chunk's extremes)
CHUNK_FIELDS = ("q", "S", "sigma_min", "J_norm", "lam_min", "lam_max", "chart", "X_norm")


def evaluate_chunk(robot: RobotModel, gains: GainSet, qs: np.ndarray) -> dict:
    """The per-sample data at the configurations ``qs`` (N, n): one independent, picklable unit of work.

    Returns a dict with the keys :data:`CHUNK_FIELDS`: ``S = 2JᵀD_dJ`` as packed lower triangles (N, n(n+1)/2),
    σ_min(J) and ‖J‖₂ (square roots of the extreme eigenvalues of JᵀJ), the chunk's eigenvalue bounds of
    Λ = J⁻ᵀMJ⁻¹ (floats; inf where a J is singular), the distance to the task chart's singularity and
    ``‖X‖_F`` of ``X = JᵀD_dJM⁻¹``. J and M come in one pass (:meth:`~flexcert.sim.FlexiblePlant.kinematics_mass_batch`).
    """
    qs = np.asarray(qs, dtype=float)
    xs, Js, Ms = robot.kinematics_mass_batch(qs)
    S, ev_J, ev, X_norm = sample_pass(Js, Ms, gains.damping_batch(qs))
    lam_min = 1.0 / ev[1] if ev[1] > 0 else np.inf        # eig(Λ) = 1 / eig(J M⁻¹ Jᵀ)
    lam_max = 1.0 / ev[0] if ev[0] > 0 else np.inf
    return {"q": qs, "S": S, "sigma_min": np.sqrt(np.maximum(ev_J[:, 0], 0.0)), "J_norm": np.sqrt(ev_J[:, 1]),
            "lam_min": float(lam_min), "lam_max": float(lam_max), "chart": robot.task_map.chart_margin(xs),
            "X_norm": X_norm}


def lmi_blocks(Js: np.ndarray, Ds: np.ndarray) -> np.ndarray:
    """``S = 2JᵀD_dJ`` per sample, the data of the LMI: ``Js`` (N, m, n), ``Ds`` (m, m) or (N, m, m)."""
    return 2.0 * (np.swapaxes(Js, 1, 2) @ (Ds @ Js))


def rest_rates(robot: RobotModel, gains: GainSet, qs: np.ndarray) -> np.ndarray:
    """``X = JᵀD_dJM⁻¹`` (N, n, n) at the configurations ``qs`` (N, n), from the same J, M as the region pass; NaN
    where M is not positive definite (its Cholesky factor fails), as in the pass's ‖X‖_F."""
    qs = np.asarray(qs, dtype=float)
    _, Js, Ms = robot.kinematics_mass_batch(qs)
    Ms = np.array(Ms, dtype=float)
    S = lmi_blocks(Js, gains.damping_batch(qs))
    definite = np.ones(len(Ms), dtype=bool)
    try:
        np.linalg.cholesky(Ms)
    except np.linalg.LinAlgError:                          # find which (rare): one factorization each
        for i, M in enumerate(Ms):
            try:
                np.linalg.cholesky(M)
            except np.linalg.LinAlgError:
                definite[i] = False
        Ms[~definite] = np.eye(Ms.shape[1])
    X = 0.5 * np.swapaxes(np.linalg.solve(Ms, S), 1, 2)      # X = ½SM⁻¹ = (½M⁻¹S)ᵀ
    X[~definite] = np.nan
    return X


def evaluate_samples(robot: RobotModel, gains: GainSet, region: Region, chunk: int = 4096,
                     progress=None) -> RegionSamples:
    """J, σ_min(J), Λ bounds, ``S = 2JᵀD_dJ`` and ‖X‖_F at every sample of the region, chunk by chunk.

    Each chunk of :func:`sample_region` is an independent :func:`evaluate_chunk` (so a
    campaign can map them on workers); ``progress(stage, done, total)`` is called after
    each chunk (stage ``"region"``). S is the only per-sample matrix kept, as lower triangles (168 MB at 10⁶
    samples of six joints).
    """
    lo, hi = region_bounds(region, robot.n)
    n = robot.n
    total = len(region.fixed_points()) + region.samples
    # preallocated, so the peak memory is the arrays themselves plus one chunk
    shapes = {"q": (n,), "S": (packed_size(n),)}
    per_sample = [key for key in CHUNK_FIELDS if key not in ("lam_min", "lam_max")]
    out = {key: np.empty((total,) + shapes.get(key, ())) for key in per_sample}
    lam_min, lam_max = np.inf, -np.inf
    done = 0
    for qs in sample_region(region, chunk):
        qs = np.asarray(qs, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != n or done + qs.shape[0] > total:
            raise InputError("region", f"its points are not the {total} configurations of {n} joints it declares "
                                       f"(its fixed points and samples)")
        outside = ~(np.all((qs >= lo) & (qs <= hi), axis=1) & np.asarray(region.contains(qs), dtype=bool))
        if np.any(outside):
            raise InputError("region", f"the point q = {np.round(qs[np.argmax(outside)], 6).tolist()} it gives is "
                                       f"not in the region (its bounds and contains): the guarantees would be "
                                       f"about configurations outside it")
        data = evaluate_chunk(robot, gains, qs)
        for key in per_sample:
            out[key][done:done + qs.shape[0]] = data[key]
        lam_min, lam_max = min(lam_min, data["lam_min"]), max(lam_max, data["lam_max"])
        done += qs.shape[0]
        if progress:
            progress("region", done, total)
    return RegionSamples(out["q"][:done], SymmetricBatch(out["S"][:done], n), out["sigma_min"][:done],
                         out["J_norm"][:done], float(lam_min), float(lam_max), out["chart"][:done],
                         out["X_norm"][:done], evaluations=done)
