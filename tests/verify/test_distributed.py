"""The box coverage on Dask workers (verify/distributed.py): the same verdict, cells and margins as in one
process, a killed worker's cells run again, workers that keep dying an error that names them."""

import dataclasses
from pathlib import Path
import os

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.reports import config as cfgmod
from flexcert.verify import coverage
from flexcert.verify.distributed import DaskCellMap, dask_client, evaluate_cells

from helpers import certify_config_file

ROOT = Path(__file__).resolve().parents[2]

#: what may differ between two runs of the same coverage: the time and where it ran
_CLOCK = ("elapsed", "reason", "evaluated_on")


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as (client, how):
        assert how == "LocalCluster, 2 workers"
        yield client


@pytest.fixture(scope="module")
def planar_3r():
    """The planar 3R example's robot, gains and the Q of its certificate."""
    cfg, robot, gains, cert = certify_config_file(ROOT / "examples" / "planar_3r.toml")
    assert cert.verdict == "certified"
    box = cfgmod.build_region(cfg, robot)
    return robot, gains, cert.Q, box, cert.region["sigma_floor"]


def _same(a: coverage.CoverageResult, b: coverage.CoverageResult):
    for field in dataclasses.fields(coverage.CoverageResult):
        if field.name in _CLOCK:
            continue
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == "weights":
            assert all(np.array_equal(x[k], y[k]) for k in x), field.name
        else:
            assert x == y or (x != x and y != y), field.name       # NaN margins of an empty coverage compare equal


@pytest.mark.parametrize("case", ["covered", "budget", "violation"])
def test_the_coverage_on_workers_is_the_coverage_in_one_process(planar_3r, client, monkeypatch, case):
    robot, gains, Q, box, floor = planar_3r
    monkeypatch.setattr(coverage, "CELL_CHUNK", 8)            # several chunks a round, some of one cell
    lo, hi, max_cells = box.q_min, box.q_max, 50000
    if case == "budget":
        max_cells = 60
    if case == "violation":                                   # the elbow through q2 = 0: J singular inside
        lo, hi = lo.copy(), hi.copy()
        lo[1] = -0.05
    here = coverage.cover_box(robot, gains.Dd, Q, lo, hi, floor, max_cells, batch=16)
    there = coverage.cover_box(robot, gains.Dd, Q, lo, hi, floor, max_cells, batch=16,
                               cell_map=DaskCellMap(client, "LocalCluster, 2 workers"))
    expected = {"covered": "box", "budget": "samples", "violation": "samples"}[case]
    assert here.coverage == expected and (case != "violation" or here.violation is not None)
    assert here.evaluated_cells > 8 and here.evaluated_on == "this process"          # more than one chunk
    assert there.evaluated_on == "LocalCluster, 2 workers"
    _same(here, there)


def test_certify_on_a_client_gives_the_certificate_of_one_process(planar_3r, client):
    robot, gains, _, box, _ = planar_3r
    here = verify.certify(robot, gains, box)
    there = verify.certify(robot, gains, box, client=client)
    a, b = here.to_dict(), there.to_dict()
    for d in (a, b):                                          # the clocks, and the coverage's sentence that has one
        d.pop("elapsed")
        d["solver"].pop("solve_time")
        for key in _CLOCK:
            d["region"]["coverage"].pop(key)
        covered = next(c for c in d["conditions"] if c["name"] == "region_coverage")
        assert covered["passed"] and covered["finding"].startswith("every point of the box is covered by")
        covered.pop("finding"), covered.pop("detail")
    assert a == b and here.verdict == "certified"
    assert there.region["coverage"]["evaluated_on"].startswith("client tcp://")


def _dies_on_the_first_chunk_once(marker):
    def task(cells, c, h):
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)                                       # the worker process dies mid-task
        return evaluate_cells(cells, c, h)
    return task


def test_a_killed_workers_cells_run_again_elsewhere(planar_3r, tmp_path):
    robot, gains, Q, box, floor = planar_3r
    marker = tmp_path / "killed-once"
    here = coverage.cover_box(robot, gains.Dd, Q, box.q_min, box.q_max, floor)
    with dask_client(workers=2) as (own, how):
        there = coverage.cover_box(robot, gains.Dd, Q, box.q_min, box.q_max, floor,
                                   cell_map=DaskCellMap(own, how, task=_dies_on_the_first_chunk_once(marker)))
    assert marker.exists()
    _same(here, there)


def test_cells_whose_workers_keep_dying_are_an_error_naming_them(planar_3r):
    robot, gains, Q, box, floor = planar_3r

    def always_dies(cells, c, h):
        os._exit(1)

    with dask_client(workers=2) as (own, how):
        with pytest.raises(sim.WorkerError, match="^the box coverage's cells were lost with their Dask workers: "):
            coverage.cover_box(robot, gains.Dd, Q, box.q_min, box.q_max, floor,
                               cell_map=DaskCellMap(own, how, task=always_dies))


def test_a_bug_in_a_task_is_raised_as_itself(planar_3r, client):
    robot, gains, Q, box, floor = planar_3r

    def buggy(cells, c, h):
        raise ZeroDivisionError("a bug, not a lost worker")

    with pytest.raises(ZeroDivisionError, match="a bug, not a lost worker"):
        coverage.cover_box(robot, gains.Dd, Q, box.q_min, box.q_max, floor,
                           cell_map=DaskCellMap(client, "client", task=buggy))


@pytest.mark.parametrize("options, field", [
    (dict(workers=0), "workers"), (dict(workers=1.5), "workers"), (dict(workers=True), "workers"),
    (dict(scheduler=""), "scheduler"), (dict(scheduler=8786), "scheduler"),
])
def test_where_the_cells_run_is_checked(options, field):
    with pytest.raises(sim.InputError, match=f"^{field}: expected"):
        verify.CertifyOptions(**options)


def test_the_command_names_a_bad_worker_count(tmp_path):
    from flexcert.reports.cli import main

    code = main(["certify", str(ROOT / "examples" / "planar_2r.toml"), "--workers", "0", "--quiet"])
    assert code == 2


def test_an_unreachable_scheduler_is_named(planar_3r, monkeypatch):
    from flexcert.verify import distributed

    monkeypatch.setattr(distributed, "CONNECT_TIMEOUT", 1.0)
    robot, gains, _, box, _ = planar_3r
    with pytest.raises(sim.InputError, match="^--scheduler: cannot connect to 'tcp://127.0.0.1:1'"):
        verify.certify(robot, gains, box, scheduler="tcp://127.0.0.1:1")
