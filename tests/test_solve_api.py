"""solve(): its input checks, its re-check, and each failure cause's message."""
import json
import math
import subprocess
import sys

import pytest

import linear_engine as le
from linear_engine import reference
from linear_engine.cli import main

EQ3 = le.EngineParams.from_preset("paper-eq3")


def test_methods_are_the_contract():
    assert le.METHODS == ("heuristic", "newton", "newton-fd", "secant", "illinois", "halley",
                          "ipopt", "shooting", "collocation", "scipy", "analytic")


@pytest.mark.parametrize("kw, key", [
    ({"method": "regula-falsi"}, "method"),
    ({"lam0": 0.0}, "lam0"), ({"lam0": math.nan}, "lam0"), ({"lam0": 4.5}, "lam0"),
    ({"tol": -1.0}, "tol"),
    ({"bogus": 1}, "bogus"), ({"max_iter": 0}, "max_iter"), ({"backend": "x"}, "backend"),
])
def test_bad_input_names_the_key(kw, key):
    with pytest.raises(le.ParameterError) as e:
        le.solve(EQ3, **{"method": "newton", **kw})
    assert e.value.key == key


def test_result_fields_and_recheck():
    r = le.solve(EQ3, "newton", lam0=2.0, tol=1e-10)
    assert r.converged and r.method == "newton" and r.lam0 == 2.0 and r.tol == 1e-10
    assert abs(r.lam - reference.lam_star(EQ3)) <= 1e-9
    # re-checked with simulate (which varies by ~1e-13 m with its warm start)
    assert r.x_max == pytest.approx(le.simulate(EQ3, r.lam).x_max, abs=1e-12)
    assert r.residual == r.x_max - EQ3.x_s
    assert r.history[0].lam == 2.0 and r.history[-1].lam == r.lam
    assert all(h.step is not None for h in r.history[:-1])
    assert r.history[0].step == pytest.approx(r.history[1].lam - 2.0)
    assert r.iterations == len(r.history) - 1 and r.n_sim == len(r.history)
    assert r.t_turn == pytest.approx(reference.t_turn(EQ3, r.lam), rel=1e-8)
    assert r.time_s > 0
    json.dumps(r.to_dict())


def test_max_iter_reached():
    r = le.solve(EQ3, "newton", lam0=2.0, max_iter=1)
    assert not r.converged and "max_iter = 1 reached" in r.message and "try" in r.message


@pytest.mark.parametrize("change, words", [
    ({"lam_max": 1.0}, ["root outside bounds", "lam_max = 1.0", "raise lam_max"]),
    ({"lam_min": 1.1}, ["root outside bounds", "lam_min = 1.1", "lower lam_min"]),
    ({"x0": 0.0, "lam_min": 1.2}, ["flat branch", "does not move"]),
])
def test_failure_causes(change, words):
    p = EQ3.replace(**change)
    r = le.solve(p, "newton", lam0=p.lam_max)
    assert not r.converged
    for w in words:
        assert w in r.message


def test_integrator_failure_is_reported_not_raised():
    r = le.solve(EQ3, "newton", sim_options=le.SimOptions(max_num_steps=3))
    assert not r.converged and "CV_TOO_MUCH_WORK" in r.message and "lam = 1.0" in r.message


@pytest.mark.parametrize("name", ["x0=0 from the flat branch", "stiff start"])
def test_newton_from_hard_starts(name):
    p, lam0 = {"x0=0 from the flat branch": (EQ3.replace(x0=0.0), 3.9),
               "stiff start": (EQ3, EQ3.lam_min)}[name]
    r = le.solve(p, "newton", lam0=lam0)
    assert r.converged and abs(r.lam - reference.lam_star(p)) <= 1e-9
    assert all(p.lam_min <= h.lam <= p.lam_max for h in r.history)


def test_cli_solve_exit_codes_and_json(capsys):
    assert main(["solve", "--method", "newton", "--lam0", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["converged"] and abs(doc["lam"] - reference.lam_star(EQ3)) <= 1e-9
    for key in ("lam", "x_max", "residual", "iterations", "n_sim", "time_s", "message",
                "history", "params"):
        assert key in doc
    assert main(["solve", "--set", "lam_max=1.0"]) == 1
    out = capsys.readouterr().out
    assert "root outside bounds" in out and "converged" in out
    assert main(["solve", "--option", "max_iter=0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "max_iter" in err[0]


def test_cli_compare_subprocess():
    out = subprocess.run([sys.executable, "-m", "linear_engine", "compare", "--json"],
                         capture_output=True, text=True, timeout=300)
    doc = json.loads(out.stdout)
    assert doc["lam_ref"] == pytest.approx(reference.lam_star(EQ3), abs=1e-13)
    assert [r["method"] for r in doc["results"]] == list(le.METHODS)
    assert out.returncode == (0 if doc["all_converged"] else 1)
    assert "Traceback" not in out.stderr


def test_tight_tol_is_confirmed_at_tighter_integrator_tolerances():
    tight, loose = le.solve(EQ3, "newton", tol=1e-12), le.solve(EQ3, "newton", tol=1e-10)
    assert tight.info["n_check"] == 1 and loose.info["n_check"] == 0
    assert abs(tight.info["x_max_check"] - EQ3.x_s) <= 1e-12
    assert tight.n_sim == len(tight.history) + 1      # the check stroke is counted
