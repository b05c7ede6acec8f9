"""Helpers shared by the sweep tests (tests/test_sweeps*.py)."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import linear_engine as le
from linear_engine import cli

EQ3 = le.EngineParams.from_preset("paper-eq3")
LOAD = EQ3.replace(c_e=40.0)
SMALL = {"q_in": [12.0, 18.0, 24.0], "x_m": [0.026, 0.03, 0.034, 0.04]}
SMALL_ARGS = ["--grid", "q_in=12,18,24", "--grid", "x_m=0.026,0.03,0.034,0.04", "--set", "c_e=40"]
TOL = le.solvers.DEFAULT_TOL
#: The worktree whose package the subprocesses import (the one under test).
ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def env() -> dict:
    """The environment of a subprocess that imports this worktree's package."""
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return e


def command(*argv, **kw) -> subprocess.CompletedProcess:
    """``linear-engine ARGV`` in a subprocess."""
    return subprocess.run([sys.executable, "-m", "linear_engine", *map(str, argv)],
                          capture_output=True, text=True, timeout=kw.pop("timeout", 120),
                          env=env(), **kw)


def same(a, b) -> bool:
    """Equal values, nan equal to nan."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def same_rows(rows_a, rows_b, skip=()):
    assert len(rows_a) == len(rows_b)
    for a, b in zip(rows_a, rows_b):
        assert list(a) == list(b)
        for k in a:
            if k not in skip:
                assert same(a[k], b[k]), (k, a, b)


def assert_equal_to_tolerance(rows, ref, p=LOAD, tol=TOL):
    """Same points, both converged, lam equal to what tol on x_max allows (plus round-off):
    ``|lam - lam_ref| <= 2 tol / |dx_max/dlam|``."""
    assert [r["index"] for r in rows] == [r["index"] for r in ref]
    worst = 0.0
    for r, s in zip(rows, ref):
        assert r["converged"] and s["converged"], (r, s)
        q = p.replace(**{k: r[k] for k in r if k in p.keys()})
        slope = abs(le.simulate(q, s["lam"]).dx_max_dlam)
        assert abs(r["lam"] - s["lam"]) <= 2 * tol / slope + 1e-13, (r, s)
        worst = max(worst, abs(r["lam"] - s["lam"]))
        for k in ("energy_out", "power", "t_turn", "frequency"):
            assert r[k] == pytest.approx(s[k], rel=1e-8), k
    return worst


def data_rows(path) -> int:
    try:
        return max(0, Path(path).read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def kill_after(argv, path, rows, sig):
    """Start ``linear-engine ARGV`` in its own session; send ``sig`` to its process group once
    ``rows`` rows are in ``path``. Returns ``(exit code, stdout, stderr, rows written)``."""
    # a shell without job control starts background jobs with SIGINT ignored, and a child
    # inherits that: the command under test gets Ctrl-C's default, as from a terminal
    proc = subprocess.Popen([sys.executable, "-m", "linear_engine", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=env(),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while data_rows(path) < rows and proc.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.005)
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:       # it finished first
        pass
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err, data_rows(path)


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*"))
