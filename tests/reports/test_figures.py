"""Report figures: units on every axis, metres and radians apart, divergence marked, readable scales."""

import numpy as np
import pytest

from flexcert.reports import figures
from flexcert.reports.plots import simulation_figure


def series(m=6, n=6, N=50, t_end=1.0):
    t = np.linspace(0.0, t_end, N)
    return {"t": t.tolist(), "x": np.outer(np.sin(t), np.arange(1, m + 1)).tolist(),
            "x_ideal": np.outer(np.sin(t), np.arange(1, m + 1)).tolist(), "z": np.zeros((N, n)).tolist()}


def ylabels(fig):
    return [ax.get_ylabel() for ax in fig.axes]


def test_positions_and_angles_are_on_separate_axes_with_units():
    fig = simulation_figure([series(), series()], labels=["decoupling", "singular-perturbation"],
                            angular=[3, 4, 5], diverged=[False, True])
    assert ylabels(fig) == ["x [m]", "x [rad]", "z [N m]"] * 2
    pos, ang = fig.axes[0], fig.axes[1]
    assert len([ln for ln in pos.get_lines() if ln.get_label().startswith("$x_")]) == 3
    assert [ln.get_label() for ln in ang.get_lines() if ln.get_label().startswith("$x_")] == ["$x_4$", "$x_5$", "$x_6$"]
    assert all(ax.get_xlabel() == "t [s]" for ax in fig.axes)


def test_a_divergence_is_marked_where_the_run_stopped():
    fig = simulation_figure([series(t_end=1.0), series(t_end=0.42)], labels=["a", "b"], angular=[],
                            diverged=[False, True])
    marks = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label().startswith("diverged at")]
    assert len(marks) == 2 and all(ln.get_label() == "diverged at t = 0.420 s" for ln in marks)
    assert all(ln.get_xdata()[0] == pytest.approx(0.42) for ln in marks)


def test_angles_are_plotted_continuous_and_the_ideal_on_the_branch_of_x():
    """A roll through +π, read as atan2 gives it (a 2π jump), and the ideal trajectory read a whole turn away:
    the plotted lines are continuous and on top of each other (the joint task's angles are left as they are)."""
    from flexcert.sim import wrap_angle

    t = np.linspace(0.0, 1.0, 200)
    true = np.stack([0.4 + 0.0 * t, 0.1 * t, 0.3 + 0.0 * t, 0.2 * t, 0.0 * t, np.pi - 0.3 + 0.6 * t], axis=1)
    read = true.copy()
    read[:, 5] = wrap_angle(true[:, 5])
    ideal = read.copy()
    ideal[:, 5] += 2 * np.pi
    res = {"t": t.tolist(), "x": read.tolist(), "x_ideal": ideal.tolist(), "z": np.zeros((200, 6)).tolist()}
    fig = simulation_figure([res], labels=["decoupling"], angular=[3, 4, 5])
    lines = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in fig.axes[1].get_lines()}
    np.testing.assert_allclose(lines["$x_6$"], true[:, 5], atol=1e-13)
    ideal_lines = [np.asarray(ln.get_ydata()) for ln in fig.axes[1].get_lines() if ln.get_linestyle() == "--"]
    np.testing.assert_allclose(ideal_lines[2], true[:, 5], atol=1e-13)
    joint = simulation_figure([res], labels=["decoupling"], angular=list(range(6)), wrapped=[])
    plotted = [np.asarray(ln.get_ydata()) for ln in joint.axes[0].get_lines() if ln.get_label() == "$x_6$"][0]
    np.testing.assert_array_equal(plotted, read[:, 5])


def scan(limit_scale, limit_hz):
    bw = np.geomspace(1e-2, 1e2, 9)
    return {"bandwidths_hz": [[b] for b in bw], "sp_max_real": np.linspace(-1, 3, 9).tolist(),
            "decoupling_max_real": (-bw).tolist(), "limit_hz": limit_hz, "limit_scale": limit_scale,
            "nominal_bandwidth_hz": 3.0, "poles_at_gains": {"decoupling": [[-1e4, 0.0], [-2.0, 3.0], [-2.0, -3.0]],
                                                             "singular-perturbation": [[0.5, 1.0], [0.5, -1.0]]}}


def test_sp_chart_stays_on_the_scan_when_unstable_everywhere():
    d = {"sp_scan": scan(0.0, [0.0])}
    ax = figures._sp_limit(d).axes[0]
    assert ax.get_xlim() == pytest.approx((1e-2, 1e2))       # not stretched down to a line at 0 Hz
    assert not [ln for ln in ax.get_lines() if ln.get_label().startswith("SP limit")]
    assert any("unstable over the whole scan" in t.get_text() for t in ax.texts)


def test_sp_chart_legend_rounds_like_the_text():
    ax = figures._sp_limit({"sp_scan": scan(0.55, [4.75531])}).axes[0]
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert "SP limit 4.755 Hz" in labels and "these gains (3 Hz)" in labels
    assert ax.get_ylabel() == "max Re(pole) [1/s]"


def test_pole_map_uses_symmetric_log_axes():
    d = {"sp_scan": scan(0.5, [1.0]), "matrices": {"A": [[0.0, 1.0], [-1e6, -300.0]]}}
    ax = figures._poles(d).axes[0]
    assert ax.get_xscale() == "symlog" and ax.get_yscale() == "symlog"
    assert "[1/s]" in ax.get_xlabel() and "[rad/s]" in ax.get_ylabel()


