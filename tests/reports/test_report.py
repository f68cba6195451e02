"""Reports a reviewer reads: HTML (checked in headless Chromium) and PDF (checked with poppler)."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from flexcert.reports.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
IN_CI = os.environ.get("CI") == "true"


def need(tool):
    if shutil.which(tool) is None:
        if IN_CI:
            pytest.fail(f"{tool} is missing: .ci/run must install it")
        pytest.skip(f"{tool} not installed")


@pytest.fixture(scope="module")
def certified_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    paths = {k: out / f"report.{k}" for k in ("json", "html", "pdf")}
    code = main(["certify", str(EXAMPLES / "single_joint.toml"), "--json", str(paths["json"]), "--html",
                 str(paths["html"]), "--pdf", str(paths["pdf"]), "--quiet"])
    assert code == 0
    return paths


@pytest.fixture(scope="module")
def refused_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("refused")
    cfg = out / "singular.toml"
    cfg.write_text((EXAMPLES / "planar_2r.toml").read_text().replace("q_min = [-0.6, 0.6]", "q_min = [-0.6, -0.3]"))
    html = out / "report.html"
    assert main(["certify", str(cfg), "--html", str(html), "--quiet"]) == 1
    return html


def chromium(*args, timeout=90):
    profile = subprocess.run(["mktemp", "-d"], capture_output=True, text=True).stdout.strip()
    cmd = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_html_renders_in_chromium(certified_report, tmp_path):
    need("chromium")
    url = certified_report["html"].resolve().as_uri()
    shot = tmp_path / "shot.png"
    proc = chromium("--window-size=1000,1400", f"--screenshot={shot}", url)
    assert shot.exists() and shot.stat().st_size > 20_000
    from PIL import Image

    img = Image.open(shot).convert("RGB")
    colours = img.getcolors(maxcolors=1 << 20)
    assert colours is not None and len(colours) > 50                  # not a blank page
    assert any(abs(r - 0x1e) < 8 and abs(g - 0x7b) < 8 and abs(b - 0x34) < 8 for _, (r, g, b) in colours)  # green banner
    assert "Uncaught" not in proc.stderr and not re.search(r"CONSOLE\(\d+\)", proc.stderr)
    dom = chromium("--dump-dom", url).stdout
    assert 'id="verdict"' in dom and "CERTIFIED" in dom and "NOT CERTIFIED" not in dom


def test_html_is_self_contained(certified_report):
    html = certified_report["html"].read_text()
    assert "<svg" in html and html.count("<figure") >= 4
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html)      # no network resources
    assert "<script" not in html and 'name="viewport"' in html


def test_pdf_has_pages_with_their_figures(certified_report, tmp_path):
    need("pdftoppm")
    pdf = certified_report["pdf"]
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True).stdout
    pages = int(re.search(r"Pages:\s+(\d+)", info).group(1))
    assert pages >= 4
    figure_pages = []
    for p in range(1, pages + 1):
        text = subprocess.run(["pdftotext", "-f", str(p), "-l", str(p), str(pdf), "-"], capture_output=True,
                              text=True).stdout
        assert re.search(rf"page {p} / {pages}", text)                   # page numbers
        figure_pages += [(p, int(n)) for n in re.findall(r"Figure (\d+):", text)]
    assert [n for _, n in figure_pages] == list(range(1, len(figure_pages) + 1)) and len(figure_pages) >= 4
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(pdf), str(tmp_path / "pg")], check=True)
    from PIL import Image

    for p, _ in figure_pages:       # a page that carries a figure is drawn on, not blank
        import numpy as np

        img = np.asarray(Image.open(sorted(tmp_path.glob("pg-*.png"))[p - 1]).convert("L"))
        assert (img < 200).mean() > 0.02
    text1 = subprocess.run(["pdftotext", "-f", "1", "-l", "1", str(pdf), "-"], capture_output=True, text=True).stdout
    assert "CERTIFIED" in text1 and "Guarantees" in text1


def test_report_from_saved_json_reproduces_the_html(certified_report, tmp_path):
    again = tmp_path / "again.html"
    assert main(["report", str(certified_report["json"]), "--html", str(again), "--quiet"]) == 0
    assert again.read_bytes() == certified_report["html"].read_bytes()


def test_not_certified_banner_and_failed_condition_first(refused_report):
    html = refused_report.read_text()
    assert re.search(r'class="banner fail".*?NOT CERTIFIED', html, re.S)
    table = html[html.index('id="conditions"'):]
    rows = re.findall(r"<tr class=\"([^\"]*)\"><td class=\"name\">([^<]+)</td>", table)
    assert rows[0] == ("failed", "jacobian_nonsingular")


@pytest.mark.parametrize("content, message", [
    ("{not json", "flexcert: error: certificate: not valid JSON"),
    (json.dumps({"format": "flexcert-certificate/99"}), "flexcert: error: certificate.format: expected flexcert-certificate/1"),
    (json.dumps({"hello": 1}), "flexcert: error: certificate.format: missing"),
])
def test_corrupt_or_wrong_version_json_exits_2(tmp_path, capsys, content, message):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    out = tmp_path / "r.html"
    assert main(["report", str(bad), "--html", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1
    assert not out.exists()


def test_demo_writes_everything(tmp_path, capsys):
    assert main(["demo", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    for name in ("certificate.json", "report.html", "report.pdf", "fig_simulation.svg", "fig_sp_limit.svg"):
        assert (tmp_path / "demo" / name).exists() and str(tmp_path / "demo" / name) in out
    d = json.loads((tmp_path / "demo" / "certificate.json").read_text())
    assert d["certified"] and 3.5 < d["sp_scan"]["limit_hz"][0] < 6.0
    assert {s["controller"] for s in d["simulation"]} == {"decoupling", "singular-perturbation"}
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]              # no staging folder left beside it
    before = {p.name: p.read_bytes() for p in (tmp_path / "demo").iterdir()}
    # a second run into the same folder is refused (it replaced the files silently), before any work
    assert main(["demo", str(tmp_path / "demo"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexcert: error: dir: ") and "already holds spec.toml, certificate.json" in err
    assert "use --force" in err and err.count("\n") == 1
    assert {p.name: p.read_bytes() for p in (tmp_path / "demo").iterdir()} == before
    (tmp_path / "demo" / "report.html").write_text("old")
    (tmp_path / "demo" / "notes.txt").write_text("the user's")
    assert main(["demo", str(tmp_path / "demo"), "--quiet", "--force"]) == 0        # --force replaces the set
    assert (tmp_path / "demo" / "report.html").read_text() != "old"
    assert (tmp_path / "demo" / "notes.txt").read_text() == "the user's"          # and nothing else
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]


def test_an_interrupted_demo_leaves_no_folder(tmp_path, capsys, monkeypatch):
    """Ctrl-C while the demo writes its files: neither the folder nor its staging folder is left."""
    from flexcert.reports import cli

    def interrupted(data, html, pdf, figure_dir=None):
        Path(html).write_text("half")                 # a part of the set is already written
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_write_reports", interrupted)
    assert main(["demo", str(tmp_path / "demo"), "--quiet"]) == 130
    assert capsys.readouterr().err == "flexcert: interrupted\n"
    assert list(tmp_path.iterdir()) == []


# -- the defects of a review of the demo, UR5 and refused reports ------------------------------------------


@pytest.fixture(scope="module")
def ur5_report(tmp_path_factory):
    """A UR5 certificate (no simulation; the ±0.06 rad box of ur5_cartesian_local.toml, proven in seconds, where the
    ±0.3 rad box of ur5_cartesian.toml takes 45 s: the same six-joint matrices, tables and banner) rendered to HTML
    and PDF from its JSON."""
    out = tmp_path_factory.mktemp("ur5")
    cert = out / "cert.json"
    assert main(["certify", str(EXAMPLES / "ur5_cartesian_local.toml"), "--json", str(cert), "--quiet"]) == 0
    paths = {"json": cert, "html": out / "ur5.html", "pdf": out / "ur5.pdf"}
    assert main(["report", str(cert), "--html", str(paths["html"]), "--pdf", str(paths["pdf"]), "--quiet"]) == 0
    return paths


OVERFLOW_PROBE = """<script>
addEventListener("load", () => {
  const bad = [...document.querySelectorAll("table.matrix, table.data, code.diag")].filter(
      t => t.scrollWidth > t.clientWidth + 1 || t.getBoundingClientRect().right > document.documentElement.clientWidth + 1);
  const out = document.createElement("pre");
  out.id = "probe";
  out.textContent = "matrices=" + document.querySelectorAll("table.matrix, code.diag").length + " overflow=" + bad.length +
      " page=" + (document.documentElement.scrollWidth <= document.documentElement.clientWidth);
  document.body.appendChild(out);
});
</script>"""


@pytest.mark.parametrize("width", [1000, 800])
def test_ur5_matrices_fit_the_page_in_chromium(ur5_report, tmp_path, width):
    need("chromium")
    probe = tmp_path / "probe.html"    # a copy with a measuring script; the report itself has none
    probe.write_text(ur5_report["html"].read_text().replace("</body>", OVERFLOW_PROBE + "</body>"))
    dom = chromium(f"--window-size={width},1200", "--virtual-time-budget=5000", "--dump-dom", probe.as_uri()).stdout
    found = re.search(r"matrices=(\d+) overflow=(\d+) page=(\w+)", dom)
    assert found, dom[-500:]
    assert int(found.group(1)) >= 4 and found.group(2) == "0" and found.group(3) == "true"


def test_ur5_pdf_matrices_stay_inside_the_page(ur5_report, tmp_path):
    need("pdftotext")
    box = tmp_path / "bbox.html"
    subprocess.run(["pdftotext", "-bbox", str(ur5_report["pdf"]), str(box)], check=True)
    text = box.read_text()
    width = float(re.search(r'<page width="([\d.]+)"', text).group(1))
    right = max(float(x) for x in re.findall(r'xMax="([\d.]+)"', text))
    assert right <= width - 0.5 * 51.0        # inside the right margin (1.8 cm = 51 pt), with slack
    words = re.findall(r">([^<]+)</word>", text)
    assert "-1.754e+04," in words or "-1.754e+04" in words     # K_t's entries, printed (as diag[...])


def test_banner_says_what_the_verdict_covers(ur5_report, certified_report):
    for html in (ur5_report["html"].read_text(), certified_report["html"].read_text()):
        scope = html[html.index('id="scope"'):html.index("</dl>")]
        for word in ("controller", "decoupling torque controller (11)", "time", "continuous time", "model",
                     "perfect model", "configurations"):
            assert word in scope
    assert "every configuration of the joint-space box q_min ≤ q ≤ q_max (6 joints)" in ur5_report["html"].read_text()


def test_gains_have_units_and_conditions_say_pass_or_fail(ur5_report):
    html = ur5_report["html"].read_text()
    for label in ("K<sub>d</sub> [N/m (position), N m/rad (orientation)]", "D<sub>d</sub> [N s/m (position), "
                  "N m s/rad (orientation)]", "K<sub>s</sub> [1/s]", "K<sub>t</sub> [1/s²]", "K [N m/rad]", "B [kg m²]"):
        assert label in html
    table = html[html.index('id="conditions"'):html.index("</table>", html.index('id="conditions"'))]
    solver = re.search(r'<td class="name">lmi_solver_status</td><td class="pass">pass</td>(.*?)</tr>', table)
    assert solver and solver.group(1).startswith("<td>—</td><td>—</td><td>—</td>")   # no "1 | 0.5"


def test_no_raw_json_in_the_reports(ur5_report, certified_report):
    for html in (ur5_report["html"].read_text(), certified_report["html"].read_text()):
        body = re.sub(r"<svg.*?</svg>", "", html, flags=re.S)
        assert not re.search(r"\{&#34;|\{\"|&#34;:", body)


def test_a_failure_prints_the_violation(tmp_path, capsys):
    cfg = tmp_path / "rate.toml"
    cfg.write_text((EXAMPLES / "single_joint.toml").read_text() + "\n[controller]\nrate_hz = 60.0\n")
    html = tmp_path / "r.html"
    assert main(["certify", str(cfg), "--html", str(html), "--quiet"]) == 1
    err = capsys.readouterr().err
    found = re.search(r"spectral radius (\d\.\d+) ≥ 1", err)
    assert found and float(found.group(1)) > 1.0
    assert f"<b>violated:</b> zero-order hold at 60 Hz: spectral radius {found.group(1)} ≥ 1" in html.read_text()


def test_refused_report_says_why_the_solver_did_not_run(refused_report):
    html = refused_report.read_text()
    assert "The LMI was not solved: the LMI needs jacobian_nonsingular to hold first." in html
    assert "not_run" not in html and "status not run" not in html
    assert "no N margin: the LMI was not solved" in html and "and the N margin over" not in html


def test_report_renders_from_the_bare_certificate_dict(tmp_path):
    from flexcert import sim, verify
    from flexcert.reports.render import render_html, render_pdf

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    d = verify.certify(robot, gains, verify.Box([-0.6, 0.6], [0.9, 2.2], samples=200)).to_dict()
    html = render_html(json.loads(json.dumps(d)))
    assert "carries no linearized analysis" in html and "No simulation is embedded" in html
    assert "— (not recorded)" in html
    assert render_pdf(json.loads(json.dumps(d)))[:5] == b"%PDF-"


def inked_height(pdf, tmp_path):
    """Per page: how far down the body (above the footer) the last drawn row is, as a fraction of the page."""
    import numpy as np
    from PIL import Image

    subprocess.run(["pdftoppm", "-r", "30", "-png", str(pdf), str(tmp_path / "ink")], check=True)
    out = []
    for f in sorted(tmp_path.glob("ink-*.png")):
        img = np.asarray(Image.open(f).convert("L"))
        rows = np.flatnonzero((img[: int(0.93 * img.shape[0])] < 200).any(axis=1))
        out.append(rows.max() / img.shape[0] if rows.size else 0.0)
    return out


def test_pdf_has_no_half_empty_pages(certified_report, tmp_path):
    need("pdftoppm")
    filled = inked_height(certified_report["pdf"], tmp_path)
    # figures stay in their sections (in the flow, not floated), so one that does not fit moves to the next page
    # and leaves a gap; not more than 30 % of a page
    assert all(h > 0.7 for h in filled[:-1]), filled
    assert filled[-1] > 0.3, filled                         # nor a last page with a stray row


@pytest.mark.parametrize("solver, sentence", [
    ({"solver": "clarabel", "solver_version": "0.11.1", "status": "optimal", "iterations": 3, "critical": [1, 2]},
     "Solver clarabel 0.11.1: status optimal, 3 constraint-generation rounds, 2 critical samples."),
    ({"solver": "lemma-2 closed form", "solver_version": "", "status": "optimal", "iterations": 1, "critical": [0]},
     "Solver lemma-2 closed form: status optimal, 1 constraint-generation round, 1 critical sample."),
    ({"solver": "clarabel", "status": "optimal", "iterations": None, "critical": None},
     "Solver clarabel: status optimal, 0 critical samples."),
])
def test_the_solver_sentence_has_no_stray_separator_and_singular_counts(solver, sentence):
    """'clarabel ,' without its version and 'lemma-2 closed form :' with a stray space; 'round(s)', 'sample(s)'."""
    from flexcert.reports.render import _lmi_sentence

    assert _lmi_sentence(solver) == sentence


#: the section each figure belongs to, by the first words of its caption (independent of the template)
FIGURE_SECTIONS = {"Pole map": "Torque loop and the singular-perturbation limit",
                   "Singular-perturbation stability limit": "Torque loop and the singular-perturbation limit",
                   "The loop as implemented": "Torque loop and the singular-perturbation limit",
                   "Simulation:": "Simulation", "Design:": "Design", "σ": "Region", "N margin": "Region"}


def sections_of_figures(pdf) -> list[tuple[str, str]]:
    """(caption, the section heading last seen before it) for every figure, in the PDF's reading order."""
    text = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
    section, out = None, []
    for line in text.splitlines():
        heading = re.match(r"^\d+\.\s+(\S.*)$", line.strip())
        if heading:
            section = heading.group(1).replace("’", "'")
        caption = re.match(r"^Figure \d+:\s+(.*)$", line.strip())
        if caption:
            out.append((caption.group(1), section))
    return out


