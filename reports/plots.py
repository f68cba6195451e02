"""Figures: step responses and torque errors (the paper's Figs. 2-4)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexcert.sim.task import unwrap_angles  # noqa: E402

__all__ = ["simulation_figure", "stability_map_figure", "design_width_figure"]


def _series(res, name):
    return np.asarray(res[name] if isinstance(res, dict) else getattr(res, name), dtype=float)


def _circle_coordinates(res, angular, wrapped) -> list[int]:
    """The coordinates to unwrap: ``wrapped`` if given, else the result's own ``wrapped_angles``, else ``angular``."""
    if wrapped is not None:
        return list(wrapped)
    own = getattr(res, "wrapped_angles", None)
    return list(own) if own is not None else sorted(angular)


def _plotted_trajectories(res, wrapped):
    """``(x, x_ideal)`` as plotted: angles continuous along time, x_ideal on the branch of x's first sample."""
    x = _series(res, "x")
    xi = res.get("x_ideal") if isinstance(res, dict) else res.x_ideal
    xi = None if xi is None else np.asarray(xi, dtype=float)
    if not wrapped:
        return x, xi
    x = unwrap_angles(x, wrapped)
    if xi is not None and len(xi):
        xi = unwrap_angles(xi, wrapped, reference=x[0])
    return x, xi


