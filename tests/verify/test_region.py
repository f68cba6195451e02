"""Region sampling in independent chunks: the same data whatever the chunking, one picklable unit of work."""

import pickle

import numpy as np

from flexcert import sim, verify


def test_chunked_evaluation_is_independent_of_the_chunk_size():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    region = verify.Region([-0.6, 0.6], [0.9, 2.2], samples=300)
    whole = verify.evaluate_samples(robot, gains, region, chunk=4096)
    small = verify.evaluate_samples(robot, gains, region, chunk=7)
    for field in ("q", "S", "sigma_min", "J_norm", "lam_min", "lam_max", "chart_margin"):
        np.testing.assert_allclose(getattr(small, field), getattr(whole, field), rtol=1e-13, atol=0)
    # one chunk is a picklable unit of work (what a worker process would receive and return)
    job = pickle.loads(pickle.dumps((robot, gains, whole.q[:5])))
    data = verify.evaluate_chunk(*job)
    np.testing.assert_allclose(data["S"], whole.S[:5], rtol=1e-13)
    J = robot.task_jacobian(whole.q[3])
    np.testing.assert_allclose(data["S"][3], 2 * J.T @ gains.Dd @ J, rtol=1e-12)


def test_simulation_series_carry_their_units(single_joint):
    from helpers import table1_gains

    res = sim.simulate(single_joint, table1_gains(), "decoupling",
                       sim.Scenario(sim.ConstantTarget([0.1]), [0.09], 0.02, samples=5))
    d = res.to_dict(series=True)
    assert set(d["units"]) == set(d["series"]) and d["units"]["z"] == "N m" and d["units"]["t"] == "s"


def test_a_zero_width_range_is_a_fixed_coordinate():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    region = verify.Region([0.3, 0.6], [0.3, 2.2], samples=64)           # q1 fixed at 0.3
    samples = verify.evaluate_samples(robot, gains, region)
    assert np.all(samples.q[:, 0] == 0.3) and np.ptp(samples.q[:, 1]) > 1.5
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "certified" and cert.coverage == "box"


def test_the_simulation_start_plays_no_part_in_certify(tmp_path):
    from pathlib import Path

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    text = (examples / "planar_2r.toml").read_text().replace("q0 = [0.2, 1.4]", "q0 = [0.2, 0.0]")  # singular q0
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    out = tmp_path / "c.json"
    assert main(["certify", str(cfg), "--json", str(out), "--analyses", "--quiet"]) == 0
    import json

    nominal = json.loads(out.read_text())["sp_scan"]["nominal_q"]
    np.testing.assert_allclose(nominal, [0.5 * (-0.6 + 0.9), 0.5 * (0.6 + 2.2)], rtol=1e-15)   # the region centre
