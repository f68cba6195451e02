import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexcert.reports.cli import main
from helpers import LIMITED_CONFIG, limited_arm

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"

SINGLE = """
[robot]
model = "single-joint"
link_inertia = 2.5
gravity_moment = 49.05
[joints]
stiffness = [12000.0]
motor_inertia = [0.5]
[task]
space = "joint"
[impedance]
stiffness = [1209.0]
damping = [76.97]
[torque]
Ks = [45.24]
Kt = [-11209.0]
[simulation]
controller = "both"
duration = 0.2
q0 = [0.15708]
target = [0.17453]
samples = 101
"""


def test_simulate_paper_example_writes_json_and_plot(tmp_path):
    import matplotlib.pyplot as plt

    out, png = tmp_path / "sim.json", tmp_path / "sim.png"
    open_before = set(plt.get_fignums())
    code = main(["simulate", str(EXAMPLES / "single_joint.toml"), "--json", str(out), "--plot", str(png), "--quiet"])
    assert code == 0
    assert set(plt.get_fignums()) == open_before               # the figure written is closed, not kept in memory
    data = json.loads(out.read_text())
    assert data["format"] == "flexcert-simulation/1" and len(data["input_sha256"]) == 64
    by_name = {r["controller"]: r for r in data["results"]}
    assert set(by_name) == {"decoupling", "singular-perturbation"}
    for r in by_name.values():
        for key in ("controller", "success", "message", "diverged", "final_error", "max_error", "max_torque_error",
                    "cascade_residual", "ideal_deviation"):
            assert key in r
    assert by_name["decoupling"]["cascade_residual"] < 1e-6
    assert by_name["singular-perturbation"]["cascade_residual"] > 0.1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_simulate_reports_divergence_with_exit_1(tmp_path, capsys):
    out = tmp_path / "sim.json"
    code = main(["simulate", str(EXAMPLES / "single_joint_sp_limit.toml"), "--json", str(out)])
    assert code == 1
    res = {r["controller"]: r for r in json.loads(out.read_text())["results"]}
    assert res["singular-perturbation"]["diverged"] is True
    assert res["decoupling"]["diverged"] is False and res["decoupling"]["cascade_residual"] < 1e-6
    assert "DIVERGED" in capsys.readouterr().out


def _with(text, old, new):
    assert old in text
    return text.replace(old, new)


BAD = [
    (_with(SINGLE, 'model = "single-joint"', 'model = "scara"'), "robot.model"),
    (_with(SINGLE, "stiffness = [12000.0]", "stiffness = [12000.0, 1.0]"), "joints.stiffness"),
    (_with(SINGLE, "stiffness = [12000.0]", "stiffness = [inf]"), "joints.stiffness"),
    (_with(SINGLE, "stiffness = [12000.0]", "stiffness = [nan]"), "joints.stiffness"),
    (_with(SINGLE, "motor_inertia = [0.5]", "motor_inertia = [-0.5]"), "joints.motor_inertia"),
    (_with(SINGLE, "motor_inertia = [0.5]", "motor_inertia = [0.0]"), "joints.motor_inertia"),
    (_with(SINGLE, "damping = [76.97]", "damping = [76.97, 1.0]"), "impedance.damping"),
    (_with(SINGLE, "q0 = [0.15708]", "q0 = [0.1, 0.2]"), "simulation.q0"),
    (_with(SINGLE, "duration = 0.2", "duration = -1"), "simulation.duration"),
    (_with(SINGLE, 'controller = "both"', 'controller = "pid"'), "simulation.controller"),
    (SINGLE + "\n[[[broken", "config"),
    (_with(SINGLE, 'model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05',
           'model = "urdf"\nurdf = "builtin:ur5"\ntip = "no_such_frame"').replace("[12000.0]", "[1e4,1e4,1e4,1e4,1e4,1e4]")
     .replace("[0.5]", "[0.5,0.5,0.5,0.5,0.5,0.5]").replace('space = "joint"', 'space = "cartesian"'), "robot.tip"),
    (_with(SINGLE, 'model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05',
           'model = "urdf"\nurdf = "missing.urdf"'), "robot.urdf"),
]


