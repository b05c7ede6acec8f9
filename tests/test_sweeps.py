"""Sweeps over operating points: ``le.sweep`` and ``linear-engine sweep``.

The grid, failed points as rows (with their cause), the table, warm starts,
parallel = serial, the dask backend, the figures; a rejected sweep creates
nothing. The CSV store: tests/test_sweeps_store.py; interrupted sweeps:
tests/test_sweeps_interrupted.py.
"""
from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import sys

import numpy as np
import pytest
from helpers import assert_one_error_line
from sweeps_helpers import (EQ3, LOAD, SMALL, SMALL_ARGS, TOL, assert_equal_to_tolerance,
                            files_under, run, same_rows)

import linear_engine as le
from linear_engine import cli
from linear_engine.results import Cause
from linear_engine.sweeps import (RESULT_COLUMNS, SweepTable, columns, parse_grid,
                                  parse_grid_item, read_sweep)


def solve_cause(r) -> str:
    """The cause a solve reports, as the CSV writes it ("" where results have no cause yet)."""
    c = getattr(r, "cause", None)
    if c is None:
        return "converged" if r.converged else ""
    return str(getattr(c, "value", c))


# -- the grid ---------------------------------------------------------------------------------
def test_parse_grid_forms():
    assert parse_grid_item("x_m=0.03:0.04:3") == ("x_m", [0.03, 0.035, 0.04])
    assert parse_grid_item(" x_m = 0.03:0.04:1 ") == ("x_m", [0.03])
    assert parse_grid_item("q_in=10,12.5, 20") == ("q_in", [10.0, 12.5, 20.0])
    assert parse_grid_item("c_e=40") == ("c_e", [40.0])
    g = parse_grid(["x_m=0.03:0.04:2", "q_in=1,2,3"])
    assert list(g) == ["x_m", "q_in"] and g["q_in"] == [1.0, 2.0, 3.0]
    assert columns(["x_m"]) == ("index", "x_m", *RESULT_COLUMNS)


@pytest.mark.parametrize("grid, words", [
    (["x_m=a:b:c"], ["--grid x_m", "'a:b:c'", "START 'a' is not a number"]),
    (["x_m=0.03:0.04:0"], ["--grid x_m", "'0.03:0.04:0'", "NUM '0' must be an integer >= 1"]),
    (["x_m=0.03:0.04:2.5"], ["--grid x_m", "NUM '2.5' must be an integer >= 1"]),
    (["x_m=0.03:0.04"], ["--grid x_m", "'0.03:0.04'", "three fields"]),
    (["x_m=0.03:inf:3"], ["--grid x_m", "STOP 'inf' must be finite"]),
    (["x_m=0.03,abc"], ["--grid x_m", "value 'abc' is not a number"]),
    (["x_m="], ["--grid x_m", "needs values"]),
    (["bore=1:2:3"], ["--grid bore", "'1:2:3'", "unknown key", "x_m", "c_e"]),
    (["x_m"], ["--grid", "'x_m'", "KEY=START:STOP:NUM"]),
    (["=0.03:0.04:3"], ["--grid", "'=0.03:0.04:3'", "KEY=START:STOP:NUM"]),
    (["x_m=0.03", "x_m=0.04"], ["--grid x_m", "given twice"]),
])
def test_bad_grid_spec_exit_2(capsys, tmp_path, grid, words):
    argv = ["sweep", "--out", tmp_path / "new" / "s.csv", "--plot", tmp_path / "fig"]
    for g in grid:
        argv += ["--grid", g]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("extra, words", [
    (["--workers", "0"], ["--workers", "'0'", "integer >= 1"]),
    (["--workers", "two"], ["--workers", "'two'", "integer >= 1"]),
    (["--backend", "dask"], ["--scheduler", "required with backend 'dask'"]),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"],
     ["--workers", "applies to backend 'local' only"]),
    (["--scheduler", "tcp://127.0.0.1:1"], ["--scheduler", "needs backend 'dask'"]),
    (["--option", "bogus=1"], ["bogus", "unknown option", "max_iter"]),
    (["--method", "nope"], ["method", "'nope'", "newton"]),
    (["--lam0", "9"], ["lam0", "lam_max"]),
    (["--tol", "-1"], ["tol", "> 0"]),
    (["--set", "bore=1"], ["bore", "unknown key"]),
    (["--backend", "spark"], ["--backend", "invalid choice", "spark"]),
])
def test_bad_options_exit_2_and_nothing_created(capsys, tmp_path, extra, words):
    # The output folder and the --plot folder do not exist yet: a rejected sweep creates
    # neither (issue 10: it used to leave an empty new folder behind).
    argv = ["sweep", "--grid", "x_m=0.03:0.04:2", "--out", tmp_path / "new" / "s.csv",
            "--plot", tmp_path / "fig", *extra]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("kw", [{"method": "nope"}, {"lam0": 9.0}, {"tol": 0.0},
                                {"bogus": 1}, {"workers": 0}, {"backend": "spark"},
                                {"sim_options": "tight"}])