def test_region_caption_names_only_the_panels_drawn():
    q = np.random.default_rng(0).uniform(size=(20, 2))
    base = {"coverage": "samples", "region": {"samples_data": {"q": q.tolist(), "sigma_min": q[:, 0].tolist(),
                                                                "lmi_margin": None}}}
    out = figures.report_figures({**base, "matrices": {"A": [[0.0, 1.0], [-1.0, -1.0]]}})
    region = next(f for f in out if f["key"] == "region")
    assert region["panels"] == 1 and "no N margin" in region["caption"]
    base["region"]["samples_data"]["lmi_margin"] = q[:, 1].tolist()
    region = next(f for f in figures.report_figures({**base, "matrices": {"A": [[0.0, 1.0], [-1.0, -1.0]]}})
                  if f["key"] == "region")
    assert region["panels"] == 2 and region["caption"].endswith("and the N margin over the sampled configurations")


def test_the_report_shows_the_stability_maps_when_the_implementation_is_described(tmp_path):
    from pathlib import Path

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    cfg = tmp_path / "c.toml"
    base = (examples / "single_joint.toml").read_text()
    cfg.write_text(base + "\n[controller]\nrate_hz = 1000.0\ndelay_samples = 1\n")
    html = tmp_path / "r.html"
    assert main(["certify", str(cfg), "--html", str(html), "--quiet"]) == 0
    assert 'id="fig-maps"' in html.read_text() and "stable regions of both controllers" in html.read_text()
    cfg.write_text(base)
    assert main(["certify", str(cfg), "--html", str(html), "--quiet"]) == 0
    assert 'id="fig-maps"' not in html.read_text()            # the continuous perfect model: no maps


def _small_maps(timing):
    from flexcert import sim, tuning

    robot = sim.SingleJoint(2.5, 49.05, [12000.0], [0.5])      # Table I
    make = lambda b: tuning.tune(robot, impedance_bandwidth_hz=[b], impedance_damping_ratio=[0.7],  # noqa: E731
                                 torque_bandwidth_hz=[18.0], torque_damping_ratio=[0.2])
    return tuning.stability_maps(robot, make, np.zeros(1), [2.0, 20.0, 80.0], [250.0, 1000.0, 4000.0],
                                 [0.8, 1.0, 1.2], timing, delay_samples=1)


@pytest.mark.parametrize("rate_hz", [1000.0, None])
def test_the_stability_maps_mark_the_gains_at_their_rate_and_the_model_stiffness(rate_hz):
    """Issue 28: the maps did not mark the design point."""
    from flexcert import sim
    from flexcert.reports.plots import stability_map_figure

    maps = _small_maps(sim.Timing(rate_hz, 1 if rate_hz else 0))
    maps.update(gains_bandwidth_hz=20.0, gains_rate_hz=rate_hz)
    fig = stability_map_figure(maps)
    stars = {ax.get_title(): [tuple(line.get_xydata()[0]) for line in ax.get_lines() if line.get_marker() == "*"]
             for ax in fig.axes}
    assert stars["decoupling: stiffness error"] == [(20.0, 1.0)]
    assert stars["decoupling: rate"] == ([(20.0, 1000.0)] if rate_hz else [])     # continuous: no rate to mark
    for ax in fig.axes:
        dotted = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
        assert len(dotted) == 1 and np.allclose(dotted[0].get_xdata(), 20.0)
    plain = stability_map_figure({k: v for k, v in maps.items() if not k.startswith("gains_")})
    assert all(not ax.get_lines() for ax in plain.axes)          # nothing marked when the gains are not named


def _points_under_legends(fig) -> int:
    """How many drawn data points (lines sampled between their vertices, markers at theirs) a legend covers."""
    fig.canvas.draw()
    renderer, count = fig.canvas.get_renderer(), 0
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        for line in ax.get_lines():
            xy = np.asarray(line.get_xydata(), float)
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            if not len(xy):
                continue
            p = ax.transData.transform(xy)
            if len(p) > 1 and line.get_linestyle() not in ("None", "none", ""):
                s = np.linspace(0.0, 1.0, 12)[:, None, None]
                p = (p[:-1][None] * (1 - s) + p[1:][None] * s).reshape(-1, 2)
            count += int(np.sum((p[:, 0] > box.x0) & (p[:, 0] < box.x1) & (p[:, 1] > box.y0) & (p[:, 1] < box.y1)))
    return count


@pytest.fixture(scope="module")
def demo_certificate(tmp_path_factory):
    import json
    from pathlib import Path

    from flexcert.reports.cli import main

    out = tmp_path_factory.mktemp("legends") / "c.json"
    cfg = Path(__file__).resolve().parents[2] / "examples" / "single_joint.toml"
    assert main(["certify", str(cfg), "--json", str(out), "--simulate", "--analyses", "--quiet"]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("make", ["_poles", "_sp_limit", "_sim_series", "_energy"])
def test_no_legend_covers_the_data(demo_certificate, make):
    fig = getattr(figures, make)(demo_certificate)
    assert fig is not None and any(ax.get_legend() for ax in fig.axes)
    assert _points_under_legends(fig) == 0
    for ax in fig.axes:                      # the check itself: a legend moved onto the curves is caught
        if ax.get_legend() is not None and ax.get_lines():
            ax.legend(loc="center")
    if make in ("_sim_series", "_energy"):
        assert _points_under_legends(fig) > 0
