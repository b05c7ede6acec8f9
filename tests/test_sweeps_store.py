"""The sweep CSV (linear_engine.sweeps.store): resume, torn and malformed lines, the cause
column, files written before it, and the lock (two sweeps on one fresh ``out``)."""
from __future__ import annotations

import csv
import io
import multiprocessing as mp
import time

import pytest
from helpers import assert_one_error_line
from sweeps_helpers import (LOAD, SMALL, SMALL_ARGS, assert_equal_to_tolerance, files_under,
                            run, same_rows)

import linear_engine as le
from linear_engine.sweeps import RESULT_COLUMNS, columns, read_sweep


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """A finished 12-point sweep: ``(its CSV's bytes, its table)``, its rows in index order
    (per point: a batched sweep writes them a wave at a time)."""
    f = tmp_path_factory.mktemp("full") / "full.csv"
    t = le.sweep(LOAD, SMALL, workers=1, out=f, batch=False)
    return f.read_bytes(), t


def lines_of(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


# -- resume -------------------------------------------------------------------------------------
def test_resume_keeps_rows_and_truncates_a_partial_line(tmp_path, full):
    data, ref = full
    f = tmp_path / "r.csv"
    lines = lines_of(data)
    # Keep the header and 4 rows, then half a row without its newline (a kill mid-write).
    f.write_bytes(b"".join(lines[:5]) + lines[5][:20])
    t = le.sweep(LOAD, SMALL, workers=1, out=f, resume=True)
    assert t.n_resumed == 4 and t.n_computed == 8
    rows = read_sweep(f)
    assert sorted(r["index"] for r in rows) == list(range(12))
    assert f.read_bytes().count(b"\n") == 13 and f.read_bytes().endswith(b"\n")
    assert_equal_to_tolerance(rows, ref)
    same_rows(rows[:4], ref[:4])                      # the kept rows are untouched
    # The resumed points warm-start from the kept ones.
    assert all(r["lam0"] != 1.0 for r in t[4:])
    # Nothing left: nothing computed, the file unchanged.
    before = f.read_bytes()
    again = le.sweep(LOAD, SMALL, workers=2, out=f, resume=True)
    assert again.n_computed == 0 and again.n_resumed == 12 and f.read_bytes() == before
    # resume on a missing file is a fresh sweep.
    g = tmp_path / "new.csv"
    assert le.sweep(LOAD, {"x_m": [0.03]}, out=g, resume=True).n_computed == 1


@pytest.mark.parametrize("tail", [
    "half a row", "empty line", "garbage", "bad bool", "nul bytes", "too many fields",
    "torn sweep_id"])
def test_malformed_last_line_is_dropped_on_resume(tmp_path, full, tail):
    # A torn last line that ends in a newline (issue 11 item 9: it used to refuse the file).
    data, ref = full
    lines = lines_of(data)
    bad = {"half a row": lines[5][:20] + b"\n",
           "empty line": b"\n",
           "garbage": b"\x89\xff not a row\n",
           "bad bool": lines[5].replace(b",true,", b",maybe,"),
           "nul bytes": b"\0" * 30 + b"\n",
           "too many fields": lines[5].rstrip(b"\n") + b",extra\n",
           "torn sweep_id": lines[5][:-6] + b"\n"}[tail]
    assert bad.endswith(b"\n") and bad != lines[5]
    f = tmp_path / "m.csv"
    f.write_bytes(b"".join(lines[:5]) + bad)
    assert [r["index"] for r in read_sweep(f)] == [0, 1, 2, 3]      # read_sweep drops it too
    t = le.sweep(LOAD, SMALL, workers=1, out=f, resume=True)
    assert t.n_resumed == 4 and t.n_computed == 8 and t.all_converged
    after = f.read_bytes()
    assert after.count(b"\n") == 13 and all(line.strip() for line in after.splitlines())
    assert bad == b"\n" or bad not in after
    rows = read_sweep(f)
    assert sorted(r["index"] for r in rows) == list(range(12))
    assert_equal_to_tolerance(rows, ref)


def test_malformed_line_elsewhere_refuses(capsys, tmp_path, full):
    data, _ = full
    lines = lines_of(data)
    f = tmp_path / "m.csv"
    f.write_bytes(b"".join(lines[:3]) + lines[3][:20] + b"\n" + b"".join(lines[4:6]))
    before = f.read_bytes()
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", f, "--resume")
    assert code == 2 and out == ""
    assert_one_error_line(err, "--resume", str(f), "line 4 is malformed", "use another --out")
    assert f.read_bytes() == before
    with pytest.raises(le.ParameterError, match="not a sweep CSV"):
        read_sweep(f)


def test_refuse_existing_and_mismatched(capsys, tmp_path):
    f = tmp_path / "m.csv"
    code, _, _ = run(capsys, "sweep", *SMALL_ARGS, "--out", f, "--workers", "1")
    assert code == 0
    before = f.read_bytes()
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", f)
    assert code == 2 and out == ""
    assert_one_error_line(err, "--out", str(f), "exists; use --resume or another --out")
    bad = [
        (["--grid", "q_in=12,18,24", "--grid", "x_m=0.026,0.03", "--set", "c_e=40"],
         ["does not match this sweep's grid"]),
        (["--grid", "q_in=12,18,24", "--set", "c_e=40"], ["header does not match"]),
        (["--grid", "x_m=0.026,0.03,0.034,0.04", "--grid", "q_in=12,18,24", "--set", "c_e=40"],
         ["header does not match"]),
        ([*SMALL_ARGS, "--set", "c_e=41"], ["another sweep", "sweep_id"]),
        ([*SMALL_ARGS, "--method", "heuristic"], ["another sweep"]),
        ([*SMALL_ARGS, "--tol", "1e-11"], ["another sweep"]),
    ]
    for argv, words in bad:
        code, out, err = run(capsys, "sweep", *argv, "--out", f, "--resume")
        assert code == 2 and out == "", argv
        assert_one_error_line(err, "--resume", str(f), "use another --out", *words)
        assert f.read_bytes() == before
    # A different lam0 or worker count is the same sweep.
    code, out, _ = run(capsys, "sweep", *SMALL_ARGS, "--out", f, "--resume", "--lam0", "2",
                       "--workers", "2")
    assert code == 0 and "none (every point was in the CSV)" in out


# -- the cause column ----------------------------------------------------------------------------
def without_cause(data: bytes) -> bytes:
    """The CSV as linear_engine 0.1 wrote it: no cause column."""
    rows = list(csv.reader(io.StringIO(data.decode())))
    drop = rows[0].index("cause")
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([r[:drop] + r[drop + 1:] for r in rows])
    return buf.getvalue().encode()


def test_cause_column(full):
    data, t = full
    header = lines_of(data)[0].decode().rstrip("\n").split(",")
    assert header == list(columns(["q_in", "x_m"]))
    assert header[-3:] == ["cause", "message", "sweep_id"] and "cause" in RESULT_COLUMNS
    assert all(r["cause"] == "converged" for r in t)


def test_csv_written_before_the_cause_column(capsys, tmp_path, full):
    data, t = full
    old = without_cause(data)
    f = tmp_path / "old.csv"
    f.write_bytes(old[: old.index(b"\n", len(old) // 2) + 1])     # a partial old sweep
    before = f.read_bytes()
    code, out, err = run(capsys, "sweep", *SMALL_ARGS, "--out", f, "--resume")
    assert code == 2 and out == ""
    assert_one_error_line(err, "--resume", str(f), "written before", "cause column",
                          "use another --out")
    assert f.read_bytes() == before and files_under(tmp_path) == ["old.csv"]
    # read_sweep reads it: "converged" where it converged (the only cause a row can be sure of).
    back = read_sweep(f)
    assert 0 < len(back) < 12 and list(back[0]) == list(columns(["q_in", "x_m"]))
    same_rows(back, t[:len(back)], skip=("time_s",))


# -- the lock: two sweeps on one fresh out --------------------------------------------------------
RACE_GRID = {"x_m": [0.026, 0.03]}


def _racer(path, barrier, results):
    barrier.wait()
    try:
        t = le.sweep(LOAD, RACE_GRID, workers=1, out=path)
        results.put(("ok", t.n_computed))
    except le.ParameterError as exc:
        results.put(("refused", str(exc)))
    except BaseException as exc:      # anything else is a failure of the test
        results.put(("error", repr(exc)))


@pytest.mark.parametrize("resume", [False, True], ids=["fresh", "resume"])
def test_two_sweeps_started_together_write_each_row_once(tmp_path, resume):
    # Issue 11 item 8: both passed the "exists" check before either took the lock, and every
    # row was written twice. Now the file is created locked, and what to do with an existing
    # one is decided under the lock.
    ctx = mp.get_context("fork")
    for attempt in range(8):
        f = tmp_path / f"race{attempt}.csv"
        barrier, results = ctx.Barrier(2), ctx.Queue()
        procs = [ctx.Process(target=_racer_resume if resume else _racer,
                             args=(f, barrier, results)) for _ in range(2)]
        for p in procs:
            p.start()
        got = sorted(results.get(timeout=60) for _ in procs)
        for p in procs:
            p.join(timeout=60)
        rows = read_sweep(f)
        assert sorted(r["index"] for r in rows) == [0, 1], (attempt, got, f.read_text())
        assert f.read_bytes().count(b"\n") == 3 and files_under(tmp_path)[-1] == f.name
        kinds = [k for k, _ in got]
        if resume:                     # the second finds the rows done, or waits and refuses
            assert "error" not in kinds and sum(v for k, v in got if k == "ok") == 2, got
        else:
            assert kinds == ["ok", "refused"], got
            assert "exists" in got[1][1] or "locked" in got[1][1], got
    assert not any(n.endswith(".part") for n in files_under(tmp_path))


def _racer_resume(path, barrier, results):
    barrier.wait()
    try:
        t = le.sweep(LOAD, RACE_GRID, workers=1, out=path, resume=True)
        results.put(("ok", t.n_computed))
    except le.ParameterError as exc:
        results.put(("refused" if "locked" in str(exc) else "error", str(exc)))
    except BaseException as exc:
        results.put(("error", repr(exc)))


def test_a_locked_out_is_refused(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    f = tmp_path / "l.csv"
    le.sweep(LOAD, {"x_m": [0.03, 0.034]}, out=f, workers=1)
    f.write_bytes(b"".join(lines_of(f.read_bytes())[:2]))          # one row done
    before = f.read_bytes()
    with open(f, "rb") as other:       # another sweep writing it
        fcntl.flock(other, fcntl.LOCK_EX)
        t0 = time.monotonic()
        with pytest.raises(le.ParameterError, match="being written by another sweep"):
            le.sweep(LOAD, {"x_m": [0.03, 0.034]}, out=f, workers=1, resume=True)
        assert time.monotonic() - t0 < 10
    assert f.read_bytes() == before
    assert le.sweep(LOAD, {"x_m": [0.03, 0.034]}, out=f, workers=1, resume=True).n_computed == 1


def test_an_empty_existing_out_is_used(tmp_path):
    f = tmp_path / "e.csv"
    f.write_bytes(b"")
    t = le.sweep(LOAD, {"x_m": [0.03]}, out=f, workers=1)
    assert t.n_computed == 1 and len(read_sweep(f)) == 1


def test_messages_are_one_csv_line(tmp_path, monkeypatch):
    real = le.solve

    def chatty(p, method, **kw):
        if p.x_m == 0.03:
            raise RuntimeError('first line\nsecond, "quoted"\r\n\tthird')
        return real(p, method, **kw)
    monkeypatch.setattr(le.solvers, "solve", chatty)
    f = tmp_path / "c.csv"
    t = le.sweep(LOAD, {"x_m": [0.026, 0.03]}, workers=1, out=f)
    assert t[1]["message"] == 'RuntimeError: first line second, "quoted" third'
    assert t[1]["cause"] == "exception" and not t[1]["converged"]
    assert f.read_bytes().count(b"\n") == 3
    same_rows(read_sweep(f), t)
