"""Figures of a report, drawn from the certificate JSON alone."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["report_figures", "figure_svg"]

plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "svg.fonttype": "path",
                     "svg.hashsalt": "flexcert", "figure.dpi": 100})


def figure_svg(fig) -> str:
    """An SVG string (no XML prologue) of a figure, deterministic for the same data."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None, "Creator": None})
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]


def _region(d):
    """σ_min(J) (and, with a solved LMI, the N margin) over the sampled configurations; the caption says which."""
    data = d["region"].get("samples_data") or {}
    q = np.asarray(data.get("q", []), dtype=float)
    if q.shape[0] < 3 or d.get("coverage") == "global":  # nothing to map (J ≡ I everywhere)
        return None
    sig = np.asarray(data["sigma_min"], dtype=float)
    marg = None if data.get("lmi_margin") is None else np.asarray(data["lmi_margin"], dtype=float)
    n = q.shape[1]
    panels = 1 if marg is None else 2
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 3.3), squeeze=False, constrained_layout=True)
    axes = axes[0]
    values = [(sig, r"$\sigma_{\min}(J(q))$", "σ_min(J)")] + ([] if marg is None else [
        (marg, r"N margin $\lambda_{\min}(2J^TD_dJ-(Q^{-1})_{zz})$", "N margin")])
    for ax, (val, title, label) in zip(axes, values):
        if n == 2 and np.ptp(q[:, 0]) > 0 and np.ptp(q[:, 1]) > 0:
            tc = ax.tricontourf(q[:, 0], q[:, 1], val, levels=20, cmap="viridis")
            fig.colorbar(tc, ax=ax, shrink=0.85, label=label)
            ax.plot(q[:, 0], q[:, 1], ",", color="k", alpha=0.2)
            ax.set_xlabel("$q_1$ [rad]")
            ax.set_ylabel("$q_2$ [rad]")
        elif n == 1 and np.ptp(q[:, 0]) > 0:
            o = np.argsort(q[:, 0])
            ax.plot(q[o, 0], val[o])
            ax.set_xlabel("$q$ [rad]")
            ax.set_ylabel(label)
        else:
            ax.hist(val, bins=40, color="#3b6ea5")
            ax.set_xlabel(label)
            ax.set_ylabel("samples")
        ax.set_title(title, fontsize=9)
    return fig


def _region_caption(d):
    if (d["region"].get("samples_data") or {}).get("lmi_margin") is None:
        return ("Region: σ_min(J) over the sampled configurations (no N margin: the LMI was not solved, "
                "see the conditions)")
    return "Region: σ_min(J) and the N margin over the sampled configurations"


