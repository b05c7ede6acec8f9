"""Figures, ``reproduce`` and the scripts: headless, written where asked, library numbers."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_one_error_line

import linear_engine as le
from linear_engine import cli, plotting, reference
from linear_engine.comparison import PAPER_LAM, compare
from presets import EQ3, BDC

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF", "svg": b"<?xml"}
FIGURES = ("fig2_paper-eq3", "fig3_paper-eq3", "fig2_paper-bdc", "fig3_paper-bdc", "lam_star_xm")


def headless_env() -> dict:
    """The environment of a machine without a display or a chosen matplotlib backend."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def run_process(argv, cwd, timeout=120):
    r = subprocess.run([sys.executable, *argv], cwd=cwd, capture_output=True, text=True,
                       timeout=timeout, env=headless_env())
    return r.returncode, r.stdout, r.stderr


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_figure(path: Path, fmt: str = "png"):
    path = Path(path)
    assert path.is_file(), path
    assert path.suffix == "." + fmt
    head = path.read_bytes()[:16]
    assert head.startswith(MAGIC[fmt]) or (fmt == "svg" and head.startswith(b"<svg")), head
    assert path.stat().st_size > 5000, path     # a drawn figure, not an empty canvas


def assert_no_temp_files(folder: Path):
    left = [p.name for p in Path(folder).iterdir() if p.name.startswith(".")]
    assert left == [], left


