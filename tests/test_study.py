"""The solver study: profiles, causes, run_study's scoring against the references,
and ``linear-engine compare --collection``."""
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import linear_engine as le
from linear_engine import collection, reference, study
from linear_engine.cli import main
from helpers import assert_one_error_line

CASES = {c.name: c for c in collection.cases()}


def test_performance_profile_by_hand():
    inf = math.inf
    metric = {"a": np.array([1.0, 4.0, inf]), "b": np.array([2.0, 2.0, 3.0])}
    taus, rho = study.performance_profile(metric, taus=[1.0, 1.5, 2.0, 4.0])
    # ratios: a = [1, 2, inf], b = [2, 1, 1]
    assert rho["a"].tolist() == [1 / 3, 1 / 3, 2 / 3, 2 / 3]
    assert rho["b"].tolist() == [2 / 3, 2 / 3, 1.0, 1.0]


def test_data_profile_by_hand():
    b, frac = study.data_profile({"a": np.array([3.0, 5.0, math.inf])}, [2, 3, 5, 100])
    assert frac["a"].tolist() == [0.0, 1 / 3, 2 / 3, 2 / 3]


def test_a_records_cause_is_the_solves():
    res = study.run_study([CASES["eq3"]], methods=("newton",))
    assert all(type(r.cause) is le.Cause and r.cause == le.Cause.CONVERGED for r in res.records)


def test_reference_residual_is_the_closed_form():
    c = CASES["eq3-asym-a"]
    lam = c.lam_star + 1e-3
    assert study.reference_residual(c, lam) == reference.x_max(c.params, lam) - c.params.x_s
    assert study.reference_residual(c, c.lam_star) == pytest.approx(0.0, abs=1e-14)
    assert math.isnan(study.reference_residual(c, 99.0))


def test_run_study_scores_against_the_references():
    cases = (CASES["eq3"], CASES["eq3-load-40"])
    res = study.run_study(cases, ("newton", "secant", "halley"), tol=1e-10)
    assert len(res.records) == 6
    for r in res.records:
        assert r.solved and r.cause == "converged", r.message
        assert r.lam_error <= 1e-8
        assert abs(r.ref_residual) <= 10 * r.tol
        assert r.n_sim >= 1 and r.time_s > 0 and r.lam_iterates[-1] == r.lam
    s = res.summary()
    assert s["newton"]["solved"] == 2 and s["newton"]["failures"] == {}
    assert s["newton"]["median_strokes"] == np.median([r.n_sim for r in res.of("newton")])
    text = res.table()
    assert all(m in text for m in ("newton", "secant", "halley"))
    doc = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert len(doc["records"]) == 6 and set(doc["summary"]) == {"newton", "secant", "halley"}


def test_a_wrong_reference_makes_a_wrong_answer():
    # the same load case with its reference moved by 1e-4: converged runs are not confirmed
    c = CASES["eq3-load-40"]
    bad = dataclasses.replace(c, lam_star=c.lam_star + 1e-4)
    res = study.run_study((bad,), ("newton",), tol=1e-10)
    (r,) = res.records
    assert r.converged and not r.solved and r.cause == study.WRONG_ANSWER
    assert res.summary()["newton"]["failures"] == {study.WRONG_ANSWER: 1}
    assert math.isinf(res.metric("n_sim")["newton"][0])


def test_collocation_is_not_in_the_stroke_metric():
    res = study.run_study((CASES["eq3"],), ("newton", "collocation"), tol=1e-10)
    assert set(res.metric("n_sim")) == {"newton"}
    assert set(res.metric("time_s")) == {"newton", "collocation"}


@pytest.mark.parametrize("kw, key", [({"methods": ("bogus",)}, "method"),
                                     ({"tol": -1.0}, "tol"), ({"lam0": 0.0}, "lam0")])
def test_run_study_bad_input(kw, key):
    with pytest.raises(le.ParameterError) as exc:
        study.run_study((CASES["eq3"],), **kw)
    assert exc.value.key == key


def test_run_study_needs_cases():
    with pytest.raises(le.ParameterError, match="cases"):
        study.run_study(())


# -- the command line ------------------------------------------------------------
def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_compare_collection_json(capsys):
    code, out, err = run(capsys, ["compare", "--collection", "high-cr", "--json", "--tol", "1e-10"])
    assert code == 0, err
    doc = json.loads(out)
    n = len(collection.cases("high-cr"))
    assert doc["tag"] == "high-cr" and len(doc["cases"]) == n
    assert len(doc["records"]) == n * len(study.STUDY_METHODS)
    assert set(doc["summary"]) == set(study.STUDY_METHODS)
    for rec in doc["records"]:
        assert rec["solved"] == (rec["cause"] == "converged") or rec["cause"] == "wrong_answer" \
            or not rec["converged"]
        if rec["solved"]:
            assert rec["lam_error"] <= 1e-7


def test_cli_compare_collection_table_and_plots(capsys, tmp_path):
    code, out, err = run(capsys, ["compare", "--collection", "n-near-1", "--tol", "1e-8",
                                  "--plot", str(tmp_path)])
    assert code == 0, err
    assert "method" in out and "solved" in out and "failures by cause" in out
    for name in ("profile_time.png", "profile_strokes.png", "data_profile.png"):
        assert (tmp_path / name).stat().st_size > 1000


@pytest.mark.parametrize("argv, words", [
    (["compare", "--collection", "nope"], ["tag = 'nope'", "must be one of"]),
    (["compare", "--collection", "load", "--set", "c_e=1"], ["--collection", "does not combine"]),
    (["compare", "--collection", "load", "--tol", "-1"], ["tol"]),
])
def test_cli_compare_collection_bad_input(capsys, argv, words):
    code, out, err = run(capsys, argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)


@pytest.mark.slow
def test_benchmark_study_quick(tmp_path):
    bench = Path(__file__).resolve().parents[1] / "benchmarks" / "study.py"
    proc = subprocess.run([sys.executable, str(bench), "--quick", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    d = json.loads((tmp_path / "study.json").read_text())
    assert d["wrong_answers"] == 0
    assert {"study", "headline", "work_precision", "orders", "fd_vs_ad", "newton_vs_fd",
            "figures"} <= d.keys()
    assert d["orders"]["halley"]["coc"]["median"] > 2.5
    for f in d["figures"].values():
        assert Path(f).stat().st_size > 1000
