"""Batched stroke sweeps (waves of le.solve_many) against the per-point sweep."""
from __future__ import annotations

import json
import math

import pytest
from sweeps_helpers import LOAD, SMALL, SMALL_ARGS, TOL, assert_equal_to_tolerance, run

import linear_engine as le
from linear_engine.limits import IntegrationError
from linear_engine.sweeps import read_sweep
from linear_engine.sweeps.store import RESULT_COLUMNS

# x_m = 0.02 < x_s: invalid; lam_max = 0.9 < lam*: the root outside the bounds.
MIXED = {"lam_max": [0.9, 4.0], "x_m": [0.02, 0.026, 0.028, 0.03, 0.034]}


def _calls(monkeypatch):
    """Count solve_many calls (and their sizes) made by the sweep."""
    import linear_engine.batch as batch
    sizes = []
    real = batch.solve_many

    def counting(ps, lam0s, *a, **kw):
        sizes.append(len(lam0s))
        return real(ps, lam0s, *a, **kw)
    monkeypatch.setattr(batch, "solve_many", counting)
    return sizes


def test_batched_rows_equal_the_per_point_rows(monkeypatch, tmp_path):
    grid = {"q_in": [10.0, 15.0, 20.0, 25.0, 30.0], "x_m": [0.024, 0.028, 0.032, 0.036]}
    one = le.sweep(LOAD, grid, workers=1, batch=False, out=tmp_path / "one.csv")
    sizes = _calls(monkeypatch)
    many = le.sweep(LOAD, grid, workers=1, out=tmp_path / "many.csv")
    assert sizes == [5, 5, 5]                 # waves x_m = 1, 2, 3; the first column alone
    assert many.all_converged and one.all_converged
    assert assert_equal_to_tolerance(many, one) < 1e-9
    # Every point starts from the neighbour (and extrapolation) the per-point loop uses.
    for a, b in zip(many, one):
        assert a["lam0"] == pytest.approx(b["lam0"], abs=2e-9), (a, b)
    # The same CSV: header, columns, one row a point, the same sweep (fingerprint).
    ta, tb = (tmp_path / "one.csv").read_text(), (tmp_path / "many.csv").read_text()
    assert ta.splitlines()[0] == tb.splitlines()[0]
    assert sorted(r["index"] for r in read_sweep(tmp_path / "many.csv")) == list(range(20))
    assert many.sweep_id == one.sweep_id
    # Batched points are not dearer than solve's, but for the schedule's fold (< 1 a point).
    n_many = sum(r["n_sim"] for r in many) / len(many)
    n_one = sum(r["n_sim"] for r in one) / len(one)
    assert n_one <= n_many + 0.1 and n_many <= n_one + 1.0


def test_failed_points_are_the_same_rows(monkeypatch):
    sizes = _calls(monkeypatch)
    many = le.sweep(LOAD, MIXED, workers=1)
    assert sizes                               # the waves went through solve_many
    one = le.sweep(LOAD, MIXED, workers=1, batch=False)
    for a, b in zip(many, one):
        assert (a["index"], a["converged"], a["cause"]) == (b["index"], b["converged"],
                                                            b["cause"]), (a, b)
        if a["cause"] == "invalid_parameters":
            assert a["message"] == b["message"] and a["n_sim"] == b["n_sim"] == 0
            assert math.isnan(a["lam"])
        elif not a["converged"]:
            assert "raise lam_max" in a["message"]
    assert sum(not r["converged"] for r in many) == 2 + 4
    assert_equal_to_tolerance([r for r in many if r["converged"]],
                              [r for r in one if r["converged"]])


