"""Cycle sweeps: ``le.sweep(problem="cycle")`` and ``linear-engine sweep --problem cycle``.

Every converged point against a direct ``solve_cycle`` of the same point, and
its efficiency against the exact invariant (no friction: the Otto-cycle work
of the heat); warm starts in lam and the free key; serial = parallel = dask;
resume; the CSV's own columns; the maps; bad input exits 2 with nothing created.
"""
from __future__ import annotations

import json
import math
import os
import shutil

import pytest
from helpers import assert_one_error_line
from sweeps_helpers import files_under, run, same_rows

import linear_engine as le
from linear_engine.sweeps import columns, read_sweep
from linear_engine.sweeps.problems import CycleSweep, cycle_columns

BDC = le.EngineParams.from_preset("paper-bdc")
GRID = {"q_in": [15.0, 18.0, 21.0], "x_m": [0.03, 0.034]}
GRID_ARGS = ["--grid", "q_in=15,18,21", "--grid", "x_m=0.03,0.034"]
#: Non-symmetric targets with both frictions: the invariant has every term.
LOSSY = le.EngineParams.from_preset("paper-eq3").replace(f_f=20.0, c_f=2.0)
LOSSY_GRID = {"p_l": [2.0e5, 2.25e5], "m_s": [1.5, 2.0, 2.5]}
TARGETS = {"x_l": -0.02, "x_r": 0.021}
REL = 1e-9
#: Tolerance on the turning points, m (passed explicitly): at 1e-10 lam and c_e of two solves
#: from different starts differ by what tol allows (~1e-8 relative: x_R moves little with
#: c_e); 1e-12 holds them to REL.
TIGHT = 1e-12


def rel(a, b) -> float:
    return abs(a - b) / abs(b)


def assert_matches_direct(table, p, free="c_e", **targets):
    """Every converged row equals a direct solve_cycle of its point to REL (relative)."""
    assert table.n_converged == len(table) == table.n_points
    for row in table:
        q = p.replace(**{k: row[k] for k in table.keys})
        r = le.solve_cycle(q, free=free, tol=TIGHT, **targets)
        assert r.converged
        assert rel(row["lam"], r.lam) <= REL, (row, r.lam)
        assert rel(row[free], r.free_value) <= REL, (row, r.free_value)
        for k in ("frequency", "power", "efficiency", "energy_out", "t_power", "t_return",
                  "v_peak", "x_l", "x_r"):
            assert rel(row[k], getattr(r, k)) <= 1e-7, k
        assert abs(row["mu"] - r.mu) <= 1e-7 and row["stable"] == r.stable
        assert row["residual"] <= r.tol and row["cause"] == "converged"


def test_cycle_sweep_equals_direct_solves_and_the_invariant(tmp_path):
    t = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=1, out=tmp_path / "c.csv")
    assert t.problem == "cycle" and t.free == "c_e"
    assert_matches_direct(t, BDC)
    # No friction: E_e = q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)), so the efficiency is the
    # Otto cycle's, written here from the model, not from the library.
    for row in t:
        otto = 1 - ((row["x_m"] + row["x_l"]) / (row["x_m"] + row["x_r"])) ** (BDC.n - 1)
        assert rel(row["efficiency"], otto) <= REL
        assert rel(row["energy_out"], row["q_in"] * otto) <= REL
        assert rel(row["power"], row["energy_out"] * row["frequency"]) <= 1e-12
        assert 0 < row["mu"] < 1 and row["stable"]
    same_rows(read_sweep(tmp_path / "c.csv"), t)


def test_non_symmetric_targets_with_friction():
    t = le.sweep(LOSSY, LOSSY_GRID, problem="cycle", tol=TIGHT, workers=1, **TARGETS)
    assert_matches_direct(t, LOSSY, **TARGETS)
    assert all(r["x_l"] == TARGETS["x_l"] for r in t)


def test_other_free_key_and_method():
    # q_in free (c_e fixed > 0): the column is q_in; scipy is the cycle's baseline method.
    p = BDC.replace(c_e=19.0)
    grid = {"x_m": [0.03, 0.034]}
    t = le.sweep(p, grid, problem="cycle", free="q_in", method="scipy", workers=1)
    assert t.free == "q_in" and "q_in" in t[0] and "c_e" not in t[0]
    for row in t:
        r = le.solve_cycle(p.replace(x_m=row["x_m"]), free="q_in", method="scipy", tol=TIGHT)
        assert row["converged"] and rel(row["lam"], r.lam) <= REL
        assert rel(row["q_in"], r.free_value) <= REL