def test_pdf_figures_stay_in_their_sections(certified_report):
    """Issue 28: the pole map floated into "Region", the SP-limit plot split the errata list."""
    need("pdftotext")
    found = sections_of_figures(certified_report["pdf"])
    assert len(found) >= 4
    for caption, section in found:
        expected = [s for prefix, s in FIGURE_SECTIONS.items() if caption.startswith(prefix)]
        assert expected and section == expected[0], (caption, section)


def test_pdf_states_each_guarantee_once_with_its_formula_typeset(certified_report):
    need("pdftotext")
    text = subprocess.run(["pdftotext", str(certified_report["pdf"]), "-"], capture_output=True, text=True).stdout
    flat = " ".join(text.split())
    cert = json.loads(certified_report["json"].read_text())
    for plain in ("V_c(t) − V_c(0) ≤ ∫ ė_xᵀF_ext dt", "sqrt(2 V_c(0) / λ_min(K_d))", "‖e_x(t)‖ ≤ γ ‖z₀‖"):
        assert any(plain in g for g in cert["guarantees"])           # the certificate's words carry the formula
        assert plain not in flat                                     # the PDF typesets it instead, once
    for head in ("Passivity:", "Error bound:", "Torque-error gain:"):
        assert flat.count(head) == 1
    assert "is passive with storage" in flat and "K_t + K B" not in flat and "[[0, I]" not in flat   # errata typeset


