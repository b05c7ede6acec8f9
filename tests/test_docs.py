"""The documentation: it builds, its tutorial runs, its tables match the
library, and nothing the project ships or prints cites a document outside
the repository.

This file is the one place allowed to hold the names of such documents
(it has to, to look for them).
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import linear_engine as le
from linear_engine import cli
from linear_engine import reference as ref
from linear_engine.solvers import DEFAULT_TOL

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
THIS = Path(__file__).resolve()

# Documents that live outside the repository and must never be cited: the
# working notes and the transcript of the paper the project was built from.
OUTSIDE = re.compile(r"design\.md|paper\.md|design notes|working notes", re.IGNORECASE)
# Local paths of a development machine.
LOCAL_PATH = re.compile(r"(?<![\w.~])/(?:work|home|Users|mnt|srv)/[\w.-]+", re.IGNORECASE)
# A Markdown document named in text: it must be a file of the repository.
MD_NAME = re.compile(r"[\w./-]*[\w-]\.md\b", re.IGNORECASE)
# Files the package writes (names of outputs, not citations).
OUTPUT_NAMES = {"report.md"}
# docs/page.md, "Section" (or 'Section'): the page must have that heading.
CITATION = re.compile(r"""docs/([\w-]+\.md),\s*(?:"([^"\n]+)"|'([^'\n]+)')""")
PAGES = ("index.md", "model.md", "cycle.md", "reference.md", "numerics.md", "solver-study.md",
         "sensitivity.md", "optimization.md", "optimal-control.md", "tutorial.md", "api.md",
         "changelog.md")


def _text_files() -> list[Path]:
    """Every text file of the repository the project ships or keeps (not this one)."""
    files = [ROOT / name for name in ("README.md", "CHANGELOG.md", "CITATION.cff", "LICENSE",
                                      "mkdocs.yml", "pyproject.toml", ".ci/run")]
    for folder in ("linear_engine", "docs", "tests", "benchmarks", "scripts"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix in (
                    ".py", ".toml", ".md", ".js", ".yml", ".cff", ".txt", ".cfg", ".sh", ""):
                files.append(path)
    return [f for f in files if f.is_file() and f.resolve() != THIS]


def _headings(page: Path) -> set[str]:
    text = page.read_text(encoding="utf-8")
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)      # not inside code blocks
    return {m.group(1).strip() for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, re.M)}


def _md_resolves(name: str, where: Path | None) -> bool:
    if Path(name).name in OUTPUT_NAMES:
        return True
    bases = [ROOT, DOCS] + ([where.parent] if where is not None else [])
    return any((base / name).is_file() for base in bases)


def _outside_references(text: str, where: Path | None = None) -> list[str]:
    """What in ``text`` refers to a document outside the repository."""
    found = [m.group(0) for m in OUTSIDE.finditer(text)]
    found += [m.group(0) for m in LOCAL_PATH.finditer(text)]
    found += [m.group(0) for m in MD_NAME.finditer(text) if not _md_resolves(m.group(0), where)]
    for m in CITATION.finditer(text):
        page, section = DOCS / m.group(1), m.group(2) or m.group(3)
        if not page.is_file():
            found.append(m.group(0))
        elif section not in _headings(page):
            found.append(f"{m.group(0)} (no such heading in docs/{m.group(1)})")
    return found


# -- (1) the site builds ---------------------------------------------------------
def test_mkdocs_build_strict(tmp_path):
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        pytest.importorskip(module, reason=f"{module} is not installed: install the docs "
                                           "extra (pip install -e '.[docs]'; '.[test]' has it)")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1",
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in (
                   os.environ.get("PYTHONPATH"),) if p]))
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                           "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir",
                           str(tmp_path / "site")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for page in PAGES:
        html = tmp_path / "site" / ("index.html" if page == "index.md" else
                                    f"{page[:-3]}/index.html")
        assert html.is_file(), page
    api = (tmp_path / "site" / "api" / "index.html").read_text(encoding="utf-8")
    for name in ("linear_engine.stroke.simulate", "linear_engine.solvers.solve",
                 "linear_engine.reference.lam_star", "linear_engine.params.EngineParams",
                 "linear_engine.results.SolveResult", "linear_engine.results.Cause",
                 "linear_engine.solvers.default_start", "linear_engine.solvers.tol_floor",
                 "linear_engine.second_order.curvature", "linear_engine.collection.cases",
                 "linear_engine.study.run_study", "linear_engine.sweeps.sweep",
                 "linear_engine.io.figure_path", "linear_engine.plotting.stroke_figure",
                 "linear_engine.cycle.simulate_cycle", "linear_engine.cycle_solvers.solve_cycle",
                 "linear_engine.cycle_solvers.operating_point",
                 "linear_engine.sensitivities.sensitivity", "linear_engine.optimization.optimize",
                 "linear_engine.optimal_control.optimal_load", "linear_engine.batch.simulate_many",
                 "linear_engine.batch.solve_many", "linear_engine.cycle_comparison.compare_cycle",
                 *(f"linear_engine.solvers.{le.solvers._MODULE.get(m, m)}.Options"
                   for m in le.METHODS)):
        assert f'id="{name}"' in api, f"{name} missing from the API reference"