def test_warm_starts_in_lam_and_the_free_key():
    t = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=1)
    by = {r["index"]: r for r in t}
    # point 1 (q_in 15, x_m 0.034) starts from point 0, its one neighbour, in both unknowns
    assert by[1]["lam0"] == by[0]["lam"] and by[1]["start"] == by[0]["c_e"]
    # point 4 (q_in 21, x_m 0.03): extrapolated through points 2 and 0 along q_in
    assert by[4]["lam0"] == pytest.approx(2 * by[2]["lam"] - by[0]["lam"], rel=1e-15)
    assert by[4]["start"] == pytest.approx(2 * by[2]["c_e"] - by[0]["c_e"], rel=1e-15)
    # solve_cycle's own start (from the invariant) is already close: a warm start is about as
    # good (newton's floor is 3 cycles: two iterations and the re-check), never much worse.
    cold = [le.solve_cycle(BDC.replace(q_in=r["q_in"], x_m=r["x_m"]), tol=TIGHT).n_sim
            for r in t]
    assert sum(r["n_sim"] for r in t) <= sum(cold) + 2 and max(r["n_sim"] for r in t) <= 5


def test_parallel_and_resume_give_the_same_rows(tmp_path):
    full = tmp_path / "full.csv"
    ser = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=1, out=full)
    par = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=2)
    assert par.workers == 2
    for a, b in zip(par, ser):
        assert rel(a["lam"], b["lam"]) <= REL and rel(a["c_e"], b["c_e"]) <= REL
    # A partial run: the header and three rows, the fourth torn by a kill mid-write.
    lines = full.read_bytes().splitlines(keepends=True)
    part = tmp_path / "part.csv"
    part.write_bytes(b"".join(lines[:4]) + lines[4][:25])
    with pytest.raises(le.ParameterError, match="exists"):
        le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=1, out=part)
    res = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=1, out=part, resume=True)
    assert res.n_resumed == 3 and res.n_computed == 3 and res.sweep_id == ser.sweep_id
    done = {int(line.split(b",")[0]) for line in lines[1:4]}
    for a, b in zip(res, ser):
        if a["index"] in done:
            assert a == b                                   # kept as written
        else:
            assert rel(a["lam"], b["lam"]) <= REL and rel(a["c_e"], b["c_e"]) <= REL
    same_rows(read_sweep(part), res)
    # Resuming it as another problem, free key or target is refused: the header (problem,
    # free key) or the sweep_id (targets) is another sweep's; the file is left as it is.
    before = part.read_bytes()
    for p, kw in ((BDC, {"problem": "stroke"}),
                  (BDC.replace(c_e=19.0), {"problem": "cycle", "free": "f_f"}),
                  (BDC, {"problem": "cycle", "x_l": -0.02})):
        with pytest.raises(le.ParameterError, match="resume"):
            le.sweep(p, GRID, workers=1, out=part, resume=True, **kw)
    assert part.read_bytes() == before


