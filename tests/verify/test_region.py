"""Region sampling in independent chunks: the same data whatever the chunking, one picklable unit of work."""

import pickle

import numpy as np
import pytest

from flexcert import sim, verify


def test_chunked_evaluation_is_independent_of_the_chunk_size():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    region = verify.Box([-0.6, 0.6], [0.9, 2.2], samples=300)
    whole = verify.evaluate_samples(robot, gains, region, chunk=4096)
    small = verify.evaluate_samples(robot, gains, region, chunk=7)
    for field in ("q", "S", "sigma_min", "J_norm", "lam_min", "lam_max", "chart_margin"):
        np.testing.assert_allclose(getattr(small, field), getattr(whole, field), rtol=1e-13, atol=0)
    # one chunk is a picklable unit of work (what a worker process would receive and return)
    job = pickle.loads(pickle.dumps((robot, gains, whole.q[:5])))
    data = verify.evaluate_chunk(*job)
    np.testing.assert_allclose(data["S"], whole.S.packed[:5], rtol=1e-13)     # lower triangles, row by row
    J = robot.task_jacobian(whole.q[3])
    np.testing.assert_allclose(verify.SymmetricBatch(data["S"], 2)[3], 2 * J.T @ gains.Dd @ J, rtol=1e-12)
    np.testing.assert_allclose(data["S"][3], (2 * J.T @ gains.Dd @ J)[[0, 1, 1], [0, 0, 1]], rtol=1e-12)


def test_simulation_series_carry_their_units(single_joint):
    from helpers import table1_gains

    res = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains()),
                       sim.Scenario(sim.ConstantTarget([0.1]), [0.09], 0.02, samples=5))
    d = res.to_dict(series=True)
    assert set(d["units"]) == set(d["series"]) and d["units"]["z"] == "N m" and d["units"]["t"] == "s"


def test_a_zero_width_range_is_a_fixed_coordinate():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    region = verify.Box([0.3, 0.6], [0.3, 2.2], samples=64)           # q1 fixed at 0.3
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


class Disc:
    """A region that is not a box: the joint-space disc ‖q − c‖ ≤ r (the Region protocol, defined outside flexcert)."""

    def __init__(self, centre, radius, samples=200, seed=0):
        self.centre, self.radius = np.asarray(centre, dtype=float), float(radius)
        self.samples, self.seed = samples, seed

    @property
    def n(self):
        return self.centre.size

    def bounds(self):
        return self.centre - self.radius, self.centre + self.radius

    def contains(self, qs):
        return np.linalg.norm(np.asarray(qs, dtype=float) - self.centre, axis=-1) <= self.radius

    def fixed_points(self):
        return self.centre[None]

    def sample_points(self, chunk=4096):
        rng = np.random.default_rng(self.seed)
        angle, rho = rng.uniform(0, 2 * np.pi, self.samples), self.radius * np.sqrt(rng.uniform(0, 1, self.samples))
        yield self.centre + np.stack([rho * np.cos(angle), rho * np.sin(angle)], axis=1)

    def to_dict(self):
        return {"centre": self.centre.tolist(), "radius": self.radius, "samples": self.samples, "seed": self.seed}


def test_a_region_of_another_shape_is_sampled_inside_and_proven_over_its_bounds():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    disc = Disc([0.15, 1.4], 0.3)
    assert isinstance(disc, verify.Region) and isinstance(verify.Box([0.0], [1.0]), verify.Region)
    samples = verify.evaluate_samples(robot, gains, disc)
    assert samples.count == 201 and np.all(disc.contains(samples.q))
    cert = verify.certify(robot, gains, disc)
    assert cert.verdict == "certified" and cert.coverage == "box"
    lo, hi = disc.bounds()
    assert cert.region["box"]["q_min"] == lo.tolist() and cert.region["box"]["q_max"] == hi.tolist()
    assert cert.region["sampled_region"] == disc.to_dict() and cert.region["samples"] == 201
    assert cert.scope.configurations.startswith("every configuration of the joint-space box q_min ≤ q ≤ q_max")