def test_an_integration_error_in_a_wave_is_that_points_row(monkeypatch):
    import linear_engine.batch as batch
    real_sim, real_solve = batch.simulate_many, le.solvers.solve

    def sim(ps, lams, **kw):                   # x_m = 0.03 fails in the batch ...
        out = real_sim(ps, lams, **kw)
        ps = ps if isinstance(ps, list) else [ps] * len(lams)
        return [IntegrationError(lam, "CV_TOO_MUCH_WORK") if q.x_m == 0.03 else r
                for q, lam, r in zip(ps, lams, out)]

    def solve(p, method, **kw):                # ... and in solve
        if p.x_m == 0.03:
            raise IntegrationError(1.0, "CV_TOO_MUCH_WORK")
        return real_solve(p, method, **kw)
    monkeypatch.setattr(batch, "simulate_many", sim)
    monkeypatch.setattr(le.solvers, "solve", solve)
    t = le.sweep(LOAD, {"q_in": [15.0, 20.0], "x_m": [0.026, 0.03, 0.034]}, workers=1)
    bad = [r for r in t if r["x_m"] == 0.03]
    assert [r["cause"] for r in bad] == ["integrator_failure"] * 2
    assert all(r["message"].startswith("IntegrationError: ") for r in bad)
    assert all(r["converged"] for r in t if r["x_m"] != 0.03)


def test_what_is_not_batched(monkeypatch):
    sizes = _calls(monkeypatch)
    le.sweep(LOAD, SMALL, workers=1, method="secant")
    le.sweep(LOAD, SMALL, workers=1, batch=False)
    assert sizes == []
    le.sweep(LOAD, SMALL, workers=1, max_iter=30)
    assert sizes == [3, 3, 3]
    with pytest.raises(le.ParameterError, match="batch"):
        le.sweep(LOAD, SMALL, batch="no")


def test_batched_with_two_workers_equals_serial(tmp_path):
    grid = {"q_in": [10.0, 15.0, 20.0, 25.0], "x_m": [0.024, 0.028, 0.032, 0.036]}
    ser = le.sweep(LOAD, grid, workers=1, batch=False)
    par = le.sweep(LOAD, grid, workers=2, out=tmp_path / "p.csv")
    assert par.workers == 2 and par.all_converged
    assert assert_equal_to_tolerance(par, ser) < 1e-9


def test_cli_no_batch_and_strokes_per_point(capsys, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", a, "--workers", "1")
    assert code == 0 and err == ""
    rows = read_sweep(a)
    mean = sum(r["n_sim"] for r in rows) / len(rows)
    assert f"strokes   : {mean:.3g} per point (mean n_sim)" in out
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", b, "--workers", "1",
                         "--no-batch", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    ref = read_sweep(b)
    assert doc["strokes_per_point"] == pytest.approx(sum(r["n_sim"] for r in ref) / len(ref))
    assert_equal_to_tolerance(rows, ref)
    assert a.read_text().splitlines()[0] == b.read_text().splitlines()[0]
    assert tuple(a.read_text().splitlines()[0].split(",")[3:]) == RESULT_COLUMNS


def test_a_torn_batched_csv_resumes(tmp_path):
    f = tmp_path / "b.csv"
    ref = le.sweep(LOAD, SMALL, workers=1, out=f)
    lines = f.read_bytes().splitlines(keepends=True)
    order = [int(line.split(b",")[0]) for line in lines[1:]]
    assert order != sorted(order)              # written a wave at a time, not in index order
    f.write_bytes(b"".join(lines[:6]) + lines[6][:20])    # 5 rows kept, then a torn one
    t = le.sweep(LOAD, SMALL, workers=1, out=f, resume=True)
    assert t.n_resumed == 5 and t.n_computed == 7 and t.all_converged
    rows = read_sweep(f)
    assert sorted(r["index"] for r in rows) == list(range(12))
    assert f.read_bytes().count(b"\n") == 13
    assert_equal_to_tolerance(rows, ref)
    kept = set(order[:5])
    for r, s in zip(rows, ref):
        if r["index"] in kept:
            assert r["lam"] == s["lam"] and r["n_sim"] == s["n_sim"]