def test_dask_backend_equals_serial(tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed: pip install 'linear_engine[dask]'")
    ser = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        t = le.sweep(BDC, GRID, problem="cycle", tol=TIGHT, backend="dask",
                     scheduler=cluster.scheduler_address, out=tmp_path / "d.csv")
    assert t.backend == "dask" and t.all_converged
    for a, b in zip(t, ser):
        assert rel(a["lam"], b["lam"]) <= REL and rel(a["c_e"], b["c_e"]) <= REL
    same_rows(read_sweep(tmp_path / "d.csv"), t)


def test_cli_cycle_sweep_csv_json_and_maps(capsys, tmp_path):
    f, d = tmp_path / "s.csv", tmp_path / "fig"
    code, out, err = run(capsys, "sweep", "--preset", "paper-bdc", "--problem", "cycle",
                         *GRID_ARGS, "--tol", TIGHT, "--out", f, "--plot", d, "--workers", "1")
    assert code == 0 and err == "", err
    header = f.read_text().splitlines()[0].split(",")
    assert tuple(header) == columns(["q_in", "x_m"], CycleSweep("c_e"))
    assert header[3:5] == ["lam", "c_e"] and header[-1] == "sweep_id"
    for name in ("index", "x_l", "x_r", "frequency", "power", "efficiency", "energy_out", "mu",
                 "stable", "converged", "cause", "iterations", "n_sim", "time_s", "message"):
        assert name in header
    names = sorted(os.listdir(d))
    assert names == sorted(f"sweep_{q}.png" for q in ("frequency", "power", "efficiency",
                                                       "lam", "c_e", "mu"))
    for line in ("c_e        :", "frequency  :", "efficiency :", "mu         :", "(all stable)"):
        assert line in out, out
    t = read_sweep(f)
    mean = sum(r["n_sim"] for r in t) / len(t)          # n_sim of a cycle point counts cycles
    assert f"cycles     : {mean:.3g} per point (mean n_sim)" in out and "strokes" not in out
    assert t.problem == "cycle" and t.free == "c_e" and t.all_converged
    assert_matches_direct(t, BDC)
    code, out, err = run(capsys, "sweep", "--preset", "paper-bdc", "--problem", "cycle",
                         *GRID_ARGS, "--tol", TIGHT, "--out", f, "--resume", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["problem"] == "cycle" and doc["free"] == "c_e"
    assert doc["n_resumed"] == 6 and doc["n_computed"] == 0
    assert doc["cycles_per_point"] == pytest.approx(mean) and "strokes_per_point" not in doc
    assert [r["lam"] for r in doc["rows"]] == [r["lam"] for r in t]


def test_failed_points_are_rows(capsys, tmp_path):
    # x_m <= x_s is an invalid point; lam_max too small leaves no periodic orbit.
    f = tmp_path / "s.csv"
    code, out, err = run(capsys, "sweep", "--preset", "paper-bdc", "--problem", "cycle",
                         "--grid", "x_m=0.02,0.034", "--grid", "lam_max=1.2,4", "--out", f,
                         "--workers", "1")
    assert code == 1 and "Traceback" not in err
    t = read_sweep(f)
    causes = {(r["x_m"], r["lam_max"]): r["cause"] for r in t}
    assert causes[(0.02, 4.0)] == "invalid_parameters"
    assert causes[(0.034, 4.0)] == "converged"
    assert causes[(0.034, 1.2)] not in ("converged", "invalid_parameters", "exception")
    bound = next(r for r in t if r["lam_max"] == 1.2 and r["x_m"] == 0.034)
    assert bound["message"].startswith("not converged (no_periodic_orbit)")
    invalid = next(r for r in t if r["x_m"] == 0.02)
    assert math.isnan(invalid["lam"]) and "x_s" in invalid["message"] and not invalid["stable"]


@pytest.mark.parametrize("extra, words", [
    (["--free", "bogus"], ["--free", "bogus", "c_e"]),
    (["--free", "lam"], ["--free", "lam"]),
    (["--free", "p_r"], ["--free", "p_r", "lam^2 p_r"]),
    (["--free", "q_in"], ["--free", "q_in", "swept"]),             # q_in is on the grid
    (["--free", "m_s"], ["--free", "m_s", "no losses"]),
    (["--problem", "stroke", "--free", "c_e"], ["--free", "c_e", "cycle"]),
    (["--problem", "stroke", "--x-l", "-0.01"], ["--x-l", "cycle"]),
    (["--problem", "stroke", "--start", "5"], ["--start", "cycle"]),
    (["--problem", "cycles"], ["--problem", "cycles", "stroke, cycle"]),
    (["--method", "bisection"], ["method", "bisection", "newton"]),
    (["--x-l", "0.02", "--x-r", "0.01"], ["--x-l", "< x_r"]),
    (["--x-r", "0.5"], ["x_r", "heads"]),
    (["--start", "-3"], ["--start", "> 0"]),
    (["--lam0", "nan"], ["lam0"]),
    (["--tol", "0"], ["tol", "> 0"]),
    (["--option", "n_mesh=5"], ["n_mesh", "newton"]),
    (["--option", "start=5"], ["--option", "--start"]),
    (["--workers", "0"], ["--workers"]),
])
def test_bad_input_exit_2_and_nothing_created(capsys, tmp_path, extra, words):
    argv = ["sweep", "--preset", "paper-bdc", "--problem", "cycle", *GRID_ARGS,
            "--out", tmp_path / "new" / "s.csv", "--plot", tmp_path / "fig", *extra]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("kw", [{"free": "x_s"}, {"free": 3}, {"free": "c_e", "problem": "stroke"},
                                {"x_l": "a"}, {"start": 0.0}, {"method": "march"},
                                {"max_iter": 0}, {"problem": None}])
def test_rejected_api_cycle_sweep_creates_nothing(tmp_path, kw):
    kw = {"problem": "cycle", **kw}
    with pytest.raises(le.ParameterError):
        le.sweep(BDC, GRID, out=tmp_path / "a" / "s.csv", **kw)
    assert files_under(tmp_path) == []


def test_columns_and_maps_api(tmp_path):
    assert cycle_columns("f_f")[:2] == ("lam", "f_f")
    t = le.sweep(BDC, {"x_m": [0.03, 0.034]}, problem="cycle", tol=TIGHT, workers=1)
    from linear_engine.plotting import sweep_figures
    from linear_engine.plotting.sweep_maps import sweep_map_figure
    paths, note = sweep_figures(t, BDC, tmp_path)
    assert note is None and len(paths) == 6 and all(p.exists() for p in paths)
    with pytest.raises(le.ParameterError, match="quantity"):
        sweep_map_figure(list(t), t.grid, "x_max", tmp_path / "x", problem="cycle", free="c_e")
    with pytest.raises(le.ParameterError, match="quantity"):
        sweep_map_figure(list(t), t.grid, "mu", tmp_path / "x")        # a stroke quantity?
    shutil.rmtree(tmp_path)