def test_pdf_simulation_table_has_the_html_columns(certified_report):
    need("pdftotext")
    flat = " ".join(subprocess.run(["pdftotext", str(certified_report["pdf"]), "-"], capture_output=True,
                                   text=True).stdout.split())
    for row in ("cascade residual", "ideal deviation", "rise", "passivity violation [J]", "margin at the final pose"):
        assert row in flat
    html = certified_report["html"].read_text()
    assert all(h in html for h in ("max V<sub>c</sub> rise", "passivity violation [J]", "margin at the final pose"))


def test_negative_zero_prints_as_zero_and_diagonal_matrices_as_diag():
    from flexcert.reports.render import _diagonal_text, _num

    assert _num(-0.0) == "0" and _num(-0.0, "%.3e") == "0.000e+00" and _num(-1e-300) == "-1e-300"
    assert _diagonal_text([[1500.0, 0.0], [0.0, 60.0]]) == "diag[1500, 60]"
    assert _diagonal_text([[1500.0, 1e-17], [-1e-17, 60.0]]) == "diag[1500, 60] (off-diagonal entries ≤ 1.0e-17)"
    assert _diagonal_text([[1500.0, 1e-6], [0.0, 60.0]]) is None          # a real coupling is a matrix
    assert _diagonal_text([[3.0]]) is None and _diagonal_text([[1.0, 0.0]]) is None


