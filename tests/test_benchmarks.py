"""The benchmark scripts keep working: each runs with --quick in a subprocess,
exits 0, and writes the JSON (and figures) its readers rely on."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

import linear_engine as le

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"

pytestmark = pytest.mark.slow      # ~25 s together


def run(script, out, *extra):
    proc = subprocess.run([sys.executable, str(BENCH / script), "--quick", "--out", str(out),
                           *extra], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc.stdout


def load(out, name):
    return json.loads((out / name).read_text())


def check_convergence(out):
    d = load(out, "convergence.json")
    assert {"benchmark", "quick", "tol", "fit", "machine", "methods", "iterated", "cases",
            "runs", "orders", "orders_all_cases", "figures", "all_converged"} <= d.keys()
    assert d["methods"] == list(le.METHODS)
    assert d["all_converged"]
    assert {r["method"] for r in d["runs"]} == set(d["iterated"]) | {"analytic"}
    for r in d["runs"]:
        if r["method"] == "analytic":
            continue
        assert {"case", "lam0", "lam_error", "x_error", "n_sim_at", "order", "order_R",
                "n_sim", "iterations"} <= r.keys()
        assert len(r["lam_error"]) == len(r["x_error"]) == len(r["lam_iterates"]) >= 1
        assert r["final_lam_error"] <= 1e-10
    # Newton's measured order is superlinear (few pre-asymptotic pairs in
    # quick mode can read above 2; the full run reports the measured value).
    assert d["orders_all_cases"]["newton"]["order"]["order"] > 1.5
    for path in d["figures"].values():
        assert Path(path).stat().st_size > 0


def check_speed(out):
    d = load(out, "speed.json")
    assert {"benchmark", "quick", "repeats", "machine", "full_solve", "one_evaluation",
            "newton_n_sim", "targets", "all_meet_lam_goal", "peak_memory_mib"} <= d.keys()
    assert d["peak_memory_mib"] > 0
    assert d["all_meet_lam_goal"]
    for case, rows in d["full_solve"].items():
        assert rows["scipy"]["ratio"] == pytest.approx(1.0)
        assert {r["method"] for r in rows.values()} == set(le.METHODS)
        for r in rows.values():
            assert {"median_s", "min_s", "max_s", "ratio", "lam_error", "n_sim"} <= r.keys()
            assert 0 < r["min_s"] <= r["median_s"] <= r["max_s"]
    for case, rows in d["one_evaluation"].items():
        assert {"x_max_scipy (no derivative)", "simulate (with derivative)",
                "simulate without sensitivities"} <= rows.keys()
        for r in rows.values():
            assert abs(r["x_max_minus_simulate"]) < 1e-12
    assert [t["status"] in ("PASS", "MISS") for t in d["targets"]] == [True] * 3


def check_discretization(out):
    d = load(out, "discretization.json")
    assert {"benchmark", "quick", "machine", "n_mesh", "degrees", "cases", "series", "fit",
            "figure", "all_solved"} <= d.keys()
    assert d["all_solved"]
    for case, series in d["series"].items():
        for s in series:
            assert len(s["lam_error"]) == len(d["n_mesh"])
            # Radau IIA: order 2d - 1; the fit must see it.
            assert abs(s["observed"]["order"] - s["expected"]) < 0.5
    assert Path(d["figure"]).stat().st_size > 0


def check_sweep_throughput(out):
    d = load(out, "sweep_throughput.json")
    assert {"benchmark", "quick", "machine", "grid", "n_points", "runs", "speedup",
            "max_lam_diff", "lam_diff_within_tol", "all_converged", "targets"} <= d.keys()
    assert d["n_points"] == len(d["grid"]["q_in"]) * len(d["grid"]["x_m"]) == 50
    assert d["params"]["c_e"] > 0 and d["all_converged"] and d["lam_diff_within_tol"]
    assert set(d["runs"]) == {"serial", "workers=2"}
    for r in d["runs"].values():
        assert 0 < r["min_s"] <= r["median_s"] <= r["max_s"]
        assert r["points_per_s"] == pytest.approx(d["n_points"] / r["median_s"])
    assert d["runs"]["workers=2"]["workers"] == 2 and d["runs"]["serial"]["workers"] == 1
    assert [t["status"] in ("PASS", "MISS") for t in d["targets"]] == [True]
    c = d["cycle"]                              # the cycle sweep, batched and per point
    assert c["n_points"] == len(c["grid"]["q_in"]) * len(c["grid"]["x_m"]) == 32
    assert c["same_converged_and_cause"] and c["max_rel_diff_lam"] <= 1e-9
    assert all(r["all_converged"] for r in c["runs"].values())
    assert c["speedup"]["min"] <= c["speedup"]["median"] <= c["speedup"]["max"]


CHECKS = {"convergence.py": check_convergence, "speed.py": check_speed,
          "discretization.py": check_discretization,
          "sweep_throughput.py": check_sweep_throughput}


@pytest.mark.parametrize("script", list(CHECKS))
def test_script_quick(script, tmp_path):
    run(script, tmp_path)
    CHECKS[script](tmp_path)


def test_run_all_quick(tmp_path):
    stdout = run("run_all.py", tmp_path)
    assert "FAILED" not in stdout
    for check in CHECKS.values():
        check(tmp_path)


def test_cycle_quick(tmp_path):
    """benchmarks/cycle.py (not in run_all yet): both methods agree; the operating point is accurate."""
    run("cycle.py", tmp_path)
    d = load(tmp_path, "cycle.json")
    assert d["all_converged"] and d["operating_accurate"]
    for runs in d["design"].values():
        assert runs["scipy"]["ratio"] == pytest.approx(1.0)
        assert runs["newton"]["c_e_rel_diff_vs_scipy"] <= 1e-9
