"""Campaigns (reports/campaign.py): distributions, deterministic draws, the store, Dask, resume."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flexcert import sim
from flexcert.reports import campaign as camp
from flexcert.reports import config as cfgmod
from flexcert.reports.schema import toml_dumps, validate
from flexcert.sim import InputError
from helpers import default_sigint

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "single_joint_campaign.toml"


def _config_text(runs=6, duration=0.3, controllers="both", extra=""):
    text = EXAMPLE.read_text()
    text = text.replace("duration = 2.0", f"duration = {duration}").replace("runs = 200", f"runs = {runs}")
    text = text.replace('controllers = "both"', f'controllers = "{controllers}"')
    return text + extra


@pytest.fixture
def short_config(tmp_path):
    path = tmp_path / "campaign.toml"
    path.write_text(_config_text())
    return path


def _params(result):
    return {r["index"]: r["parameters"] for r in result.records}


def _outcomes(result):
    return {r["index"]: [(o["controller"], o["linear_stable"], o["observed_stable"], round(o["final_error"], 12))
                         for o in r["results"]] for r in result.records}


# -- distributions and draws ----------------------------------------------------------------------------------

@pytest.mark.parametrize("value, check", [
    ({"uniform": [0.75, 1.25]}, lambda x: x.min() >= 0.75 and x.max() <= 1.25 and abs(x.mean() - 1.0) < 0.01),
    ({"normal": [2.0, 0.5]}, lambda x: abs(x.mean() - 2.0) < 4 * 0.5 / 100 and abs(x.std() - 0.5) < 0.02),
    ({"lognormal": [0.0, 0.2]}, lambda x: x.min() > 0 and abs(np.log(x).mean()) < 4 * 0.2 / 100
     and abs(np.log(x).std() - 0.2) < 0.01),
    (1.5, lambda x: np.all(x == 1.5)),
])
def test_distribution_draws_have_the_stated_law(value, check):
    d = camp.Distribution.from_value(value, per_joint_default=True)
    x = d.draw(np.random.default_rng(3), 10000)
    assert check(x)


def test_one_draw_for_every_joint_unless_per_joint():
    rng = np.random.default_rng(0)
    same = camp.Distribution.from_value({"uniform": [0.5, 2.0]}).draw(rng, 6)
    apart = camp.Distribution.from_value({"uniform": [0.5, 2.0], "per_joint": True}).draw(rng, 6)
    assert np.ptp(same) == 0 and np.unique(apart).size == 6


@pytest.mark.parametrize("value, match", [
    ({"uniform": [1.2, 0.8]}, r"stiffness_scale\.uniform: expected low <= high"),
    ({"uniform": [0.0, 1.2]}, r"stiffness_scale\.uniform: the draws must be > 0"),
    ({"normal": [1.0, 0.3]}, r"mean - 5 sd = -0\.5; use lognormal"),
    ({"normal": [1.0, -0.1]}, r"expected a spread >= 0"),
    ({"unifrom": [0.8, 1.2]}, r"stiffness_scale\.unifrom: unknown distribution \(did you mean uniform\?\)"),
    ({"uniform": [0.8, 1.2], "normal": [1, 0.01]}, r"expected exactly one of uniform, normal, lognormal, got 2"),
    ({"uniform": [0.8]}, r"expected two finite numbers \[low, high\]"),
    ("wide", r"expected a number or an inline table"),
    (-1.0, r"stiffness_scale: expected a number > 0"),   # a fixed value keeps the key's bound
])
def test_bad_distributions_name_the_field(value, match):
    data = cfgmod.parse_config(_config_text()).data
    data["campaign"]["plant"]["stiffness_scale"] = value
    with pytest.raises(InputError, match=r"^campaign\.plant\.(stiffness_scale)?.*" + match):
        validate(data)


@pytest.mark.parametrize("table, key, value, match", [
    ("campaign", "runz", 3, r"campaign\.runz: unknown key \(did you mean runs\?\)"),
    ("campaign", "runs", 0, r"campaign\.runs: expected a number >= 1"),
    ("campaign.plant", "stifness_scale", 1.0, r"campaign\.plant\.stifness_scale: unknown key"),
    ("campaign.plant", "link_mass_scale", {"uniform": [0.9, 1.1], "per_joint": True},
     r"link_mass_scale\.per_joint: this quantity is one number per run"),
    ("campaign.force", "magnitude", 5.0, r"campaign\.force\.duration: missing"),
])
def test_bad_campaign_tables_name_the_field(table, key, value, match):
    data = cfgmod.parse_config(_config_text()).data
    sec = data
    for part in table.split("."):
        sec = sec.setdefault(part, {})
    sec[key] = value
    with pytest.raises(InputError, match=match):
        validate(data)


def test_draws_depend_on_seed_and_index_only():
    cfg = cfgmod.parse_config(_config_text(extra='\n[campaign.force]\nmagnitude = { uniform = [0.0, 20.0] }\n'
                                                 'duration = 0.1\n'))
    spec = camp.campaign_spec(cfg)
    a = camp.run_parameters(spec, 1, 1, 7)
    assert a == camp.run_parameters(spec, 1, 1, 7)
    assert a["stiffness_scale"] != camp.run_parameters(spec, 1, 1, 8)["stiffness_scale"]
    assert a["stiffness_scale"] != camp.run_parameters(camp.campaign_spec(cfg, seed=2), 1, 1, 7)["stiffness_scale"]
    # each quantity has its own stream: the force table changes nothing else
    plain = camp.run_parameters(camp.campaign_spec(cfgmod.parse_config(_config_text())), 1, 1, 7)
    assert plain["stiffness_scale"] == a["stiffness_scale"] and plain["torque_offset"] == a["torque_offset"]
    assert plain["force"] is None and math.isclose(np.linalg.norm(a["force"]["value"]), a["force"]["magnitude"])


def test_growth_rate_of_a_known_envelope():
    t = np.linspace(0.0, 2.0, 4001)
    for sigma in (-3.0, 0.0, 2.5):
        qd = (np.exp(sigma * t) * np.sin(2 * np.pi * 15 * t))[:, None]
        rate, _, settled = camp.growth_rate_observed(t, qd, 0.5)
        assert not settled and abs(rate - sigma) < 0.02
    rate, peak, settled = camp.growth_rate_observed(t, 1e-12 * np.ones((t.size, 1)), 0.5)
    assert settled and rate is None and peak < camp.SETTLED_SPEED


# -- runs ---------------------------------------------------------------------------------------------------

def test_a_run_replays_with_flexcert_simulate(short_config, tmp_path):
    """The config written for a run gives the same simulation as the run itself."""
    cfg = cfgmod.load_config(short_config)
    rec = camp.campaign_run(*camp._payload(cfg), 3)
    assert rec["error"] is None and len(rec["results"]) == 2
    replay = tmp_path / "replay.toml"
    replay.write_text(toml_dumps(camp.run_config(cfg, rec["parameters"])))
    rcfg = cfgmod.load_config(replay)
    robot = cfgmod.build_robot(rcfg)
    gains = cfgmod.build_gains(rcfg, robot)
    scenario = cfgmod.build_scenario(rcfg, robot)
    assert np.allclose(scenario.q0, 0.15708 + np.asarray(rec["parameters"]["q0_offset"]))
    for out in rec["results"]:
        res = sim.simulate(cfgmod.true_plant(rcfg, robot),
                           sim.make_controller(out["controller"], robot, gains, cfgmod.controller_timing(rcfg)),
                           scenario, ideal=False)
        assert res.diverged == out["diverged"]
        assert math.isclose(res.final_error, out["final_error"], rel_tol=1e-9, abs_tol=1e-15)
    # the torque offset is the initial torque error at rest on the target: z(0) = τ(0) − g(q0) exactly
    plant = cfgmod.true_plant(rcfg, robot)
    y0 = sim.initial_state(plant, scenario)
    tau0 = plant.K * (y0[2] - y0[0])
    assert math.isclose(tau0[0] - plant.gravity(scenario.q0)[0], rec["parameters"]["torque_offset"][0], rel_tol=1e-9)


def test_predicted_growth_rate_matches_the_linear_loop(short_config):
    """growth_rate = ln(spectral radius) × rate for the sampled loop, from the run's own plant."""
    from flexcert import tuning

    cfg = cfgmod.load_config(short_config)
    rec = camp.campaign_run(*camp._payload(cfg), 1)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    err = tuning.PlantError(stiffness_scale=rec["parameters"]["stiffness_scale"])
    for out in rec["results"]:
        A = tuning.implemented_loop(robot, gains, out["controller"], [0.17453], sim.Timing(1000.0, 1), err)
        rho = np.abs(np.linalg.eigvals(A)).max()
        assert math.isclose(out["growth_rate"], 1000.0 * math.log(rho), rel_tol=1e-9)
        assert out["linear_stable"] == (rho < 1)


