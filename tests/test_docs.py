"""The runnable examples of docs/extending.md: each ``python`` block is executed as it stands, in a fresh
process (a block registers its classes, which must not leak into other tests)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)


def test_the_page_has_the_two_examples():
    assert len(BLOCKS) == 2 and "class NoFeedforward" in BLOCKS[0] and "def expressions" in BLOCKS[1]


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=["a torque law", "a dynamics backend and a task"])
def test_an_example_of_the_extending_page_runs(index, tmp_path):
    script = tmp_path / "example.py"
    script.write_text(BLOCKS[index])
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_a_broken_example_would_fail(tmp_path):
    """The check itself: an example whose claim is false exits non-zero."""
    script = tmp_path / "example.py"
    script.write_text(BLOCKS[0].replace('result.rhs.startswith("casadi-compiled")', 'result.rhs.startswith("python")'))
    assert subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True).returncode != 0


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
