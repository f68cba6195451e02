"""Figures: step responses and torque errors (the paper's Figs. 2-4)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["simulation_figure"]


def _series(res, name):
    return np.asarray(res[name] if isinstance(res, dict) else getattr(res, name), dtype=float)


def simulation_figure(results, labels=None):
    """x against x_ideal and the torque error z for each controller.

    Parameters
    ----------
    results : list of SimResult, or of series dicts (``t``, ``x``, ``z``, optional ``x_ideal``)
    labels : list of str, optional
        Controller names (taken from the results by default).

    Returns
    -------
    matplotlib.figure.Figure
    """
    rows = len(results)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 3.2 * rows), squeeze=False, constrained_layout=True)
    for i, res in enumerate(results):
        label = labels[i] if labels else getattr(res, "controller", f"run {i}")
        t = _series(res, "t")
        x = _series(res, "x")
        xi = res.get("x_ideal") if isinstance(res, dict) else res.x_ideal
        ax = axes[i, 0]
        for j in range(x.shape[1]):
            ax.plot(t, x[:, j], lw=1.4, label=f"x{j + 1}" if x.shape[1] > 1 else "x (measured)")
            if xi is not None:
                xi = np.asarray(xi, dtype=float)
                ax.plot(t[: len(xi)], xi[: len(t), j], "k--", lw=1.0, label="ideal (20)" if j == 0 else None)
        ax.set_title(f"{label}: task coordinates vs ideal impedance")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
        z = _series(res, "z")
        ax = axes[i, 1]
        for j in range(z.shape[1]):
            ax.plot(t, z[:, j], lw=1.2, label=f"z{j + 1}")
        ax.set_title(f"{label}: torque error z = τ − τ_d")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("N m")
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    return fig
