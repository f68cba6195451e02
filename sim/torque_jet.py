"""The jets of the desired torque (21) at one state: ``τ_d, τ̇_d, τ̈_d`` and what they used (docs/theory.md §3).

Its own module because three kinds of code make it — the differences of :mod:`flexcert.sim.control`, the
automatic differentiation of :mod:`flexcert.sim.autodiff` and a backend's own ``torque_jet`` — and none of them
should import another to name the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TorqueJet"]


@dataclass
class TorqueJet:
    """``τ_d`` with its time derivatives at one state, and what they used.

    Attributes
    ----------
    tau_d, tau_d_dot, tau_d_ddot : ndarray (n,)
    qddot, qdddot : ndarray (n,)
        ``q̈`` from (1) and its time derivative.
    tau_ext, F_ext : ndarray
        External torque and task force at the state.
    step : float
        Difference step (s) used for ``τ̇_d, τ̈_d`` (0 for exact jets).
    backend : str
        How the jets were computed: ``casadi-compiled`` or ``casadi`` (exact, automatic
        differentiation), ``model`` (the backend's own exact jets) or ``differences``.
    """

    tau_d: np.ndarray
    tau_d_dot: np.ndarray
    tau_d_ddot: np.ndarray
    qddot: np.ndarray
    qdddot: np.ndarray
    tau_ext: np.ndarray
    F_ext: np.ndarray
    step: float
    backend: str = "differences"
