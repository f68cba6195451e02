"""The runnable examples of docs/extending.md: each ``python`` block is executed as it stands, in a fresh
process (a block registers its classes, which must not leak into other tests)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
#: each block's file, named on its first line (``# rail.py``)
FILES = [re.match(r"# (\w+\.py)\n", block).group(1) for block in BLOCKS]


def test_the_page_has_the_three_examples():
    assert FILES == ["no_feedforward.py", "rail.py", "by_name.py"]
    assert "class NoFeedforward" in BLOCKS[0] and "def expressions" in BLOCKS[1] and "[plugins]" in BLOCKS[2]


def _write_files(folder: Path) -> None:
    for name, block in zip(FILES, BLOCKS):
        (folder / name).write_text(block)


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=["a torque law", "a dynamics backend and a task",
                                                          "from a config, by name"])
def test_an_example_of_the_extending_page_runs(index, tmp_path):
    _write_files(tmp_path)                              # the plugins a config names are beside it
    proc = subprocess.run([sys.executable, FILES[index]], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_a_broken_example_would_fail(tmp_path):
    """The check itself: an example whose claim is false exits non-zero."""
    _write_files(tmp_path)
    script = tmp_path / FILES[0]
    script.write_text(BLOCKS[0].replace('result.rhs.startswith("casadi-compiled")', 'result.rhs.startswith("python")'))
    assert subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True).returncode != 0


def test_a_config_with_a_plugin_that_changed_is_refused_by_the_checker(tmp_path):
    """The plugin is an input of the certificate: edited after certify, flexcert check names the inputs."""
    _write_files(tmp_path)
    assert subprocess.run([sys.executable, FILES[2]], cwd=tmp_path, capture_output=True).returncode == 0
    rail = tmp_path / "rail.py"
    rail.write_text(rail.read_text().replace("(30.0, 10.0)", "(30.0, 11.0)"))
    proc = subprocess.run([sys.executable, "-m", "flexcert", "check", "rail.json", "--config", "rail.toml"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 1 and "inputs" in proc.stdout + proc.stderr, proc.stdout + proc.stderr


def test_every_design_section_the_code_cites_is_in_the_repository():
    """The code cites "DESIGN §N": docs/design.md (in the repository) has each of those sections."""
    root = PAGE.parents[1]
    design = (root / "docs" / "design.md").read_text()
    headings = set(re.findall(r"^## (\d+)\. ", design, flags=re.M))
    cited = set()
    for folder in ("sim", "tuning", "verify", "reports", "flexcert", "benchmarks"):
        for path in (root / folder).rglob("*.py"):
            cited |= set(re.findall(r"DESIGN §(\d+)", path.read_text()))
    assert cited and cited <= headings, sorted(cited - headings)