def test_reports_show_diagonal_gains_as_diag_and_passes_without_amber(ur5_report):
    html = ur5_report["html"].read_text()
    gains = html[html.index('id="gains"'):html.index("</table>", html.index('id="gains"'))]
    assert "diag[" in gains and "<table class=\"matrix\">" not in gains     # K_s, K_t of the UR5 are diagonal
    rows = re.findall(r'<tr class="([^"]*)"><td class="name">[^<]+</td><td class="(\w*)">(\w+)</td>', html)
    assert rows and all(cls != "note" for cls, _, result in rows if result == "pass")
    assert any(cls == "note" and result == "note" for cls, _, result in rows)     # paper_Kt_positive, not met


def test_a_diverged_run_shows_no_lyapunov_rise_or_passivity_number(certified_report):
    from flexcert.reports.render import render_html

    d = json.loads(certified_report["json"].read_text())
    run = d["simulation"][1]
    run.update(diverged=True, lyapunov_max_increase=6.23e304, passivity_max_violation=1e300,
               message="diverged at t = 0.31 s")
    html = render_html(d)
    table = html[html.index('id="simulations"'):html.index("</table>", html.index('id="simulations"'))]
    assert "6.23e+304" not in table and "1.00e+300" not in table and table.count("— (diverged)") == 2