def test_rejected_api_sweep_creates_nothing(tmp_path, kw):
    with pytest.raises(le.ParameterError):
        le.sweep(LOAD, {"x_m": [0.03]}, out=tmp_path / "a" / "b" / "s.csv", **kw)
    with pytest.raises(le.ParameterError, match="x_m"):
        le.sweep(LOAD, {"x_m": [0.03, math.nan]}, out=tmp_path / "a" / "s.csv")
    assert files_under(tmp_path) == []


def test_default_start_is_clipped_into_the_bounds():
    # No lam0: 1.0, or the nearest bound when 1.0 is outside [lam_min, lam_max].
    q = LOAD.replace(lam_min=1.2)
    t = le.sweep(q, {"x_m": [0.03, 0.034]}, workers=1)
    assert t[0]["lam0"] == 1.2 and t.n_points == 2
    with pytest.raises(le.ParameterError, match="lam0"):          # an explicit one is checked
        le.sweep(q, {"x_m": [0.03]}, lam0=1.0)


def test_the_package_and_its_function():
    import linear_engine.sweeps as pkg
    assert le.sweeps is pkg and le.sweep is pkg.sweep and callable(le.sweep)
    assert le.SweepTable is pkg.SweepTable and le.read_sweep is pkg.read_sweep
    assert le.sweep_to_array is pkg.to_array and le.parse_grid is pkg.parse_grid


def test_out_folder_created_when_missing(tmp_path):
    f = tmp_path / "a" / "b" / "s.csv"
    t = le.sweep(LOAD, {"x_m": [0.03]}, out=f, workers=1)
    assert t.all_converged and read_sweep(f)[0]["lam"] == t[0]["lam"]
    assert files_under(tmp_path) == ["a", "a/b", "a/b/s.csv"]


def test_bad_out_exit_2(capsys, tmp_path):
    code, out, err = run(capsys, "sweep", "--grid", "x_m=0.03:0.04:2", "--out", tmp_path)
    assert code == 2 and out == ""
    assert_one_error_line(err, "--out", str(tmp_path), "not a folder")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for bad in (blocker / "s.csv", blocker / "sub" / "s.csv"):     # a folder that is a file
        code, out, err = run(capsys, "sweep", "--grid", "x_m=0.03:0.04:2", "--out", bad)
        assert code == 2 and out == ""
        assert_one_error_line(err, "--out", str(bad), "writable folder")
    code, out, err = run(capsys, "sweep", "--grid", "x_m=0.03:0.04:2", "--out",
                         tmp_path / "s.csv", "--plot", blocker / "fig")
    assert code == 2 and out == ""
    assert_one_error_line(err, "--plot", str(blocker / "fig"), "writable folder")
    assert files_under(tmp_path) == ["file"]
    with pytest.raises(le.ParameterError, match="grid"):
        le.sweep(EQ3, {})
    with pytest.raises(le.ParameterError, match="x_m"):
        le.sweep(EQ3, {"x_m": [[0.03, 0.04]]})
    with pytest.raises(le.ParameterError, match="resume"):
        le.sweep(EQ3, {"x_m": [0.03]}, resume=True)


# -- failed points are rows -----------------------------------------------------------------------
def test_failing_points_are_rows_and_the_sweep_goes_on(capsys, tmp_path):
    # x_m = 0.02 < x_s: no valid parameter set; lam_max = 0.9 < lam* (~0.92-0.98): root outside.
    grid = {"x_m": [0.02, 0.026, 0.03], "lam_max": [0.9, 4.0]}
    t = le.sweep(LOAD, grid, workers=1)
    assert [r["index"] for r in t] == list(range(6)) and t.keys == ("x_m", "lam_max")
    by = {(r["x_m"], r["lam_max"]): r for r in t}
    for lam_max in (0.9, 4.0):
        r = by[(0.02, lam_max)]
        assert not r["converged"] and math.isnan(r["lam"]) and r["n_sim"] == 0
        assert r["message"].startswith("ParameterError: x_m = 0.02: must be > x_s")
        assert r["cause"] == "invalid_parameters"
    for x_m in (0.026, 0.03):
        bad, good = by[(x_m, 0.9)], by[(x_m, 4.0)]
        ref_bad = le.solve(LOAD.replace(x_m=x_m, lam_max=0.9), lam0=bad["lam0"])
        assert not bad["converged"] and bad["cause"] == solve_cause(ref_bad)
        if hasattr(ref_bad, "cause"):
            assert bad["cause"] == Cause.ROOT_OUTSIDE_BOUNDS.value
        assert "raise lam_max" in bad["message"]
        assert good["converged"] and good["lam"] > 0.9 and good["cause"] == "converged"
        assert good["lam"] == pytest.approx(le.solve(LOAD.replace(x_m=x_m)).lam, abs=1e-9)
    assert not t.all_converged and len(t.failed) == 4 and t.n_failed == 4
    assert t.n_converged == 2
    # The command: exit 1, every row in the CSV, the first failure named.
    f = tmp_path / "f.csv"
    code, out, err = run(capsys, "sweep", "--set", "c_e=40", "--grid", "x_m=0.02,0.026,0.03",
                         "--grid", "lam_max=0.9,4", "--out", f, "--workers", "2")
    assert code == 1 and err == ""
    assert "converged     : 2, 4 NOT" in out
    assert "first failure : index 0 (x_m = 0.02, lam_max = 0.9), invalid_parameters: " in out
    rows = read_sweep(f)
    assert len(rows) == 6 and sorted(r["index"] for r in rows) == list(range(6))
    assert [r["converged"] for r in rows] == [r["converged"] for r in t]


