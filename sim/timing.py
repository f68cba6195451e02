"""When the controller acts: continuous time, or sampled data with a zero-order hold and a delay.

:class:`Timing` is the one description of the controller's timing, and
:func:`zero_order_hold` the one discretisation used everywhere (the sampled
torque-loop check now, the sampled-data closed loop later).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["Timing", "zero_order_hold"]


@dataclass(frozen=True)
class Timing:
    """The controller's timing.

    Parameters
    ----------
    rate_hz : float, optional
        Control rate with a zero-order hold; None is continuous time.
    delay_samples : {0, 1}
        Samples between reading the state at ``t_k`` and applying the command
        (1: computed at ``t_k``, applied on ``[t_{k+1}, t_{k+2})``).
    """

    rate_hz: float | None = None
    delay_samples: int = 0

    def __post_init__(self):
        if self.rate_hz is not None and (isinstance(self.rate_hz, bool) or not isinstance(self.rate_hz, (int, float))
                                         or not math.isfinite(self.rate_hz) or self.rate_hz <= 0):
            raise InputError("rate_hz", f"expected a finite number > 0 or None, got {self.rate_hz!r}")
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise InputError("delay_samples", f"expected 0 or 1, got {self.delay_samples!r}")
        if self.rate_hz is None and self.delay_samples:
            raise InputError("delay_samples", "a delay needs a sampled controller (rate_hz)")

    @property
    def continuous(self) -> bool:
        return self.rate_hz is None

    @property
    def period(self) -> float | None:
        """Sampling period ``T = 1/rate_hz`` in seconds (None in continuous time)."""
        return None if self.rate_hz is None else 1.0 / self.rate_hz


def zero_order_hold(A: np.ndarray, B: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Φ, Γ)`` of ``ẋ = Ax + Bu`` with ``u`` held over ``period``: ``Φ = e^{AT}``, ``Γ = ∫₀ᵀ e^{As} ds B``.

    Both blocks of one matrix exponential, ``exp([[A, B], [0, 0]] T) = [[Φ, Γ], [0, I]]`` (scipy.linalg.expm), as
    python-control's ``c2d(..., method="zoh")`` computes them, without importing python-control (1.5 s, with
    matplotlib, in every campaign worker); a test compares the two and a quadrature of the integral.
    """
    from scipy.linalg import expm

    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise InputError("zero_order_hold", f"expected A (n, n) and B (n, m), got {A.shape} and {B.shape}")
    n, m = A.shape[0], B.shape[1]
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n], augmented[:n, n:] = A, B
    E = expm(augmented * float(period))
    return E[:n, :n], E[:n, n:]