def markdown_table(text: str, first_cell: str) -> list[dict]:
    """The rows of the markdown table whose header starts with ``first_cell``, as dicts."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {first_cell} |"))
    cells = lambda ln: [c.strip() for c in ln.strip().strip("|").split("|")]
    head = cells(lines[start])
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith("|"):
            break
        rows.append(dict(zip(head, cells(ln))))
    return rows


# -- reproduce: one run of the command, shared -------------------------------------------
@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """``linear-engine reproduce --out DIR --json`` as a headless process: (dir, dict)."""
    out = tmp_path_factory.mktemp("reproduce") / "figures"
    code, stdout, stderr = run_process(["-m", "linear_engine", "reproduce", "--out", str(out),
                                        "--json"], cwd=out.parent)
    assert code == 0, stderr
    assert stderr == ""
    return out, json.loads(stdout)


def test_reproduce_writes_every_figure_and_report(reproduced):
    out, res = reproduced
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f + ".png" for f in FIGURES] + ["report.md"])
    for name in FIGURES:
        assert res["paths"][name] == str(out / f"{name}.png")
        assert_figure(out / f"{name}.png")
    assert res["paths"]["report"] == str(out / "report.md")
    text = (out / "report.md").read_text(encoding="utf-8")
    for name in FIGURES:                      # the report links every figure, relatively
        assert f"]({name}.png)" in text
    assert res["all_converged"] is True


def test_report_numbers_are_the_library_s(reproduced):
    out, res = reproduced
    text = (out / "report.md").read_text(encoding="utf-8")
    rows = {r["source"]: r for r in markdown_table(text, "source")}
    assert set(rows) == {"paper (Figs. 2 a, b)", "paper-eq3", "paper-bdc"}

    paper = rows["paper (Figs. 2 a, b)"]
    bore_col = "kickback bore b_r = lam b_l (mm), from lam0 = 1"
    assert float(paper["lam from lam0 = 1"]) == float(paper["lam from lam0 = 2"]) == PAPER_LAM
    assert float(paper[bore_col]) == pytest.approx(PAPER_LAM * EQ3.b_l * 1e3, rel=1e-12)
    assert paper["iterations from lam0 = 1"] == paper["iterations from lam0 = 2"] == "not given"
    assert res["paper"]["lam"] == PAPER_LAM
    assert res["paper"]["bore_m"] == pytest.approx(PAPER_LAM * EQ3.b_l, rel=1e-15)

    for name, p in (("paper-eq3", EQ3), ("paper-bdc", BDC)):
        row, d = rows[name], res["presets"][name]
        lam_star = reference.lam_star(p)
        assert float(row["closed-form lam*"]) == pytest.approx(lam_star, rel=1e-12)
        assert d["lam_star"] == pytest.approx(lam_star, rel=1e-15)
        for k, lam0 in enumerate((1.0, 2.0)):
            r = le.solve(p, "heuristic", lam0=lam0)
            assert r.converged
            assert int(row[f"iterations from lam0 = {lam0:g}"]) == r.iterations
            assert d["runs"][k]["iterations"] == r.iterations
            assert float(row[f"lam from lam0 = {lam0:g}"]) == pytest.approx(r.lam, rel=1e-12)
            assert d["runs"][k]["lam"] == pytest.approx(r.lam, rel=1e-15)
        assert float(row[bore_col]) == pytest.approx(d["runs"][0]["lam"] * p.b_l * 1e3, rel=1e-5)
    # The paper-bdc reading reproduces the paper's value; Eq. 3 as printed does not.
    assert float(rows["paper-bdc"]["closed-form lam*"]) == pytest.approx(PAPER_LAM, abs=5e-4)
    assert float(rows["paper-eq3"]["closed-form lam*"]) < EQ3.lam_bound < PAPER_LAM
    assert "no iteration counts" in text


def test_report_detail_tables_match(reproduced):
    out, res = reproduced
    text = (out / "report.md").read_text(encoding="utf-8")
    rows = markdown_table(text, "lam0")              # the first detail table: paper-eq3
    assert [int(r["iterations"]) for r in rows] == \
        [r["iterations"] for r in res["presets"]["paper-eq3"]["runs"]]
    assert all(r["converged"] == "yes" for r in rows)


def test_reproduce_python_api_returns_the_numbers(tmp_path):
    from linear_engine.reproduction import reproduce
    res = reproduce(tmp_path / "r", "svg")
    assert res["format"] == "svg"
    for name in FIGURES:
        assert_figure(Path(res["paths"][name]), "svg")
    assert_no_temp_files(tmp_path / "r")
    assert res["presets"]["paper-bdc"]["lam_star"] == pytest.approx(reference.lam_star(BDC))
    assert res["lam_star_xm"]["eq3_max"] < EQ3.lam_bound


# -- simulate --plot and compare --plot -----------------------------------------------------
@pytest.mark.parametrize("fmt", ["png", "svg", "pdf"])
def test_simulate_plot_formats(capsys, tmp_path, fmt):
    target = tmp_path / "stroke"          # (a missing folder is refused: test_cli_basics)
    code, out, err = run(capsys, "simulate", "--lam", "1.04", "--plot", target, "--format", fmt,
                         "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["plot"] == str(target) + "." + fmt
    assert_figure(Path(doc["plot"]), fmt)
    assert_no_temp_files(target.parent)


def test_simulate_plot_format_from_suffix(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", "--lam", "1.04", "--plot", tmp_path / "s.svg")
    assert code == 0 and err == ""
    assert f"plot          : {tmp_path / 's.svg'}" in out
    assert_figure(tmp_path / "s.svg", "svg")


def test_simulate_plot_piston_does_not_move(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", "--lam", "6", "--plot", tmp_path / "still.png")
    assert code == 0 and err == ""
    assert_figure(tmp_path / "still.png")


def test_simulate_format_without_plot_is_bad_input(capsys):
    code, out, err = run(capsys, "simulate", "--lam", "1.04", "--format", "svg")
    assert code == 2 and out == ""
    assert_one_error_line(err, "--format", "--plot")


def test_compare_plot_writes_convergence_figure(capsys, tmp_path):
    code, out, err = run(capsys, "compare", "--plot", tmp_path / "cmp", "--format", "svg")
    assert code == 0, out + err
    assert err == ""
    assert_figure(tmp_path / "cmp" / "convergence.svg", "svg")
    assert f"convergence figure: {tmp_path / 'cmp' / 'convergence.svg'}" in out


def test_convergence_figure_without_closed_form(tmp_path):
    p = EQ3.replace(c_e=5.0)                     # lam_ref is nan: the best converged lam is used
    c = compare(p, lam0=1.0, methods=("heuristic", "newton"))
    assert math.isnan(c.lam_ref)
    assert_figure(plotting.convergence_figure(c, p, tmp_path / "conv.png"))


def test_every_figure_function_returns_the_path_written(tmp_path):
    s = le.simulate(BDC, 1.461)
    runs = [le.solve(BDC, "heuristic", lam0=l0) for l0 in (1.0, 2.0)]
    fine = le.simulate(BDC, runs[0].lam, options=le.SimOptions(n_grid=256))
    paths = [plotting.stroke_figure(s, BDC, tmp_path / "a.png"),
             plotting.stroke_figure(fine, BDC, tmp_path / "b", "pdf"),
             plotting.fig2_figure(runs, BDC, tmp_path / "c.png",
                                  lam_star=reference.lam_star(BDC)),
             plotting.fig3_figure(fine, BDC, tmp_path / "d.svg"),
             plotting.lam_star_figure(reference.lam_star_curves(EQ3, BDC), tmp_path / "e.png")]
    assert [p.name for p in paths] == ["a.png", "b.pdf", "c.png", "d.svg", "e.png"]
    for p in paths:
        assert_figure(p, p.suffix[1:])
    assert_no_temp_files(tmp_path)


@pytest.fixture(scope="module")
def computed():
    """What the figures draw, computed once: a stroke, heuristic runs, a comparison,
    the lam*(x_m) curves and the rows of a 3 x 2 sweep."""
    rows = [{"x_m": x, "q_in": q, "converged": True, "lam": x * q, "power": 0.0}
            for x in (0.026, 0.03, 0.034) for q in (20.0, 25.0)]
    return {"s": le.simulate(EQ3, 1.04),
            "runs": [le.solve(EQ3, "heuristic", lam0=l0) for l0 in (1.0, 2.0)],
            "c": compare(EQ3, lam0=1.0, methods=("newton", "heuristic", "analytic")),
            "curves": reference.lam_star_curves(EQ3, BDC, n=20), "rows": rows,
            "grid": {"x_m": [0.026, 0.03, 0.034], "q_in": [20.0, 25.0]}}


def test_figures_never_compute(tmp_path, monkeypatch, computed):
    """Figures take results: with the solvers and the integrator broken, every figure
    is still drawn from results computed before."""
    from linear_engine import comparison, solvers, stroke
    s, runs, c, curves = (computed[k] for k in ("s", "runs", "c", "curves"))

    def boom(*a, **k):
        raise AssertionError("a figure computed")
    for mod, name in ((stroke, "simulate"), (le, "simulate"), (solvers, "solve"), (le, "solve"),
                      (comparison, "compare"), (reference, "lam_star"),
                      (reference, "lam_star_curves")):
        monkeypatch.setattr(mod, name, boom)
    paths = [plotting.stroke_figure(s, EQ3, tmp_path / "a"),
             plotting.fig2_figure(runs, EQ3, tmp_path / "b"),
             plotting.fig3_figure(s, EQ3, tmp_path / "c"),
             plotting.convergence_figure(c, EQ3, tmp_path / "d"),
             plotting.lam_star_figure(curves, tmp_path / "e"),
             plotting.sweep_map_figure(computed["rows"], computed["grid"], "lam", tmp_path / "f")]
    for p in paths:
        assert_figure(p)


def test_lam_star_curves_are_the_closed_form():
    c = reference.lam_star_curves(EQ3, BDC, x_m_max=0.05, n=7)
    assert c["x_m"].shape == (7,) and c["x_m"][-1] == pytest.approx(0.05, rel=1e-14)
    assert np.all(np.diff(c["x_m"]) > 0) and c["x_m"][0] > EQ3.x_s
    for i in (0, 3, 6):
        xm = float(c["x_m"][i])
        assert c["lam"]["eq3, x0 = -x_s"][i] == reference.lam_star(EQ3.replace(x_m=xm))
        assert c["lam"]["eq3, x0 = 0"][i] == reference.lam_star(EQ3.replace(x_m=xm, x0=0.0))
        assert c["lam"]["bdc"][i] == reference.lam_star(BDC.replace(x_m=xm))
    assert c["presets"]["bdc"] == (BDC.x_m, reference.lam_star(BDC))
    assert c["lam_bound"] == EQ3.lam_bound and c["x_s"] == EQ3.x_s
    # The printed Eq. 3 stays under its bound (docs/reference.md).
    assert c["lam"]["eq3, x0 = -x_s"].max() < EQ3.lam_bound
    with pytest.raises(le.ParameterError, match="x_m_max"):
        reference.lam_star_curves(EQ3, BDC, x_m_max=EQ3.x_s)


def test_importing_plotting_needs_no_display(tmp_path):
    """``import linear_engine`` (and the CLI without --plot) never imports matplotlib; the
    figures use it without pyplot (no global state, no GUI backend)."""
    code = ("import sys, linear_engine as le, linear_engine.cli as cli\n"
            "q = le.EngineParams.from_preset('paper-eq3')\n"
            "le.solve(q, 'newton')\n"
            "cli.main(['simulate', '--lam', '1.04'])\n"
            "print('matplotlib' in sys.modules)\n"
            "import linear_engine.plotting as p\n"
            "p.stroke_figure(le.simulate(q, 1.04), q, 'x.png')\n"
            "print('matplotlib.pyplot' in sys.modules)")
    rc, out, err = run_process(["-c", code], cwd=tmp_path)
    assert rc == 0, err
    assert out.strip().splitlines()[-2:] == ["False", "False"]
    assert_figure(tmp_path / "x.png")


# -- unwritable output: exit 2, one line, before any computation ------------------------------
def _forbid(monkeypatch):
    """Make every computation fail loudly: the check must come first."""
    def boom(*a, **k):
        raise AssertionError("computed before checking the output folder")
    from linear_engine import comparison, reproduction, stroke
    for mod, name in ((stroke, "simulate"), (comparison, "compare"), (reproduction, "reproduce")):
        monkeypatch.setattr(mod, name, boom)


@pytest.mark.parametrize("argv, target", [
    (["reproduce", "--out"], "blocker/sub"),
    (["reproduce", "--out"], "blocker"),
    (["compare", "--plot"], "blocker/sub"),
    (["simulate", "--lam", "1.04", "--plot"], "blocker/sub/stroke.png"),
])
def test_unwritable_output_folder_exit_2(capsys, monkeypatch, tmp_path, argv, target):
    (tmp_path / "blocker").write_text("a file where a folder should be")
    _forbid(monkeypatch)
    path = str(tmp_path / target)
    code, out, err = run(capsys, *argv, path)
    assert code == 2 and out == ""
    assert_one_error_line(err, path, "writable folder")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only folders")
def test_read_only_folder_exit_2(capsys, monkeypatch, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        _forbid(monkeypatch)
        code, out, err = run(capsys, "reproduce", "--out", ro)
    finally:
        ro.chmod(0o700)
    assert code == 2
    assert_one_error_line(err, str(ro), "writable folder")


def test_unwritable_output_process_one_line(tmp_path):
    (tmp_path / "blocker").write_text("x")
    rc, out, err = run_process(["-m", "linear_engine", "reproduce", "--out",
                                str(tmp_path / "blocker" / "x")], cwd=tmp_path)
    assert rc == 2 and out == ""
    assert_one_error_line(err, "--out", "writable folder")


def test_bad_format_choice_exit_2(capsys, tmp_path):
    code, out, err = run(capsys, "reproduce", "--out", tmp_path, "--format", "jpg")
    assert code == 2
    assert_one_error_line(err, "--format", "jpg")


# -- the scripts ----------------------------------------------------------------------------
@pytest.mark.slow
def test_reproduce_script_matches_command(reproduced, tmp_path):
    out, _ = reproduced
    rc, stdout, err = run_process([str(SCRIPTS / "reproduce_paper.py"), "mine"], cwd=tmp_path)
    assert rc == 0, err
    mine = tmp_path / "mine"
    assert sorted(p.name for p in mine.iterdir()) == sorted(p.name for p in out.iterdir())
    for name in FIGURES:
        assert_figure(mine / f"{name}.png")
    # Every number is computed, so the same inputs give the same report.
    assert (mine / "report.md").read_text() == (out / "report.md").read_text()
    assert "wrote mine/report.md" in stdout


@pytest.mark.slow
def test_reproduce_script_default_folder_and_format(tmp_path):
    rc, stdout, err = run_process([str(SCRIPTS / "reproduce_paper.py"), "figs", "svg"],
                                  cwd=tmp_path)
    assert rc == 0, err
    for name in FIGURES:
        assert_figure(tmp_path / "figs" / f"{name}.svg", "svg")


@pytest.mark.slow
def test_compare_script_writes_convergence_figure(tmp_path):
    rc, stdout, err = run_process([str(SCRIPTS / "compare_solvers.py"), "cmp", "paper-bdc"],
                                  cwd=tmp_path)
    assert rc == 0, err
    assert_figure(tmp_path / "cmp" / "convergence.png")
    for m in le.METHODS:
        assert m in stdout
    assert f"{reference.lam_star(BDC):.13f}" in stdout


def test_scripts_have_a_docstring():
    for name in ("compare_solvers.py", "reproduce_paper.py"):
        text = (SCRIPTS / name).read_text(encoding="utf-8")
        assert text.startswith('"""'), name


