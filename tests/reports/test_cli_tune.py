import json
import re
import tomllib
from pathlib import Path

import pytest

from flexcert.reports.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_tune_then_simulate_then_certify(tmp_path, capsys):
    gains, data = tmp_path / "gains.toml", tmp_path / "tune.json"
    assert main(["tune", str(EXAMPLES / "single_joint_spec.toml"), "-o", str(gains), "--json", str(data)]) == 0
    out = capsys.readouterr()
    assert "4.75" in out.out and "K_t < 0" in out.err
    d = json.loads(data.read_text())
    assert d["Kd"] == [[pytest.approx(1209.0265, rel=1e-6)]] and 3.5 < d["sp_limit_hz"] < 6.0
    assert {round(m["omega_hz"], 6) for m in d["achieved"]} == {3.5, 18.0}
    cfg = tomllib.loads(gains.read_text())
    assert "bandwidth_hz" not in cfg["impedance"] and cfg["torque"]["Kt"][0] < 0  # a diagonal is written as a list
    assert main(["simulate", str(gains), "--json", str(tmp_path / "sim.json"), "--quiet"]) == 0
    assert main(["certify", str(gains), "--quiet"]) == 0


@pytest.mark.parametrize("old, new, field", [
    ("damping_ratio = [0.7]", "damping_ratio = [0.0]", "impedance.damping_ratio"),
    ("bandwidth_hz = [3.5]", "bandwidth_hz = [-3.5]", "impedance.bandwidth_hz"),
    ("bandwidth_hz = [18.0]", "bandwidth_hz = [18.0, 20.0]", "torque.bandwidth_hz"),
])
def test_bad_spec_exits_2(tmp_path, capsys, old, new, field):
    text = (EXAMPLES / "single_joint_spec.toml").read_text()
    assert old in text
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text.replace(old, new, 1))
    assert main(["tune", str(cfg), "-o", str(tmp_path / "g.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flexcert: error: {field}: ") and err.count("\n") == 1
    assert not (tmp_path / "g.toml").exists()


def test_configuration_dependent_damping_survives_tune_output(tmp_path):
    import numpy as np

    from flexcert import tuning
    from flexcert.reports import config as cfgmod

    text = (EXAMPLES / "planar_2r_spec.toml").read_text().replace(
        "nominal_q = [0.2, 1.4]", "nominal_q = [0.2, 1.4]\nconfiguration_dependent_damping = true")
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    gains_file = tmp_path / "gains.toml"
    assert main(["tune", str(spec), "-o", str(gains_file), "--quiet"]) == 0
    cfg = cfgmod.load_config(gains_file)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    assert gains.damping_of_q is not None
    q = np.array([0.5, 0.9])
    expected = tuning.damping_for_stiffness(gains.Kd, robot.task_inertia(q), [0.7, 0.7])
    np.testing.assert_allclose(gains.damping(q), expected, rtol=1e-12)
    assert not np.allclose(gains.damping(q), gains.Dd)
    # no Lipschitz bound on D_d(q): passing at the samples is evidence, not a certificate
    assert main(["certify", str(gains_file), "--quiet"]) == 1
    accept = tmp_path / "accept.toml"
    accept.write_text(gains_file.read_text() + "\n[verify]\naccept_samples = true\n")
    assert main(["certify", str(accept), "--quiet"]) == 3


def test_spec_config_warning_is_one_line_and_quiet_drops_it(capsys):
    assert main(["certify", str(EXAMPLES / "single_joint_spec.toml")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("flexcert: warning: K_t < 0") and err.count("\n") == 1
    assert main(["certify", str(EXAMPLES / "single_joint_spec.toml"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_tune_reports_the_limits_of_the_loop_as_implemented(tmp_path):
    """[controller] at 1 kHz with one sample of delay: SP 6.715 Hz, decoupling 74.98 Hz (DESIGN §7)."""
    import json
    from pathlib import Path

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    text = (examples / "single_joint_spec.toml").read_text()
    cfg = tmp_path / "spec.toml"
    cfg.write_text(text.replace("[region]", "[controller]\nrate_hz = 1000.0\ndelay_samples = 1\n\n[region]"))
    out = tmp_path / "t.json"
    assert main(["tune", str(cfg), "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["implementation"] == "1000 Hz, delay 1"
    assert abs(d["sp_limit_hz"] / 6.715 - 1) < 5e-3 and abs(d["decoupling_limit_hz"] / 74.98 - 1) < 5e-3
    assert d["tolerated_plant_error"]["stiffness_scale"]["stable_at_model"] is True
    cfg.write_text(text)
    assert main(["tune", str(cfg), "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert abs(d["sp_limit_hz"] / 4.755 - 1) < 5e-3 and d["decoupling_limit_hz"] is None


def test_tune_writes_the_stability_maps(tmp_path):
    import json
    from pathlib import Path

    import numpy as np

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    cfg = tmp_path / "spec.toml"
    cfg.write_text((examples / "single_joint_spec.toml").read_text().replace(
        "[region]", "[controller]\nrate_hz = 1000.0\ndelay_samples = 1\n\n[region]"))
    png, out = tmp_path / "maps.png", tmp_path / "t.json"
    assert main(["tune", str(cfg), "--maps", str(png), "--json", str(out), "--quiet"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    maps = json.loads(out.read_text())["stability_maps"]
    bw, rates = np.array(maps["bandwidth_hz"]), np.array(maps["rate_hz"])
    k = int(np.argmin(np.abs(rates - 1000.0)))
    stable = np.array(maps["maps"]["decoupling"]["by_rate"][k]) > 0
    # at 1 kHz (delay 1) the decoupling map changes from stable to unstable near the 74.98 Hz limit
    edge = bw[np.flatnonzero(~stable)[0]]
    assert rates[k] == 1000.0 and 60.0 < edge < 100.0 and stable[bw < 60.0].all()


@pytest.mark.parametrize("implemented, sp_hz, decoupling_hz", [("", 4.755, None),
                                                                ("[controller]\nrate_hz = 1000.0\ndelay_samples = 1\n\n",
                                                                 6.715, 74.98)])
def test_a_stiffness_spec_gets_the_same_limits_as_the_bandwidth_it_amounts_to(tmp_path, capsys, implemented, sp_hz,
                                                                               decoupling_hz):
    """Table I's 3.5 Hz, ξ = 0.7 is K_d = 1209.03 N m/rad on the 2.5 kg m² link: given as a stiffness, the limits
    are those of the bandwidth spec (the scan scales K_d by s², D_d by s, keeping ξ), not 'none'."""
    text = (EXAMPLES / "single_joint_spec.toml").read_text()
    text = text.replace("bandwidth_hz = [3.5]", "stiffness = [1209.0265]").replace("[region]", implemented + "[region]")
    cfg, out = tmp_path / "spec.toml", tmp_path / "t.json"
    cfg.write_text(text)
    assert main(["tune", str(cfg), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert abs(d["sp_limit_hz"] / sp_hz - 1) < 5e-3
    assert (d["decoupling_limit_hz"] is None) if decoupling_hz is None else abs(d["decoupling_limit_hz"] /
                                                                                decoupling_hz - 1) < 5e-3
    assert d["sp_scan"] is not None and abs(d["sp_scan"]["bandwidths_hz"][0][0] / d["sp_scan"]["scales"][0] - 3.5) < 1e-4
    printed = capsys.readouterr().out
    assert f"singular-perturbation: impedance bandwidth limit {d['sp_limit_hz']:.4g} Hz" in printed
    if decoupling_hz is None:
        assert "decoupling: impedance bandwidth limit none below 500 Hz" in printed


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("nominal_q = [0.2, 1.4]\n", ""),
     "flexcert: error: impedance.nominal_q: missing (expected 2 joint angles of the nominal pose)"),
    (lambda t: t.replace("nominal_q = [0.2, 1.4]", "nominal_q = [0.2, 0.0]"),
     "flexcert: error: impedance.nominal_q: the pose q = [0.2, 0.0] is singular (σ_min(J) = "),
])
def test_a_missing_or_singular_nominal_pose_is_exit_2_naming_it(tmp_path, capsys, edit, message):
    cfg = tmp_path / "spec.toml"
    cfg.write_text(edit((EXAMPLES / "planar_2r_spec.toml").read_text()))
    assert main(["tune", str(cfg), "-o", str(tmp_path / "g.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1
    assert not (tmp_path / "g.toml").exists()


def test_tune_warns_about_modes_above_the_torque_loop_and_fragile_gains(tmp_path, capsys):
    """An 18 Hz torque loop under a 25 Hz impedance: the impedance mode lies above the torque loop's bandwidth
    (sqrt(K_t + k/b)/2π = 18 Hz by (13)), one line each, in the JSON too."""
    text = (EXAMPLES / "single_joint_spec.toml").read_text().replace("bandwidth_hz = [3.5]", "bandwidth_hz = [25.0]")
    cfg, out = tmp_path / "spec.toml", tmp_path / "t.json"
    cfg.write_text(text)
    assert main(["tune", str(cfg), "--json", str(out)]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "impedance mode" in ln]
    assert len(lines) == 2
    assert lines[0] == ("flexcert: warning: 1 impedance mode(s) at 25 Hz lie above the torque loop's bandwidth 18 Hz "
                        "(at nominal_q): the inner loop no longer separates from the impedance; lower [impedance] "
                        "stiffness or raise [torque] bandwidth_hz")
    assert re.fullmatch(r"flexcert: warning: the fastest impedance mode 25 Hz is above the singular-perturbation "
                        r"controller's limit 4\.7[56] Hz: that controller is unstable with these gains", lines[1])
    assert [w for w in json.loads(out.read_text())["warnings"] if "impedance mode" in w] == \
        [ln.removeprefix("flexcert: warning: ") for ln in lines]


def test_tune_states_each_warning_once(tmp_path, capsys):
    """Issue 28: the K_t < 0 note was printed twice by tune (the gains are tuned again for the limits and maps)."""
    import json

    out, png = tmp_path / "t.json", tmp_path / "m.png"
    assert main(["tune", str(EXAMPLES / "single_joint_spec.toml"), "--json", str(out), "--maps", str(png)]) == 0
    err = capsys.readouterr().err
    assert err.count("flexcert: warning: K_t < 0 for joint(s) [1]") == 1
    assert [w.startswith("K_t < 0") for w in json.loads(out.read_text())["warnings"]].count(True) == 1