def test_pages_are_in_the_nav_and_cited_sections_exist():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    for page in PAGES:
        assert (DOCS / page).is_file(), page
        assert page in config, f"{page} is not in the nav of mkdocs.yml"
    # The headings the code cites by name.
    assert "Keys" in _headings(DOCS / "model.md")
    assert {"Known values", "Why the printed Eq. 3 cannot give 1.461"} <= _headings(
        DOCS / "reference.md")
    assert {"Tolerance schedule", "The heuristic's order", "CasADi facts"} <= _headings(
        DOCS / "numerics.md")


# -- (2) the tutorial runs ---------------------------------------------------------
def _python_blocks(page: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"), re.S | re.M)


def test_tutorial_code_blocks_run(tmp_path, monkeypatch, capsys):
    blocks = _python_blocks(DOCS / "tutorial.md")
    assert len(blocks) >= 6
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__tutorial__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/tutorial.md, python block {i + 1}", "exec"), ns)
    out = capsys.readouterr().out
    p = le.EngineParams.from_preset("paper-eq3")

    # One stroke: "overshoots x_s by about 6.6 micrometres", dx_max/dlam "about -0.0163 m".
    s = ns["s"]
    assert s.x_max == pytest.approx(ref.x_max(p, 1.04), abs=1e-12)
    assert 6.5e-6 < s.x_max - p.x_s < 6.7e-6
    assert s.dx_max_dlam == pytest.approx(ref.dx_max_dlam(p, 1.04), rel=1e-7)
    assert s.dx_max_dlam == pytest.approx(-0.0163, abs=1e-4)
    # "one Newton step from here would land within about 1e-7 of the answer"
    assert abs(1.04 - (s.x_max - p.x_s) / s.dx_max_dlam - ref.lam_star(p)) < 3e-7
    # "no load, so m_s does not matter"
    assert abs(le.simulate(ns["heavier"], lam=1.04).x_max - s.x_max) < 1e-12
    assert "x_m 0.02 must be > x_s" in out

    # Solve and the heuristic: the closed form.
    lam_star = ns["lam_star"]
    assert lam_star == pytest.approx(1.0404056387532, abs=1e-12)
    for r in (ns["r"], ns["h"]):
        assert r.converged and abs(r.lam - lam_star) <= 1e-10, r.message
    assert [it.lam for it in ns["h"].history[:2]] == [2.0, 1.5]          # s0 = 0.5
    # The cause and the default start: "True converged", "0.9 False
    # root_outside_bounds" (1.0 lies above lam_max), "True nan" (analytic with a load).
    assert ns["r"].cause is le.Cause.CONVERGED and "True converged" in out
    bad = ns["bad"]
    assert not bad.converged and bad.cause is le.Cause.ROOT_OUTSIDE_BOUNDS
    assert bad.lam0 == 0.9 == ns["tight"].lam_max and "0.9 False root_outside_bounds" in out
    assert ns["na"].cause is le.Cause.NOT_APPLICABLE and math.isnan(ns["na"].lam)
    # The page's cause table lists every cause of a stroke's solve, and names the cycle's.
    rows = _table_after(DOCS / "tutorial.md", "Why a solve ended: the cause")[1:]
    listed = [row[0].strip("`") for row in rows]
    text = (DOCS / "tutorial.md").read_text(encoding="utf-8")
    values = [c.value for c in le.Cause]
    assert listed == values[:len(listed)]
    assert all(f"`{v}`" in text for v in values[len(listed):])

    # compare: every method to the closed form.
    c = ns["c"]
    assert c.lam_ref == pytest.approx(lam_star, abs=1e-15)
    assert {res.method for res in c.results} == {"heuristic", "newton", "ipopt", "scipy",
                                                "analytic"}
    for res in c.results:
        assert res.converged and abs(res.lam - c.lam_ref) <= 1e-10, (res.method, res.message)

    # The paper's result: "lam* = 1.0404 < bound 1.3693", "BDC reading: lam* = 1.4610".
    assert "lam* = 1.0404 < bound 1.3693" in out and "lam* = 1.4610" in out
    bdc = ns["bdc"]
    rep = ns["rep"]
    report = Path(rep["paths"]["report"])
    assert report.is_file() and report.resolve().is_relative_to(tmp_path.resolve())
    for run in rep["presets"]["paper-bdc"]["runs"]:
        assert run["converged"] and abs(run["lam"] - ref.lam_star(bdc)) <= 1e-10
        assert round(run["lam"], 3) == 1.461

    # The sweep with a load: no closed form, so each lam against the SciPy baseline.
    t, loaded = ns["t"], ns["loaded"]
    a = t.to_array()
    assert t.all_converged and len(a) == 3
    assert (tmp_path / "out" / "map.csv").is_file()
    assert list(a["x_m"]) == [0.026, 0.03, 0.034]
    for row in a:
        base = le.solve(loaded.replace(x_m=float(row["x_m"])), "scipy")
        assert base.converged and row["lam"] == pytest.approx(base.lam, abs=1e-9)
        assert abs(row["x_max"] - p.x_s) <= DEFAULT_TOL
        assert row["energy_out"] > 0
        assert row["power"] == pytest.approx(row["energy_out"] / row["t_turn"], rel=1e-12)
    assert list(a["lam"]) == sorted(a["lam"])


# -- the pages' tables are the library's numbers -----------------------------------
def _table_after(page: Path, heading: str) -> list[list[str]]:
    """The rows (cells stripped) of the first table after ``heading``."""
    lines = page.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if re.match(rf"^#+\s+{re.escape(heading)}\s*$", line))
    rows, in_table = [], False
    for line in lines[start + 1:]:
        if line.startswith("|"):
            in_table = True
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set("-: ") for c in cells):
                rows.append(cells)
        elif in_table:
            break
    return rows


