"""``linear-engine cycle``: design and operating point, JSON, the figure, exit codes."""
from __future__ import annotations

import json

import pytest
from helpers import assert_one_error_line

import linear_engine as le
from linear_engine import cli


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_design_json_matches_python(capsys):
    code, out, err = run(capsys, "cycle", "--preset", "paper-bdc", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    r = le.solve_cycle(le.EngineParams.from_preset("paper-bdc"))
    assert doc["lam"] == pytest.approx(r.lam, rel=1e-12)
    assert doc["free_value"] == pytest.approx(r.free_value, rel=1e-10)
    assert doc["converged"] and doc["cause"] == "converged"
    assert doc["params"]["c_e"] == pytest.approx(r.free_value, rel=1e-10)
    for k in ("frequency", "power", "efficiency", "mu", "stable", "t", "x", "v"):
        assert k in doc


def test_text_summary_and_plot(capsys, tmp_path):
    code, out, err = run(capsys, "cycle", "--set", "f_f=20", "--x-l", "-0.021", "--plot",
                         str(tmp_path))
    assert code == 0 and err == "", err
    assert "frequency" in out and "mu" in out and "cycle figure" in out
    assert (tmp_path / "cycle.png").stat().st_size > 10000


def test_operating_point(capsys):
    d = le.solve_cycle(le.EngineParams.from_preset("paper-eq3"))
    code, out, err = run(capsys, "cycle", "--operating-point", "--lam", repr(d.lam), "--set",
                         f"c_e={d.free_value!r}", "--x-l", "-0.0222", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["problem"] == "operating_point" and abs(doc["x_l"] - d.x_l) <= 1e-9
    assert doc["mu"] == pytest.approx(d.mu, rel=1e-6)


def test_not_converged_exit_1(capsys):
    code, out, err = run(capsys, "cycle", "--set", "lam_max=0.9")
    assert code == 1 and "NO (no_periodic_orbit)" in out


@pytest.mark.parametrize("argv, words", [
    (["--free", "bore"], ["free", "unknown key"]),
    (["--free", "lam"], ["free", "always an unknown"]),
    (["--x-l", "0.01", "--x-r", "0"], ["x_l", "< x_r"]),
    (["--x-r", "0.05"], ["x_r", "between the heads"]),
    (["--x-l", "abc"], ["x_l", "abc"]),
    (["--operating-point"], ["--lam", "required"]),
    (["--lam", "1.0"], ["--lam", "--operating-point"]),
    (["--operating-point", "--lam", "1", "--x-r", "0.02"], ["--x-r", "design"]),
    (["--method", "march"], ["method", "one of"]),
    (["--start", "-3"], ["start", "> 0"]),
    (["--set", "c_f=-1"], ["c_f", ">= 0"]),
])
def test_bad_input_exit_2(capsys, argv, words):
    code, out, err = run(capsys, "cycle", *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