def test_reproduce_takes_the_shared_parameter_options(tmp_path, capsys):
    from linear_engine.cli import main
    code = main(["reproduce", "--out", str(tmp_path), "--preset", "paper-bdc",
                 "--set", "q_in=20", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and list(doc["presets"]) == ["paper-bdc"]
    p = le.EngineParams.from_preset("paper-bdc").replace(q_in=20.0)
    assert doc["presets"]["paper-bdc"]["lam_star"] == pytest.approx(reference.lam_star(p),
                                                                     rel=1e-14)
    assert not (tmp_path / "fig2_paper-eq3.png").exists()


def test_contour_labels_sit_inside_the_frame():
    """On a coarse grid a contour line is a few vertices on the edges: its label goes
    inside, where the frame cannot cut it, or nowhere."""
    from matplotlib.figure import Figure
    from linear_engine.plotting.sweep_maps import _label_points

    vx, vy = np.array([0.026, 0.034]), np.array([0.0, 40.0])       # 2 x 2: no inner vertex
    z = np.outer(vx, vy).T                                    # straight contour lines
    cs = Figure().subplots().contour(vx, vy, z, levels=[0.2, 0.5, 1.0, 1.3])
    points = _label_points(cs, vx, vy)
    assert len(points) >= 2
    for x, y in points:
        u, w = (x - vx[0]) / (vx[-1] - vx[0]), (y - vy[0]) / (vy[-1] - vy[0])
        assert 0.1 < u < 0.9 and 0.1 < w < 0.9, (u, w)


def test_every_figure_is_legible_and_labelled(tmp_path, monkeypatch, computed):
    """At the size written (3.5 in a column, 7 in two): no text under 6 pt, and every
    axis that shows tick labels has a label with its unit in parentheses (counts such as
    the iteration number excepted)."""
    from matplotlib.figure import Figure
    drawn = []
    real = Figure.savefig
    monkeypatch.setattr(Figure, "savefig",
                        lambda self, *a, **k: (drawn.append(self), real(self, *a, **k))[1])
    s, runs, c, rows = (computed[k] for k in ("s", "runs", "c", "rows"))
    plotting.stroke_figure(s, EQ3, tmp_path / "a")
    plotting.fig2_figure(runs, EQ3, tmp_path / "b", lam_star=reference.lam_star(EQ3))
    plotting.fig3_figure(s, EQ3, tmp_path / "c")
    plotting.convergence_figure(c, EQ3, tmp_path / "d")
    plotting.lam_star_figure(computed["curves"], tmp_path / "e")
    plotting.sweep_map_figure(rows, computed["grid"], "lam", tmp_path / "f")
    plotting.sweep_map_figure(rows[::2], {"x_m": [0.026, 0.03, 0.034]}, "lam", tmp_path / "g")
    assert len(drawn) == 7
    for fig in drawn:
        width = fig.get_size_inches()[0]
        assert width in (3.5, 4.1, 7.0), width
        for text in fig.findobj(lambda o: hasattr(o, "get_fontsize") and hasattr(o, "get_text")):
            if text.get_text().strip() and text.get_visible():
                assert text.get_fontsize() >= 6, (text.get_text(), text.get_fontsize())
        for ax in fig.axes:
            for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel())):
                shown = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
                if shown and label != "iteration":
                    assert "(" in label and label.rstrip().endswith(")"), (fig, label)
