"""docs/cycle.md: its tutorial's code blocks run (their own asserts check the numbers)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "cycle.md"


@pytest.mark.slow
def test_cycle_tutorial_blocks_run(capsys):
    blocks = re.findall(r"^```python\n(.*?)^```", DOC.read_text(encoding="utf-8"), re.S | re.M)
    assert len(blocks) >= 6
    ns: dict = {"__name__": "__cycle_tutorial__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/cycle.md, python block {i + 1}", "exec"), ns)
    out = capsys.readouterr().out
    assert "True converged" in out and "free_key_out_of_bounds" in out