def simulation_figure(results, labels=None, angular=None, diverged=None, wrapped=None):
    """x against x_ideal and the torque error z for each controller.

    Positions (m) and angles (rad) go on separate axes; a divergence is marked
    where the simulation stopped. Angles are plotted continuous along time (unwrapped, so a pose
    near ±π does not jump by 2π), the ideal trajectory on the branch of x.

    Parameters
    ----------
    results : list of SimResult, or of series dicts (``t``, ``x``, ``z``, optional ``x_ideal``)
    labels : list of str, optional
        Controller names (taken from the results by default).
    angular : sequence of int, optional
        Task coordinates that are angles (default: none for a Cartesian result, all otherwise unknown: none).
    diverged : list of bool, optional
        Whether each run diverged (taken from the results by default).
    wrapped : sequence of int, optional
        Task coordinates that are angles on the circle, unwrapped before plotting (default: a
        SimResult's ``wrapped_angles``; for series dicts, ``angular``). Joint angles (a joint-space
        task) are plotted as they are: pass ``wrapped=[]``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    angular = set(angular or [])
    rows = len(results)
    m = _series(results[0], "x").shape[1]
    groups = [(idx, unit) for idx, unit in (([j for j in range(m) if j not in angular], "m"),
                                            ([j for j in range(m) if j in angular], "rad")) if idx]
    cols = len(groups) + 1
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False, constrained_layout=True)
    for i, res in enumerate(results):
        label = labels[i] if labels else getattr(res, "controller", f"run {i}")
        gone = diverged[i] if diverged is not None else bool(getattr(res, "diverged", False))
        t = _series(res, "t")
        x, xi = _plotted_trajectories(res, _circle_coordinates(res, angular, wrapped))
        for col, (idx, unit) in enumerate(groups):
            ax = axes[i, col]
            for j in idx:
                ax.plot(t, x[:, j], lw=1.4, label=f"$x_{j + 1}$")
                if xi is not None:
                    ax.plot(t[: len(xi)], xi[: len(t), j], "k--", lw=1.0, label="ideal (20)" if j == idx[0] else None)
            kind = "position" if unit == "m" else ("angle" if angular != set(range(m)) else "joint angle")
            ax.set_title(f"{label}: {kind} vs ideal impedance", fontsize=9)
            ax.set_ylabel(f"x [{unit}]")
        z = _series(res, "z")
        ax = axes[i, cols - 1]
        for j in range(z.shape[1]):
            ax.plot(t, z[:, j], lw=1.2, label=f"$z_{j + 1}$")
        ax.set_title(f"{label}: torque error z = τ − τ_d", fontsize=9)
        ax.set_ylabel("z [N m]")
        for ax in axes[i]:
            ax.set_xlabel("t [s]")
            if gone:
                ax.axvline(t[-1], color="#b3261e", lw=1.2, ls="-.", label=f"diverged at t = {t[-1]:.3f} s")
            ax.legend(fontsize=7, loc="best")
            ax.grid(alpha=0.3)
    return fig


def _mark_gains(ax, maps: dict, key: str) -> None:
    """The gains' own point on a map: a dotted line at their bandwidth (``maps["gains_bandwidth_hz"]``) and a star
    at their control rate (``gains_rate_hz``, the rate map; none in continuous time) or at the model's stiffness
    (the stiffness map)."""
    b = maps.get("gains_bandwidth_hz")
    if b is None:
        return
    ax.axvline(b, color="k", linestyle=":", linewidth=1)
    y = maps.get("gains_rate_hz") if key == "by_rate" else 1.0
    if y is not None:
        ax.plot([b], [y], marker="*", markersize=11, color="#ffd400", markeredgecolor="k", linestyle="none",
                label="these gains")


def stability_map_figure(maps: dict):
    """Stable (blue) and unstable (red) regions of both controllers: impedance bandwidth × control rate,
    and impedance bandwidth × stiffness error, from :func:`flexcert.tuning.stability_maps` (DESIGN §7), with the
    gains' own point when ``maps`` names it (``gains_bandwidth_hz``, ``gains_rate_hz``: a dotted line and a star).

    Returns
    -------
    matplotlib.figure.Figure
    """
    bw = np.asarray(maps["bandwidth_hz"])
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.5), sharex=True, constrained_layout=True)
    for col, controller in enumerate(("singular-perturbation", "decoupling")):
        for row, (key, ylab, y) in enumerate((("by_rate", f"control rate (Hz), delay {maps['delay_samples']}",
                                               maps["rate_hz"]),
                                              ("by_stiffness", f"true / model joint stiffness ({maps['timing']})",
                                               maps["stiffness_scale"]))):
            ax = axes[row, col]
            M = np.asarray(maps["maps"][controller][key])
            stable = (M > 0).astype(float)
            ax.contourf(bw, y, stable, levels=[-0.5, 0.5, 1.5], colors=["#f4b6b6", "#b6d4f4"])
            ax.contour(bw, y, M, levels=[0.0], colors="k", linewidths=1.2)
            ax.set_xscale("log")
            if key == "by_rate":
                ax.set_yscale("log")
            _mark_gains(ax, maps, key)
            ax.set_title(f"{controller}: {'rate' if key == 'by_rate' else 'stiffness error'}", fontsize=10)
            ax.set_ylabel(ylab, fontsize=9)
            if row == 1:
                ax.set_xlabel("impedance bandwidth (Hz)")
    fig.suptitle("Linearized loop as implemented: stable (blue) / unstable (red)", fontsize=11)
    return fig


_QUANTITY = {"stiffness_scale": "joint stiffness", "motor_inertia_scale": "motor inertia",
             "link_mass_scale": "link masses", "payload_mass": "payload"}


def _width_axis(widths: list) -> tuple[list, str]:
    """The x values and label of :func:`design_width_figure`: the deviation of the one quantity that varies
    (± % of the model, kg for a payload), else the factor on the ``[plant]`` intervals."""
    names = {name for w in widths for name in w["deviation"]}
    if len(names) == 1:
        name = names.pop()
        unit = "kg" if name == "payload_mass" else "%"
        return [w["deviation"].get(name, 0.0) for w in widths], f"{_QUANTITY[name]} known to ± ({unit})"
    return [w["factor"] for w in widths], "[plant] intervals scaled about the model by"


def design_width_figure(widths: list, design: dict):
    """The fastest certified impedance bandwidth against the width of the parameter set (DESIGN §14), from the
    ``widths`` of :func:`flexcert.verify.design_widths` (as dicts): the certified points, the screen's boundary
    (above it the linearized loop as implemented is unstable at a point of the claim: evidence of instability,
    found at samples) and the design point (factor 1).

    Returns
    -------
    matplotlib.figure.Figure
    """
    x, label = _width_axis(widths)
    fig, ax = plt.subplots(figsize=(5.6, 3.8), constrained_layout=True)
    refused = [(xi, w["screen_refused_hz"]) for xi, w in zip(x, widths) if w["screen_refused_hz"] is not None]
    if refused:
        rx, ry = zip(*refused)
        ax.plot(rx, ry, "r--x", lw=1, label="screen boundary: unstable at a point of the claim")
        top = max(ry) * 1.15
        ax.fill_between(rx, ry, top, color="#f4b6b6", alpha=0.5, lw=0)
    ok = [(xi, w["bandwidth_hz"]) for xi, w in zip(x, widths) if w["success"]]
    if ok:
        ox, oy = zip(*ok)
        ax.plot(ox, oy, "g-o", ms=4, label="certified (full certificate)")
    for xi, w in zip(x, widths):
        if not w["success"]:
            ax.plot([xi], [0], "kv", ms=6)
            ax.annotate("nothing certifies", (xi, 0), textcoords="offset points", xytext=(3, 6), fontsize=7)
    point = [(xi, w) for xi, w in zip(x, widths) if w["factor"] == 1.0 and w["success"]]
    if point:
        ax.plot([point[0][0]], [point[0][1]["bandwidth_hz"]], "*", color="gold", mec="k", ms=14, zorder=5,
                label=f"design: {point[0][1]['bandwidth_hz']:.4g} Hz")
    elif design.get("bandwidth_hz"):
        ax.axhline(design["bandwidth_hz"], color="gold", lw=1)
    ax.set_xlabel(label)
    ax.set_ylabel("fastest impedance mode (Hz)")
    ax.set_ylim(bottom=0)
    ax.set_title(f"{design.get('controller', '')}: certified impedance bandwidth against the parameter set",
                 fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return fig