def test_a_box_is_its_own_bounds_and_records_no_other_region():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    box = verify.Box([-0.15, 1.1], [0.45, 1.7], samples=100)
    cert = verify.certify(robot, gains, box)
    assert cert.region["box"] == box.to_dict() and "sampled_region" not in cert.region
    np.testing.assert_array_equal(box.bounds()[0], box.q_min)
    assert box.contains([[0.0, 1.5], [0.5, 1.5]]).tolist() == [True, False]


def test_an_object_without_the_region_members_is_refused():
    class Corners:
        samples, seed = 10, 0

        def fixed_points(self):
            return np.zeros((1, 2))

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    with pytest.raises(sim.InputError, match="^region: expected a Region, got Corners$"):
        verify.certify(robot, gains, Corners())


class Lying(Disc):
    """Points from one box, bounds() another (or bounds that are not bounds)."""

    def __init__(self, bounds, sampled, samples=200):
        self._bounds, self._box = bounds, verify.Box(*sampled, samples=samples)
        self.samples, self.seed = samples, 0

    n = property(lambda self: 2)

    def bounds(self):
        return self._bounds

    def contains(self, qs):
        return np.ones(np.shape(qs)[:-1], dtype=bool)

    def fixed_points(self):
        return self._box.fixed_points()

    def sample_points(self, chunk=4096):
        return self._box.sample_points(chunk)


_2R = (sim.planar_2r(task="cartesian"), sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0]))


@pytest.mark.parametrize("bounds, sampled", [
    (([0.2, 1.5], [0.9, 2.2]), ([-0.6, 0.6], [0.1, 1.4])),        # disjoint
    (([0.15, 1.4], [0.15, 1.4]), ([-0.6, 0.6], [0.9, 2.2])),      # a point, sampled around
], ids=["disjoint", "zero-width-bounds"])
def test_a_region_whose_points_are_outside_its_bounds_is_refused(bounds, sampled):
    with pytest.raises(sim.InputError, match=r"^region: the point q = \[.*\] it gives is not in the region"):
        verify.certify(*_2R, Lying(tuple(np.asarray(b) for b in bounds), sampled))


@pytest.mark.parametrize("bounds", [([0.6], [2.2]), ([-0.6, 0.6, 0.0], [0.9, 2.2, 1.0]), ([-0.6, np.nan], [0.9, 2.2]),
                                    ([0.9, 2.2], [-0.6, 0.6]), "no bounds"])
def test_bounds_not_of_n_finite_ordered_numbers_are_an_input_error(bounds):
    with pytest.raises(sim.InputError, match="^region: its bounds"):
        verify.certify(*_2R, Lying(bounds, ([-0.6, 0.6], [0.9, 2.2])))


def test_a_region_of_other_joints_is_refused():
    with pytest.raises(sim.InputError, match="^region: expected a region of 2 joints"):
        verify.certify(*_2R, verify.Box([0.0], [1.0]))


def test_a_box_samples_its_centre_its_corners_and_its_seed():
    box = verify.Box([0.0, 1.0], [1.0, 3.0], samples=64, seed=3)
    fixed = box.fixed_points()
    assert fixed.shape == (5, 2) and [0.5, 2.0] in fixed.tolist()
    assert {tuple(q) for q in fixed} >= {(0.0, 1.0), (0.0, 3.0), (1.0, 1.0), (1.0, 3.0)}
    points = np.concatenate(list(box.sample_points(16)))
    assert points.shape == (64, 2) and np.all(box.contains(points))
    assert np.ptp(points[:, 0]) > 0.9 and np.ptp(points[:, 1]) > 1.8                 # the whole box, not a part
    again = np.concatenate(list(verify.Box([0.0, 1.0], [1.0, 3.0], samples=64, seed=3).sample_points(64)))
    other = np.concatenate(list(verify.Box([0.0, 1.0], [1.0, 3.0], samples=64, seed=4).sample_points(64)))
    np.testing.assert_array_equal(points, again)
    assert not np.allclose(points, other)
    assert verify.Box(**box.to_dict()).to_dict() == box.to_dict() == {"q_min": [0.0, 1.0], "q_max": [1.0, 3.0],
                                                                      "samples": 64, "seed": 3}
    assert box.contains([[0.0, 1.0], [1.0, 3.0], [1.0 + 1e-12, 2.0]]).tolist() == [True, True, False]
    with pytest.raises(sim.InputError, match="^q_max: expected q_max >= q_min in every joint"):
        verify.Box([1.0], [0.0])