# -- the store and resume -------------------------------------------------------------------------------------

def test_store_resume_computes_only_the_missing_runs(short_config, tmp_path):
    cfg = cfgmod.load_config(short_config)
    store = tmp_path / "store"
    full = camp.run_campaign(cfg, store=store)
    assert full.computed == 6 and full.reused == 0 and full.complete
    lines = (store / "runs.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["index"] for x in lines) == list(range(6))
    # lose two runs, and leave a torn line as a killed campaign would
    (store / "runs.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][:25])
    again = camp.run_campaign(cfg, store=store, resume=True)
    assert again.computed == 2 and again.reused == 4
    assert _params(again) == _params(full) and _outcomes(again) == _outcomes(full)
    assert len(camp.CampaignStore(store).records()) == 6
    # more runs later: only the new ones
    more = camp.run_campaign(cfg, runs=7, store=store, resume=True)
    assert more.computed == 1 and more.reused == 6


def test_a_store_in_use_by_another_run_is_refused_and_released_after_a_run(short_config, tmp_path):
    """Two `campaign --resume` on one store computed the same runs twice: the store is locked for a run (flock),
    a second run is refused before any work, and the lock is released when a run ends (even by an error)."""
    import fcntl

    cfg = cfgmod.load_config(short_config)
    store = tmp_path / "store"
    camp.run_campaign(cfg, runs=2, store=store)
    before = (store / "runs.jsonl").read_bytes()
    with open(store / ".lock", "a") as holder:             # another run holds the store
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)

        def no_run(*args):
            raise AssertionError("a run was computed while another campaign held the store")
        with pytest.raises(InputError, match=r"^--store: .*store is in use by another campaign run \(it holds "):
            camp.run_campaign(cfg, runs=3, store=store, resume=True, task=no_run)
    assert (store / "runs.jsonl").read_bytes() == before
    with pytest.raises(InputError, match=r"^--store: .* already holds a campaign"):   # refused, and unlocked
        camp.run_campaign(cfg, runs=3, store=store)
    assert camp.run_campaign(cfg, runs=3, store=store, resume=True).computed == 1       # the lock was released
    with open(store / ".lock", "a") as probe:             # and nothing holds it once the run has returned
        fcntl.flock(probe, fcntl.LOCK_EX | fcntl.LOCK_NB)


@pytest.mark.parametrize("change, match", [
    ({"resume": False}, r"--store: .* already holds a campaign \(6 runs\): add --resume"),
    ({"seed": 5}, r"--resume: .* holds another campaign"),
])
def test_store_of_another_campaign_is_refused(short_config, tmp_path, change, match):
    cfg = cfgmod.load_config(short_config)
    camp.run_campaign(cfg, store=tmp_path / "s")
    before = (tmp_path / "s" / "runs.jsonl").read_bytes()
    kwargs = {"resume": True, **change}
    with pytest.raises(InputError, match=match):
        camp.run_campaign(cfg, store=tmp_path / "s", **kwargs)
    assert (tmp_path / "s" / "runs.jsonl").read_bytes() == before


@pytest.mark.parametrize("kwargs, match", [
    ({"workers": 0}, r"--workers: expected an integer >= 1"),
    ({"runs": 0}, r"--runs: expected an integer >= 1"),
    ({"seed": -1}, r"--seed: expected an integer >= 0"),
    ({"resume": True}, r"--resume: needs --store"),
])
def test_bad_runner_options(short_config, kwargs, match):
    with pytest.raises(InputError, match=match):
        camp.run_campaign(cfgmod.load_config(short_config), **kwargs)


# -- Dask -----------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def serial_result(tmp_path_factory):
    path = tmp_path_factory.mktemp("serial") / "campaign.toml"
    path.write_text(_config_text())
    return path, camp.run_campaign(cfgmod.load_config(path))


def test_two_worker_local_cluster_gives_the_in_process_results(serial_result):
    """Same seed, different worker count: the same parameters and the same outcomes."""
    path, serial = serial_result
    par = camp.run_campaign(cfgmod.load_config(path), workers=2)
    assert par.workers == "LocalCluster, 2 workers" and par.complete
    assert _params(par) == _params(serial)
    assert _outcomes(par) == _outcomes(serial)
    assert par.summary["controllers"] == serial.summary["controllers"]


def test_a_killed_worker_loses_nothing(serial_result, tmp_path):
    """The worker running run 2 dies (os._exit) the first time: the task moves to another worker."""
    path, serial = serial_result
    marker = tmp_path / "killed-once"

    def dies_once(*args):
        import os as _os

        from flexcert.reports.campaign import campaign_run

        if args[3] == 2 and not _os.path.exists(marker):
            open(marker, "w").close()
            _os._exit(1)
        return campaign_run(*args)

    res = camp.run_campaign(cfgmod.load_config(path), workers=2, store=tmp_path / "s", task=dies_once)
    assert marker.exists()
    assert res.complete and res.summary["errors"] == 0
    assert _params(res) == _params(serial) and _outcomes(res) == _outcomes(serial)
    assert len(camp.CampaignStore(tmp_path / "s").records()) == 6


def test_a_run_that_fails_twice_is_recorded_as_an_error(serial_result, tmp_path):
    path, _ = serial_result

    def always_dies(*args):
        import os as _os

        from flexcert.reports.campaign import campaign_run

        if args[3] == 1:
            _os._exit(1)
        return campaign_run(*args)

    res = camp.run_campaign(cfgmod.load_config(path), runs=3, workers=2, store=tmp_path / "s", task=always_dies)
    errors = {r["index"]: r["error"] for r in res.records if r["error"]}
    assert list(errors) == [1] and "KilledWorker" in errors[1]
    assert res.complete and res.summary["errors"] == 1
    assert set(camp.CampaignStore(tmp_path / "s").records()) == {0, 1, 2}


# -- the command ----------------------------------------------------------------------------------------------

def _cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "flexcert", "campaign", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint, **kw)