def _poles(d):
    """Poles on symmetric-log axes, so slow link poles and fast torque poles are both readable."""
    sp = d.get("sp_scan")
    A = np.asarray(d["matrices"]["A"], dtype=float)
    fig, ax = plt.subplots(figsize=(4.8, 3.6), constrained_layout=True)
    ev = np.linalg.eigvals(A)
    sets = [(ev.real, ev.imag, "s", "torque loop (13): eig A")]
    if sp:
        for name, mk in (("decoupling", "o"), ("singular-perturbation", "x")):
            p = np.asarray(sp["poles_at_gains"][name])
            sets.append((p[:, 0], p[:, 1], mk, f"closed loop, {name}"))
    for re_, im_, mk, label in sets:
        ax.plot(re_, im_, mk, mfc="none" if mk == "s" else None, ms=8 if mk == "s" else 5, label=label)
    allre = np.concatenate([s[0] for s in sets])
    allim = np.concatenate([s[1] for s in sets])
    small = [abs(x) for x in np.concatenate([allre, allim]) if abs(x) > 0]
    lin = 10 ** np.floor(np.log10(min(small))) if small else 1.0
    ax.set_xscale("symlog", linthresh=lin)
    ax.set_yscale("symlog", linthresh=lin)
    ax.axvline(0, color="k", lw=0.8)
    if np.any(allre > 0):
        ax.axvspan(0, max(allre.max() * 2, lin), color="#b3261e", alpha=0.08, lw=0)
    ax.set_xlabel("Re(pole) [1/s] (symmetric log scale)")
    ax.set_ylabel("Im(pole) [rad/s] (symmetric log scale)")
    ax.set_title("Poles, linearized at the nominal pose", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def _sp_limit(d):
    sp = d.get("sp_scan")
    if not sp:
        return None
    bw = np.asarray([b[0] for b in sp["bandwidths_hz"]])
    fig, ax = plt.subplots(figsize=(4.8, 3.6), constrained_layout=True)
    ax.plot(bw, sp["sp_max_real"], label="singular perturbation (10)")
    ax.plot(bw, sp["decoupling_max_real"], label="decoupling (11)")
    ax.axhline(0, color="k", lw=0.8)
    limit = sp.get("limit_hz")
    if limit and sp.get("limit_scale"):   # a limit inside the scan (not "unstable everywhere")
        ax.axvline(limit[0], color="r", ls="--", lw=1, label=f"SP limit {limit[0]:.4g} Hz")
    elif limit:
        ax.text(0.02, 0.95, "SP unstable over the whole scan", transform=ax.transAxes, fontsize=8, color="r",
                va="top")
    ax.axvline(sp["nominal_bandwidth_hz"], color="g", ls=":", lw=1,
               label=f"these gains ({sp['nominal_bandwidth_hz']:.4g} Hz)")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlim(bw.min(), bw.max())
    ax.set_xlabel(r"impedance bandwidth of the fastest mode $\omega_q/2\pi$ [Hz]")
    ax.set_ylabel("max Re(pole) [1/s]")
    ax.set_title("Stability limit of the singular-perturbation controller", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def _sim_series(d):
    from .plots import simulation_figure

    sims = d.get("simulation") or []
    if not sims:
        return None
    return simulation_figure([s["series"] for s in sims], labels=[s["controller"] for s in sims],
                             angular=_angular(d), diverged=[bool(s.get("diverged")) for s in sims],
                             wrapped=_angular(d) if d["robot"].get("task") == "cartesian" else [])


def _angular(d) -> list[int]:
    """Task coordinates that are angles (rad), the others being positions (m)."""
    robot = d["robot"]
    n = int(robot.get("n", 0))
    if robot.get("task") != "cartesian":
        return list(range(n))
    if "angular" in robot:
        return list(robot["angular"])
    if robot.get("model") == "planar-3r":
        return [2]
    return [3, 4, 5] if n == 6 else []


def _energy(d):
    sims = d.get("simulation") or []
    if not sims:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.0), constrained_layout=True)
    for s in sims:
        ser = s["series"]
        t, V = np.asarray(ser["t"]), np.asarray(ser["V_c"], dtype=float)
        axes[0].plot(t, V, label=s["controller"])
        axes[1].plot(t, V - V[0], label=f"{s['controller']}: $V_c(t)-V_c(0)$")
        axes[1].plot(t, ser["supplied_energy"], "--", label=f"{s['controller']}: " + r"$\int \dot e_x^T F_{ext}$")
    axes[0].set_title("Lyapunov function $V_c$ (28)", fontsize=9)
    axes[0].set_yscale("symlog", linthresh=1e-9)
    axes[0].set_ylabel("$V_c$ [J]")
    axes[1].set_title("Passivity balance (29)", fontsize=9)
    axes[1].set_ylabel("energy [J]")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    return fig


def _maps(d):
    if not d.get("stability_maps"):
        return None
    from .plots import stability_map_figure

    return stability_map_figure(d["stability_maps"])


def _design(d):
    design = d.get("design") or {}
    if not design.get("widths"):
        return None
    from .plots import design_width_figure

    return design_width_figure(design["widths"], design)


_FIGURES = [("design", "Design: the fastest certified impedance bandwidth against the width of the parameter set "
                       "(green: certified; red: the screen's boundary, above which the linearized loop as implemented "
                       "is unstable at a set point and plant of the claim, found at samples; star: the design)",
             _design),
            ("region", _region_caption, _region),
            ("poles", "Pole map: torque loop and linearized closed loops", _poles),
            ("sp_limit", "Singular-perturbation stability limit (max real part of the closed-loop poles)", _sp_limit),
            ("simulation", "Simulation: x against x_ideal and the torque error z (the paper's Figs. 2-4)", _sim_series),
            ("energy", "Simulation: V_c over time and the passivity energy balance", _energy),
            ("maps", "The loop as implemented, linearized at the nominal pose: stable regions of both controllers over "
                     "impedance bandwidth × control rate and × stiffness error (dotted line and star: these gains, at "
                     "their control rate and the model's stiffness)", _maps)]


def report_figures(d: dict) -> list[dict]:
    """``[{"key", "caption", "svg"}]`` for every figure the data allows, in report order."""
    out = []
    for key, caption, make in _FIGURES:
        fig = make(d)
        if fig is not None:
            panels = len(fig.axes) - sum(1 for ax in fig.axes if ax.get_label() == "<colorbar>")
            out.append({"key": key, "caption": caption(d) if callable(caption) else caption, "panels": panels,
                        "svg": figure_svg(fig)})
    return out