@pytest.mark.parametrize("text, field", BAD, ids=[f for _, f in BAD])
def test_bad_config_exits_2_with_one_line_naming_the_field(tmp_path, capsys, text, field):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out.json"
    code = main(["simulate", str(cfg), "--json", str(out), "--plot", str(tmp_path / "p.png")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"flexcert: error: {field}: ")
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == [cfg]   # nothing written, not even a temporary file


def test_unreadable_config_and_no_traceback_from_the_console_script(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "flexcert", "simulate", str(tmp_path / "nope.toml")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("flexcert: error: config: cannot read") and proc.stderr.count("\n") == 1


def test_binary_garbage_is_not_valid_toml(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_bytes(b"\xff\xfe\x00garbage")
    assert main(["simulate", str(cfg)]) == 2
    assert capsys.readouterr().err.startswith("flexcert: error: config: not valid TOML")


def test_unknown_option_exits_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", "x.toml", "--frobnicate"])
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_a_slow_divergence_within_the_simulated_time_is_not_ok(tmp_path, capsys):
    """SP at 6 Hz over 0.3 s stays within the bounds, but its linearization at the final pose is unstable."""
    import json
    from pathlib import Path

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    cfg = tmp_path / "sp.toml"
    cfg.write_text((examples / "single_joint_sp_limit.toml").read_text().replace("duration = 2.0", "duration = 0.3"))
    out = tmp_path / "s.json"
    assert main(["simulate", str(cfg), "--json", str(out)]) == 1
    text = capsys.readouterr().out
    assert "singular-perturbation: UNSTABLE" in text and "decoupling: ok" in text
    runs = {r["controller"]: r for r in json.loads(out.read_text())["results"]}
    assert runs["singular-perturbation"]["diverged"] is False
    assert runs["singular-perturbation"]["linear_margin_final_pose"] < 0 < runs["decoupling"]["linear_margin_final_pose"]


@pytest.mark.parametrize("effort, velocity, hit, fast", [(200.0, 50.0, [], []), (6.0, 50.0, ["shoulder"], []),
                                                         (200.0, 0.2, [], ["shoulder"])])
def test_the_urdfs_effort_limits_the_motor_torque_and_its_velocity_limit_is_reported(
        tmp_path, capsys, monkeypatch, effort, velocity, hit, fast):
    """DESIGN §16: |τ_m| ≤ effort acts in the simulation (the run is then not the exact cascade); a joint faster
    than its velocity limit is reported, one line each, in the JSON too. The 0.3 rad step of the shoulder needs
    ~9 N m of gravity torque and moves at up to ~1.4 rad/s."""
    monkeypatch.setenv("FLEXCERT_COMPILE", "0")
    (tmp_path / "arm.urdf").write_text(limited_arm(effort, velocity))
    (tmp_path / "arm.toml").write_text(LIMITED_CONFIG.format(samples=81))
    out = tmp_path / "sim.json"
    code = main(["simulate", str(tmp_path / "arm.toml"), "--json", str(out)])
    err = capsys.readouterr().err
    run = json.loads(out.read_text())["results"][0]
    assert run["torque_limit_hit"] == hit
    assert [e["joint"] for e in run["velocity_limit_exceeded"]] == fast
    for e in run["velocity_limit_exceeded"]:
        assert e["limit"] == velocity and e["max"] > velocity
        assert f"joint 'shoulder' reached {e['max']:.3g} rad/s, above its URDF velocity limit {velocity:.3g} rad/s" in err
    if hit:
        assert "decoupling: the motor torque reached its limit (the URDF's effort) at shoulder" in err
        assert not run["cascade_expected_to_vanish"]
        # the arm cannot hold itself against gravity with 6 N m: it sags away from the target
        assert run["final_error"] > 0.3
    else:
        assert run["cascade_expected_to_vanish"] and run["cascade_residual"] < 1e-6 and code == 0
        assert "torque reached its limit" not in err
