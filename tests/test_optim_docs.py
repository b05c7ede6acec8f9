"""docs/sensitivity.md, docs/optimization.md, docs/optimal-control.md: their worked
examples' code blocks run (their own asserts check the numbers) and the figures they
show exist."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _run(page: str, tmp_path, monkeypatch):
    text = (DOCS / page).read_text(encoding="utf-8")
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert blocks
    for img in re.findall(r"\]\((img/[^)]+)\)", text):
        assert (DOCS / img).is_file(), img
    monkeypatch.chdir(tmp_path)          # the examples write their figures here
    ns: dict = {"__name__": f"__{page}__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/{page}, python block {i + 1}", "exec"), ns)
    return ns


@pytest.mark.slow
def test_sensitivity_page(tmp_path, monkeypatch, capsys):
    _run("sensitivity.md", tmp_path, monkeypatch)
    assert (tmp_path / "tornado_power.png").is_file()
    assert "elasticity" in capsys.readouterr().out


@pytest.mark.slow
def test_optimization_page(tmp_path, monkeypatch, capsys):
    ns = _run("optimization.md", tmp_path, monkeypatch)
    assert ns["r"].converged and (tmp_path / "history.png").is_file()
    out = capsys.readouterr().out
    assert "True 1042.16" in out


@pytest.mark.slow
def test_optimal_control_page(tmp_path, monkeypatch, capsys):
    ns = _run("optimal-control.md", tmp_path, monkeypatch)
    assert ns["r"].converged and (tmp_path / "optimal_load.png").is_file()
    assert "gain 9.3" in capsys.readouterr().out