@pytest.mark.parametrize("workers", [1, 2])
def test_interrupt_exits_130_and_resume_completes(tmp_path, workers, serial_result):
    path, serial = serial_result
    store = tmp_path / "store"
    proc = _cli(path, "--store", store, "--workers", workers)
    runs = store / "runs.jsonl"

    def two_runs_stored():
        return runs.exists() and len(runs.read_text().splitlines()) >= 2

    # synchronise on the store (two runs written), not on time; the deadline only stops a hung child (a loaded
    # machine took minutes to start a 2-worker cluster)
    deadline = time.time() + 900
    while time.time() < deadline and proc.poll() is None and not two_runs_stored():
        time.sleep(0.05)
    proc.send_signal(signal.SIGSTOP)          # frozen before it can store the rest: the interrupt lands mid-campaign
    assert two_runs_stored() and proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)           # pending while stopped, handled first on continuing
    proc.send_signal(signal.SIGCONT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "add --resume" in err
    stored = len(camp.CampaignStore(store).records())
    assert 2 <= stored < 6
    proc = _cli(path, "--store", store, "--resume", "--json", tmp_path / "c.json")
    out, err = proc.communicate(timeout=300)
    d = json.loads((tmp_path / "c.json").read_text())
    assert d["format"] == camp.CAMPAIGN_FORMAT
    assert d["computed"] == 6 - stored and d["reused"] == stored
    assert {r["index"]: r["parameters"] for r in d["runs"]} == _params(serial)
    assert proc.returncode == 1 and "singular-perturbation" in out   # unstable runs: exit 1


def test_cli_writes_report_json_and_replays(tmp_path, serial_result):
    path, serial = serial_result
    html, js, store = tmp_path / "c.html", tmp_path / "c.json", tmp_path / "st"
    proc = _cli(path, "--html", html, "--json", js, "--store", store, "-q")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    page = html.read_text()
    for anchor in ('id="fig-outcomes"', 'id="fig-prediction"', 'id="worst-table"', "replays run"):
        assert anchor in page
    headline = camp.campaign_verdict(serial.summary)["headline"]
    assert headline.startswith("UNSTABLE RUNS: singular-perturbation ")
    assert f'<div class="banner fail" id="verdict">{headline}</div>' in page      # the headline verdict, in red
    table = page[page.index('id="worst-table"'):page.index("</table>", page.index('id="worst-table"'))]
    observed = re.findall(r"<td>([^<]*)</td></tr>", table)                          # the last column of each row
    assert observed and "—" not in observed                                         # a number, or why there is none
    worst = sorted((store / "worst").glob("run-*.toml"))
    assert worst
    bad = [w for w in serial.summary["controllers"]["singular-perturbation"]["worst"] if not w["observed_stable"]]
    replay = store / "worst" / f"run-{bad[0]['index']:05d}.toml"
    proc = subprocess.run([sys.executable, "-m", "flexcert", "simulate", str(replay), "--controller",
                           "singular-perturbation"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and ("DIVERGED" in proc.stdout or "UNSTABLE" in proc.stdout), proc.stdout


@pytest.mark.parametrize("args, match", [
    (["--workers", "0"], "--workers: expected an integer >= 1"),
    (["--resume"], "--resume: needs --store"),
    (["--workers", "2", "--scheduler", "tcp://x:1"], "not allowed with argument"),
])
def test_cli_bad_options_exit_2(short_config, args, match):
    proc = _cli(short_config, *args)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_needs_a_campaign_table(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(EXAMPLE.read_text().split("[campaign]")[0])
    proc = _cli(path)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "campaign: missing table [campaign]" in err


# -- the claim of the issue: prediction against outcome near the SP limit -------------------------------------

@pytest.mark.heavy
def test_linear_prediction_agrees_with_the_nonlinear_outcome_near_the_sp_limit(tmp_path, exhaustive):
    """SP at its limit (1 kHz, one sample of delay), stiffness ±25 %: about half unstable, and the
    linearized prediction agrees with the nonlinear sampled-data simulation in ≥ 90 % of runs."""
    runs = 200 if exhaustive else 24
    path = tmp_path / "c.toml"
    path.write_text(_config_text(runs=runs, duration=1.5, controllers="singular-perturbation"))
    res = camp.run_campaign(cfgmod.load_config(path), workers=2)
    c = res.summary["controllers"]["singular-perturbation"]
    assert c["runs"] == runs and res.summary["errors"] == 0
    assert 0.25 * runs <= c["predicted_stable"] <= 0.75 * runs
    assert c["agreement"] >= 0.9, c


def test_joining_an_existing_scheduler(serial_result):
    from distributed import LocalCluster

    path, serial = serial_result
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0", processes=True) as cluster:
        res = camp.run_campaign(cfgmod.load_config(path), runs=3, scheduler=cluster.scheduler_address)
    assert res.workers == f"scheduler {cluster.scheduler_address}" and res.complete
    assert _params(res) == {i: p for i, p in _params(serial).items() if i < 3}


def test_an_unreachable_scheduler_is_an_input_error(short_config):
    with pytest.raises(InputError, match="--scheduler: cannot connect to 'nowhere://x'"):
        camp.run_campaign(cfgmod.load_config(short_config), scheduler="nowhere://x")


def test_worst_runs_rank_unstable_first_then_by_error():
    spec = camp.CampaignSpec(4, 0, ("decoupling",))

    def rec(i, stable, err):
        return {"index": i, "wall_time": 1.0, "error": None, "results": [
            {"controller": "decoupling", "linear_stable": True, "observed_stable": stable, "diverged": False,
             "agrees": stable, "torque_limit_hit": False, "force_in_window": False, "max_error": err,
             "growth_rate": -1.0, "observed_growth_rate": None}]}

    s = camp.summarize([rec(0, True, 0.0), rec(1, True, 0.5), rec(2, False, 0.1), rec(3, False, None)], spec)
    c = s["controllers"]["decoupling"]
    assert [w["index"] for w in c["worst"]] == [3, 2, 1, 0]       # a zero error is the best, not the worst
    assert c["agree"] == 2 and c["false_stable"] == 2 and c["agreement"] == 0.5


def _summary(**counts):
    base = {"runs": 10, "observed_stable": 10, "growing": 0, "diverged": 0, "false_stable": 0}
    return {"errors": counts.pop("errors", 0), "controllers": {name: dict(base, **c) for name, c in counts.items()}}


@pytest.mark.parametrize("summary, unstable, headline", [
    (_summary(decoupling={}, **{"singular-perturbation": {}}), False,
     "EVERY RUN OBSERVED STABLE: decoupling 10/10, singular-perturbation 10/10"),
    (_summary(decoupling={}, **{"singular-perturbation": {"observed_stable": 2, "growing": 3, "diverged": 5,
                                                          "false_stable": 1}}), True,
     "UNSTABLE RUNS: singular-perturbation 8 of 10 (3 growing, 5 diverged; 1 predicted stable); observed stable: "
     "decoupling 10/10"),
    (_summary(decoupling={"observed_stable": 9, "diverged": 1}), True, "UNSTABLE RUNS: decoupling 1 of 10 (0 growing, 1 diverged)"),
    (_summary(decoupling={}, errors=1), True, "RUNS FAILED: 1 run failed with an error; observed stable: decoupling 10/10"),
])
def test_the_campaign_headline_names_what_was_observed(summary, unstable, headline):
    verdict = camp.campaign_verdict(summary)
    assert verdict == {"unstable": unstable, "headline": headline}


def test_the_outcome_histogram_counts_runs_in_whole_numbers(serial_result):
    from flexcert.reports.campaign_report import _histogram

    fig = _histogram(serial_result[1].to_dict())
    for ax in fig.axes:
        ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] <= t <= ax.get_ylim()[1]]
        assert len(ticks) >= 2 and all(float(t).is_integer() for t in ticks), ticks


def test_the_worst_runs_say_why_a_run_has_no_observed_growth_rate(serial_result):
    from flexcert.reports.campaign_report import render_campaign_html

    d = serial_result[1].to_dict()
    worst = d["summary"]["controllers"]["singular-perturbation"]["worst"]
    worst[0].update(diverged=True, observed_stable=False, observed_growth_rate=None, settled=False)
    worst[1].update(diverged=False, observed_stable=True, observed_growth_rate=None, settled=True)
    page = render_campaign_html(d)
    table = page[page.index('id="worst-table"'):page.index("</table>", page.index('id="worst-table"'))]
    observed = re.findall(r"<td>([^<]*)</td></tr>", table)
    assert "— (diverged)" in observed and f"— (settled: joint speeds below {camp.SETTLED_SPEED:g} rad/s)" in observed


def _report_settings(config_json, config_path, sha256, index, runs=None, seed=None):
    s = sim.current_settings()
    return {"index": index, "parameters": None, "results": [], "wall_time": 0.0, "error": None,
            "settings": [s.jets, s.compile]}


@pytest.mark.parametrize("workers", [1, 2])
def test_the_workers_run_with_the_callers_settings(workers, monkeypatch):
    """From review: a worker process starts with the default settings; the caller's (configure) reach each task,
    in-process and on a cluster, and the environment does not override them."""
    monkeypatch.setenv("FLEXCERT_JETS", "exact")
    cfg = cfgmod.load_config(EXAMPLE)
    with sim.configured(jets="differences", compile=False):
        res = camp.run_campaign(cfg, runs=2, workers=workers, task=_report_settings)
    assert [r["settings"] for r in res.records] == [["differences", False]] * 2
