"""Progress lines for a terminal and for a log (issue 28: a 15-minute proof was silent in CI logs, and its count
was against the cell budget, not a fraction of the work)."""

import io

import pytest

from flexcert.reports.progress import Progress


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def log_progress(interval=30.0):
    clock, out = Clock(), io.StringIO()
    return Progress(False, stream=out, clock=clock, interval=interval, terminal=False), clock, out


def test_a_log_gets_a_line_per_interval_with_the_proven_share_and_the_time_left():
    p, clock, out = log_progress()
    for k in range(1, 121):                                     # one cell a second, 0.5 % of the volume each
        clock.now = float(k)
        p("implemented", k, 20000)
        p("implemented-proven", 5000 * k, 1_000_000)
    lines = out.getvalue().splitlines()
    assert len(lines) == 4                                      # at 30, 60, 90 and 120 s: none before 30 s
    assert lines[0] == ("flexcert: progress: implemented loop: 15.0 % of the set points × parameters proven; "
                        "30 cells evaluated (budget 20000) (29 s, about 2 min 44 s left at the rate so far)")
    assert lines[-1].startswith("flexcert: progress: implemented loop: 60.0 % of the set points")


def test_a_short_run_prints_nothing_to_a_log():
    p, clock, out = log_progress()
    for k in range(100):
        clock.now = 0.29 * k                                    # 28.7 s in all
        p("region", k, 100)
    p.finish()
    assert out.getvalue() == ""


@pytest.mark.parametrize("stage, done, total, text", [
    ("region", 250, 1000, "sampling region: 250/1000 samples (25.0 %, 40 s, about 2 min 0 s left at the rate so far)"),
    ("campaign", 3, 200, "campaign: 3/200 runs (1.5 %, 40 s, about 43 min 47 s left at the rate so far)"),
    ("check", 10, 10, "checking the certificate: 10/10 cells (100.0 %, 40 s)"),
    ("coverage", 513, 50000, "box coverage: 513 cells evaluated (budget 50000), 40 s"),
    ("lmi", 2, 7, "LMI: constraint-generation round 2, 7 block(s), 40 s"),
])
def test_each_stage_reads_as_a_fraction_where_there_is_one(stage, done, total, text):
    p, clock, out = log_progress()
    p(stage, 0, total)
    clock.now = 40.0
    p(stage, done, total)
    assert out.getvalue() == f"flexcert: progress: {text}\n"


def test_a_terminal_line_is_rewritten_in_place_and_quiet_prints_nothing():
    clock, out = Clock(), io.StringIO()
    p = Progress(False, stream=out, clock=clock, terminal=True)
    p("coverage", 3, 100)
    p("coverage-proven", 250_000, 1_000_000)
    p.finish()
    text = out.getvalue()
    assert text.startswith("\rbox coverage: 3 cells") and "\rbox coverage: 25.0 % of the box proven" in text
    assert text.endswith("\n") and text.count("\n") == 1
    quiet = io.StringIO()
    q = Progress(True, stream=quiet, clock=clock, interval=0.0, terminal=False)
    clock.now = 100.0
    q("region", 1, 2)
    assert quiet.getvalue() == ""


def test_a_new_stage_starts_its_own_clock_and_share():
    p, clock, out = log_progress(interval=10.0)
    clock.now = 5.0
    p("coverage", 10, 100)
    p("coverage-proven", 900_000, 1_000_000)
    clock.now = 20.0
    p("implemented", 1, 400)                                   # the coverage's 90 % is not the proof's
    assert out.getvalue() == "flexcert: progress: implemented loop: 1 cells evaluated (budget 400), 0 s\n"