def test_keys_table_matches_engine_params_and_presets():
    rows = _table_after(DOCS / "model.md", "Keys")
    header, body = rows[0], rows[1:]
    assert header[:6] == ["key", "unit", "meaning", "rule", "`paper-eq3`", "`paper-bdc`"]
    keys = [r[0].strip("`") for r in body]
    assert keys == list(le.EngineParams.keys())
    eq3, bdc = le.EngineParams.from_preset("paper-eq3"), le.EngineParams.from_preset("paper-bdc")
    for r in body:
        key = r[0].strip("`")
        for cell, p in ((r[4], eq3), (r[5], bdc)):
            # "unset": an optional key that follows another at the time of use
            assert (getattr(p, key) is None) if cell == "unset" else float(cell) == getattr(p, key), key


def test_known_values_table_matches_the_closed_form():
    rows = _table_after(DOCS / "reference.md", "Known values")[1:]
    eq3, bdc = le.EngineParams.from_preset("paper-eq3"), le.EngineParams.from_preset("paper-bdc")
    cases = [eq3, eq3.replace(x0=0.0), eq3.replace(f_f=100.0), bdc]
    assert len(rows) == len(cases)
    for row, p in zip(rows, cases):
        lam = ref.lam_star(p)
        digits = len(row[1].split(".")[1])
        assert abs(float(row[1]) - lam) <= 0.6 * 10.0 ** -digits, (row, lam)
        assert float(row[2]) == pytest.approx(ref.dx_max_dlam(p, lam), abs=1e-6)
        assert float(row[3]) == pytest.approx(ref.t_turn(p, lam) * 1e3, abs=1e-3)


def test_proof_numbers():
    # docs/reference.md: condition (C) with the paper's values, and the bound.
    p = le.EngineParams.from_preset("paper-eq3")
    assert p.q_in * (p.n - 1) == pytest.approx(5.94)
    assert p.n * p.x_s * p.area * p.p_l == pytest.approx(13.22, abs=5e-3)
    assert p.q_in * (p.n - 1) <= p.n * p.x_s * p.area * p.p_l
    assert p.lam_bound == pytest.approx(1.3693, abs=5e-5) and p.lam_bound < 1.461
    text = (DOCS / "reference.md").read_text(encoding="utf-8")
    assert "5.94 J" in text and "13.22 J" in text and "1.3693" in text


# -- (3) nothing refers to a document outside the repository ----------------------------
def test_repository_files_cite_nothing_outside():
    bad = {}
    for path in _text_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        found = _outside_references(text, path)
        if found:
            bad[str(path.relative_to(ROOT))] = sorted(set(found))
    assert not bad, bad


def test_the_checker_finds_outside_references():
    # The test above must be able to fail.
    assert _outside_references("see Design.md section 5")
    assert _outside_references("in /work/shared/notes")
    assert _outside_references("as in notes/elsewhere.md")
    assert _outside_references('docs/model.md, "No such section"')
    assert _outside_references("docs/nowhere.md")
    assert not _outside_references('docs/model.md, "Keys" and README.md and out/report.md')


def test_compare_json_cites_nothing_outside(capsys):
    code = cli.main(["compare", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    assert data["results"]
    assert not _outside_references(out)


def test_reproduce_report_cites_nothing_outside(tmp_path, capsys):
    code = cli.main(["reproduce", "--out", str(tmp_path / "paper")])
    out = capsys.readouterr().out
    assert code == 0
    report = (tmp_path / "paper" / "report.md").read_text(encoding="utf-8")
    assert "1.461" in report
    assert "docs/reference.md" in report           # it cites the page instead
    assert not _outside_references(report)
    assert not _outside_references(out)