def test_pdf_matrices_are_typeset_at_reading_size(certified_report, tmp_path):
    """Issue 28: P and Q were printed at 8 pt in a 9.5 pt report; their entries are now 9 pt (poppler's word boxes
    are as tall as the font size)."""
    need("pdftotext")
    box = tmp_path / "bbox.html"
    subprocess.run(["pdftotext", "-bbox", str(certified_report["pdf"]), str(box)], check=True)
    words = re.findall(r'<word xMin="[\d.]+" yMin="([\d.]+)" xMax="[\d.]+" yMax="([\d.]+)">([^<]+)</word>',
                       box.read_text())
    P = json.loads(certified_report["json"].read_text())["matrices"]["P"]
    entry = "%.4g" % P[0][1]
    heights = [float(b) - float(a) for a, b, w in words if w == entry]
    assert heights and min(heights) >= 8.9, (entry, heights)


def test_the_units_of_the_gains_come_from_the_task():
    """Each task declares its runs of coordinates and which are angles; the units follow (they were guessed from
    the joint count: a UR5 with a position task printed "N m/rad (orientation)")."""
    from flexcert import sim
    from flexcert.reports import render

    ur5 = sim.UrdfRobot("builtin:ur5", [15000.0] * 6, [0.5] * 6, "cartesian", "tool0")
    position = sim.FlexiblePlant(ur5.dynamics, sim.PositionTask(3), ur5.K, ur5.B)
    joint = sim.UrdfRobot("builtin:ur5", [15000.0] * 6, [0.5] * 6, "joint")
    cases = {"pose": (ur5, "N/m (position), N m/rad (orientation)"), "position": (position, "N/m"),
             "joint": (joint, "N m/rad"), "planar-3r": (sim.planar_3r(task="cartesian"), "N/m (x, y), N m/rad (φ)")}
    for name, (robot, kd) in cases.items():
        units = render._units(robot.describe())
        assert units["Kd"] == kd, name
        assert units["Dd"] == kd.replace("N/m", "N s/m").replace("N m/rad", "N m s/rad"), name
    old = ur5.describe()
    del old["coordinate_groups"]                       # a certificate of an earlier version: runs from `angular`
    assert render._units(old)["Kd"] == "N/m (x1, x2, x3), N m/rad (x4, x5, x6)"