def test_integration_error_is_a_row(monkeypatch):
    from linear_engine.stroke import IntegrationError
    real = le.solve

    def flaky(p, method, **kw):
        if p.x_m == 0.03:
            raise IntegrationError(1.0, "CV_TOO_MUCH_WORK")
        return real(p, method, **kw)
    monkeypatch.setattr(le.solvers, "solve", flaky)
    t = le.sweep(LOAD, {"x_m": [0.026, 0.03, 0.034]}, workers=1)
    assert [r["converged"] for r in t] == [True, False, True]
    assert t[1]["message"] == "IntegrationError: integration failed at lam = 1.0: CV_TOO_MUCH_WORK"
    assert [r["cause"] for r in t] == ["converged", Cause.INTEGRATOR_FAILURE.value, "converged"]


# -- the table and the CSV ------------------------------------------------------------
def test_api_table_equals_csv(capsys, tmp_path):
    f = tmp_path / "t.csv"
    t = le.sweep(LOAD, SMALL, workers=1, out=f)
    assert isinstance(t, SweepTable) and not isinstance(t, list)
    assert isinstance(t.rows, tuple) and all(isinstance(r, dict) for r in t)
    assert len(t) == 12 and t.all_converged and t.n_computed == 12 and t.n_resumed == 0
    assert t.n_failed == 0 and t.n_converged == 12 and t.n_points == 12 and t.failed == ()
    assert t.backend == "local" and t.workers == 1 and t.out == f and t.elapsed_s > 0
    assert t[-1] is t.rows[-1] and list(t)[3] is t.rows[3] and t[1:3] == t.rows[1:3]
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.n_computed = 0
    back = read_sweep(f)
    same_rows(back, t)
    assert back.grid == {k: tuple(v) for k, v in SMALL.items()} == t.grid
    assert back.keys == t.keys == ("q_in", "x_m") and back.sweep_id == t.sweep_id
    assert all(r["cause"] == "converged" for r in back)
    lines = f.read_text().splitlines()
    assert lines[0] == ",".join(columns(["q_in", "x_m"])) and len(lines) == 13
    assert len({r["sweep_id"] for r in t}) == 1
    # The C order of the grid: the last key fastest.
    assert [(r["q_in"], r["x_m"]) for r in t] == [(q, x) for q in SMALL["q_in"] for x in SMALL["x_m"]]
    for r in t:
        assert r["power"] == r["energy_out"] / r["t_turn"] and r["energy_out"] > 0
        assert r["frequency"] == 0.5 / r["t_turn"]
        assert abs(r["x_max"] - LOAD.x_s) <= TOL
    # Warm starts: every point but the first starts from a neighbour.
    assert t[0]["lam0"] == 1.0 and all(r["lam0"] != 1.0 for r in t[1:])
    a = t.to_array()
    assert a.dtype.names == columns(["q_in", "x_m"]) and a.shape == (12,)
    assert "cause" in RESULT_COLUMNS and list(a["cause"]) == ["converged"] * 12
    assert a["converged"].all() and np.array_equal(a["lam"], [r["lam"] for r in t])
    assert np.array_equal(le.sweep_to_array(t), a)
    # The command's --json rows are the same table.
    g = tmp_path / "c.csv"
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", g, "--workers", "1", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["n_points"] == 12 and doc["all_converged"] and doc["out"] == str(g)
    assert doc["params"] == LOAD.to_dict() and doc["grid"] == SMALL
    same_rows(doc["rows"], read_sweep(g), skip=("time_s",))
    same_rows(read_sweep(g), t, skip=("time_s",))


