"""Interrupted sweeps: kill -9, Ctrl-C, a dask scheduler killed; then ``--resume``.

A sweep's result does not depend on being interrupted: killed and resumed, or
run on dask, it ends with the same exit code as the uninterrupted run and every
``lam`` within ``2 tol / |dx_max/dlam|`` of it (issue 11).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from sweeps_helpers import (LOAD, assert_equal_to_tolerance, command, data_rows, env,
                            kill_after, run, same_rows)

import linear_engine as le
from linear_engine.sweeps import read_sweep

# 40 points with the SciPy method (~50 ms a point, and it ignores lam0: the same answer
# whatever the warm start, so resumed rows must equal an uninterrupted sweep's exactly).
KILL_GRID = {"q_in": list(np.linspace(10.0, 30.0, 5)), "x_m": list(np.linspace(0.026, 0.04, 8))}
KILL_ARGS = ["sweep", "--grid", "q_in=10:30:5", "--grid", "x_m=0.026:0.04:8", "--set", "c_e=40",
             "--method", "scipy", "--no-progress"]


def _check_resumed(path, reference):
    rows = read_sweep(path)
    assert sorted(r["index"] for r in rows) == list(range(40))      # each point exactly once
    assert len(path.read_bytes().splitlines()) == 41
    same_rows(rows, reference, skip=("time_s", "lam0"))


@pytest.fixture(scope="module")
def kill_reference():
    return le.sweep(LOAD, KILL_GRID, method="scipy", workers=2)


def test_sigkill_then_resume(tmp_path, kill_reference):
    f = tmp_path / "k.csv"
    argv = [*KILL_ARGS, "--out", f, "--workers", "1"]
    code, out, err, n = kill_after(argv, f, 6, signal.SIGKILL)
    assert code == -signal.SIGKILL and 6 <= n < 40, (code, n, err)
    with open(f, "ab") as fh:                  # and a torn last line, as a kill mid-write leaves
        fh.write(b"39,30.0,0.04,1.1")
    r = command(*argv, "--resume")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert f"{n} kept from the CSV" in r.stdout
    _check_resumed(f, kill_reference)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_parallel_interrupt_then_resume(tmp_path, kill_reference, sig):
    f = tmp_path / "k.csv"
    argv = [*KILL_ARGS, "--out", f, "--workers", "2"]
    code, out, err, n = kill_after(argv, f, 8, sig)
    assert 8 <= n < 40, (code, n, err)
    if sig == signal.SIGINT:                   # Ctrl-C: a clean stop, one line, exit 130
        assert code == 130 and out == ""
        assert err.splitlines() == [f"linear-engine: interrupted: {n} points are in {f}; "
                                    "run the same command with --resume to finish"]
    else:
        assert code == -signal.SIGKILL
    r = command(*argv, "--resume")
    assert r.returncode == 0, r.stderr
    _check_resumed(f, kill_reference)


# -- the result does not depend on the interruption ----------------------------------------------
# Newton, whose answer depends on the start (to what tol allows): 48 points.
NEWTON_GRID = {"q_in": list(np.linspace(10.0, 30.0, 6)), "x_m": list(np.linspace(0.026, 0.04, 8))}
NEWTON_ARGS = ["sweep", "--grid", "q_in=10:30:6", "--grid", "x_m=0.026:0.04:8", "--set", "c_e=40",
               "--no-progress"]


@pytest.mark.slow
def test_killed_resumed_or_dask_equals_uninterrupted(capsys, tmp_path):
    ref = le.sweep(LOAD, NEWTON_GRID, workers=1)
    ref_code = 0 if ref.all_converged else 1
    assert ref_code == 0                      # so that a spurious failure shows as exit 1
    # kill -9 of the command (and its workers) mid-run, then --resume.
    f = tmp_path / "k.csv"
    argv = [*NEWTON_ARGS, "--out", f, "--workers", "2"]
    code, _, err, n = kill_after(argv, f, 6, signal.SIGKILL)
    assert code == -signal.SIGKILL and 6 <= n < 48, (code, n, err)
    r = command(*argv, "--resume")
    assert r.returncode == ref_code, r.stdout + r.stderr
    rows = read_sweep(f)
    assert sorted(r["index"] for r in rows) == list(range(48))
    assert_equal_to_tolerance(rows, ref)
    # On dask.
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        g = tmp_path / "d.csv"
        code, out, err = run(capsys, *NEWTON_ARGS, "--out", g, "--backend", "dask",
                             "--scheduler", cluster.scheduler_address)
    assert code == ref_code, out + err
    assert_equal_to_tolerance(read_sweep(g), ref)


# -- a dask scheduler killed mid-sweep ------------------------------------------------------------
def _start(args, **kw):
    return subprocess.Popen([sys.executable, "-m", *args], env=env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)


def _stop(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


@pytest.mark.slow
def test_dask_scheduler_killed_mid_sweep(tmp_path, kill_reference):
    # Issue 11 item 7: a raw FutureCancelledError traceback instead of the documented line.
    pytest.importorskip("distributed")
    info = tmp_path / "scheduler.json"
    scheduler = _start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                        "--no-dashboard", "--scheduler-file", str(info)])
    worker = None
    try:
        t0 = time.monotonic()
        while not info.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        time.sleep(0.2)                            # the file is written whole
        address = json.loads(info.read_text())["address"]
        worker = _start(["distributed.cli.dask_worker", address, "--nthreads", "1",
                         "--nworkers", "1", "--no-dashboard"])
        f = tmp_path / "k.csv"
        argv = [*KILL_ARGS, "--out", f, "--backend", "dask", "--scheduler", address]
        proc = subprocess.Popen([sys.executable, "-m", "linear_engine", *map(str, argv)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env())
        while data_rows(f) < 1 and proc.poll() is None and time.monotonic() - t0 < 90:
            time.sleep(0.01)                       # the first chunk's rows are in
        _stop(scheduler)
        out, err = proc.communicate(timeout=120)
    finally:
        _stop(scheduler)
        if worker is not None:
            _stop(worker)
    n = data_rows(f)
    assert proc.returncode == 1 and out == "" and 1 <= n < 40, (proc.returncode, n, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"linear-engine: error: sweep into {f} stopped: the dask cluster "
                          "failed ("), err
    assert err.rstrip().endswith("the rows written so far are kept: fix the cause and run the "
                                 "same command with --resume"), err
    kept = read_sweep(f)
    r = command(*KILL_ARGS, "--out", f, "--resume", "--workers", "2")   # finish locally
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert f"{n} kept from the CSV" in r.stdout
    _check_resumed(f, kill_reference)
    final = {r["index"]: r for r in read_sweep(f)}
    same_rows([final[r["index"]] for r in kept], kept)            # the kept rows, untouched