def test_warm_starts_save_strokes():
    # From the neighbour, extrapolated linearly along the grid where two are known.
    xs = list(np.linspace(0.026, 0.032, 10))
    t = le.sweep(LOAD, {"x_m": xs}, workers=1)
    assert t[1]["lam0"] == t[0]["lam"]
    assert t[2]["lam0"] == 2 * t[1]["lam"] - t[0]["lam"]
    cold = [le.solve(LOAD.replace(x_m=x)).n_sim for x in xs]
    assert sum(r["n_sim"] for r in t) < sum(cold)
    assert max(r["n_sim"] for r in t[2:]) <= 3 + 1      # + the tight re-check at tol 1e-12


def test_parallel_equals_serial(tmp_path):
    grid = {"q_in": [10.0, 15.0, 20.0, 25.0, 30.0], "x_m": [0.024, 0.028, 0.032, 0.036]}
    ser = le.sweep(LOAD, grid, workers=1)
    par = le.sweep(LOAD, grid, workers=2, out=tmp_path / "p.csv")
    assert par.workers == 2 and par.all_converged
    assert {r["lam0"] for r in par} - {1.0}          # warm starts inside the chunks
    worst = assert_equal_to_tolerance(par, ser)
    assert worst < 1e-9
    same_rows(read_sweep(tmp_path / "p.csv"), par)


# -- progress bar and figures -------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_only_on_a_terminal(capsys, tmp_path, monkeypatch):
    code, out, err = run(capsys, "sweep", "--grid", "x_m=0.026,0.03", "--out", tmp_path / "a.csv")
    assert code == 0 and err == ""                      # stderr is not a terminal here
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    assert cli.main(["sweep", "--grid", "x_m=0.026,0.03", "--out", str(tmp_path / "b.csv"),
                     "--workers", "1"]) == 0
    bar = tty.getvalue()
    assert "2/2" in bar and ("pt/s" in bar or "s/pt" in bar), bar
    tty2 = _Tty()
    monkeypatch.setattr(sys, "stderr", tty2)
    assert cli.main(["sweep", "--grid", "x_m=0.026,0.03", "--out", str(tmp_path / "c.csv"),
                     "--no-progress", "--workers", "1"]) == 0
    assert tty2.getvalue() == ""


def _is_png(path):
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_contour_maps(capsys, tmp_path):
    d = tmp_path / "fig"
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", tmp_path / "s.csv",
                         "--plot", d, "--workers", "1")
    assert code == 0 and err == ""
    for name in ("sweep_lam.png", "sweep_power.png"):     # power: c_e > 0
        assert _is_png(d / name) and f"plot      : {d / name}" in out
    # Without a load only lam*; three swept keys: the first two at the first value of the third.
    d2 = tmp_path / "fig2"
    code, out, err = run(capsys, "sweep", "--grid", "q_in=12,24", "--grid", "x_m=0.026,0.03",
                         "--grid", "f_f=0,50", "--out", tmp_path / "t.csv", "--plot", d2,
                         "--format", "svg", "--workers", "1")
    assert code == 0 and sorted(os.listdir(d2)) == ["sweep_lam.svg"]
    assert "shown at f_f = 0" in out
    assert "shown at f_f = 0" in (d2 / "sweep_lam.svg").read_text()
    # One swept key: a line plot, failures marked.
    d3 = tmp_path / "fig3"
    code, out, err = run(capsys, "sweep", "--grid", "x_m=0.02,0.026,0.03", "--set", "c_e=40",
                         "--out", tmp_path / "u.csv", "--plot", d3, "--workers", "1")
    assert code == 1 and _is_png(d3 / "sweep_lam.png") and _is_png(d3 / "sweep_power.png")


# -- dask ----------------------------------------------------------------------------------------
def test_dask_backend_equals_serial(capsys, tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed: pip install 'linear_engine[dask]'")
    ser = le.sweep(LOAD, SMALL, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        t = le.sweep(LOAD, SMALL, backend="dask", scheduler=cluster.scheduler_address,
                     out=tmp_path / "d.csv")
        assert t.backend == "dask" and t.workers == 2
        assert_equal_to_tolerance(t, ser)
        same_rows(read_sweep(tmp_path / "d.csv"), t)
        f = tmp_path / "c.csv"
        code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", f, "--backend", "dask",
                             "--scheduler", cluster.scheduler_address)
        assert code == 0, err
        assert "2 dask threads" in out
        assert_equal_to_tolerance(read_sweep(f), ser)
    import dask
    with dask.config.set({"distributed.comm.timeouts.connect": "0.5s"}):
        code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", tmp_path / "x.csv",
                             "--backend", "dask", "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and out == ""
    assert_one_error_line(err, "--scheduler", "tcp://127.0.0.1:9", "running dask scheduler")
    assert not (tmp_path / "x.csv").exists()
