"""solve(): its input checks, its re-check, and each failure's cause (as data) and message."""
import json
import math
import subprocess
import sys

import pytest

import linear_engine as le
from linear_engine import reference
from linear_engine.cli import main
from linear_engine.results import Cause
from presets import EQ3



def test_methods_are_the_contract():
    assert le.METHODS == ("heuristic", "newton", "newton-fd", "secant", "illinois", "halley",
                          "ipopt", "shooting", "collocation", "scipy", "analytic")


@pytest.mark.parametrize("kw, key", [
    ({"method": "regula-falsi"}, "method"),
    ({"lam0": 0.0}, "lam0"), ({"lam0": math.nan}, "lam0"), ({"lam0": 4.5}, "lam0"),
    ({"tol": -1.0}, "tol"), ({"tol": 1e-300}, "tol"), ({"tol": 1e-17}, "tol"),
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
    assert not r.converged and r.cause is Cause.MAX_ITERATIONS
    assert "max_iter = 1 reached" in r.message and "try" in r.message     # informative


@pytest.mark.parametrize("change, cause, words", [
    ({"lam_max": 1.0}, Cause.ROOT_OUTSIDE_BOUNDS, ["lam_max = 1.0", "raise lam_max"]),
    ({"lam_min": 1.1}, Cause.ROOT_OUTSIDE_BOUNDS, ["lam_min = 1.1", "lower lam_min"]),
    ({"x0": 0.0, "lam_min": 1.2}, Cause.FLAT_BRANCH, ["does not move"]),
])
def test_failure_causes(change, cause, words):
    p = EQ3.replace(**change)
    r = le.solve(p, "newton", lam0=p.lam_max)
    assert not r.converged and r.cause is cause
    for w in words:                       # the message says what to try
        assert w in r.message


def test_integrator_failure_is_reported_not_raised():
    r = le.solve(EQ3, "newton", sim_options=le.SimOptions(max_num_steps=3))
    assert not r.converged and r.cause is Cause.INTEGRATOR_FAILURE
    assert "CV_TOO_MUCH_WORK" in r.message and "lam = 1.0" in r.message


def test_converged_is_the_cause_converged():
    r = le.solve(EQ3, "newton")
    assert r.converged and r.cause is Cause.CONVERGED and r.to_dict()["cause"] == "converged"
    assert all(isinstance(c.value, str) for c in Cause)


@pytest.mark.parametrize("bounds, start", [({"lam_max": 0.9}, 0.9), ({"lam_min": 1.2}, 1.2),
                                           ({}, 1.0)])
def test_default_start_is_one_or_the_nearest_bound(bounds, start):
    p = EQ3.replace(**bounds)
    r = le.solve(p, "newton")             # no lam0: never an error for a value not typed
    assert r.lam0 == start == le.solvers.default_start(p)
    assert r.cause is (Cause.CONVERGED if not bounds else Cause.ROOT_OUTSIDE_BOUNDS)
    with pytest.raises(le.ParameterError) as e:   # a given lam0 outside stays an error
        le.solve(p, "newton", lam0=1.0 if bounds else 4.5)
    assert e.value.key == "lam0"


def test_tol_floor_is_a_few_ulps_of_x_m():
    floor = le.solvers.tol_floor(EQ3)
    assert floor == 4 * sys.float_info.epsilon * EQ3.x_m
    with pytest.raises(le.ParameterError) as e:
        le.solve(EQ3, "newton", tol=floor / 2)
    assert e.value.key == "tol" and "eps" in e.value.rule
    r = le.solve(EQ3, "newton", tol=floor)          # accepted: it may fail, with a cause
    assert r.cause in (Cause.CONVERGED, Cause.TOL_NOT_RESOLVABLE, Cause.MAX_ITERATIONS,
                       Cause.SOLVER_FAILURE)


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
    assert doc["cause"] == "converged"
    assert main(["solve", "--set", "lam_max=1.0", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["cause"] == "root_outside_bounds"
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


def test_tight_tol_is_decided_at_tighter_integrator_tolerances():
    tight, loose = le.solve(EQ3, "newton", tol=1e-12), le.solve(EQ3, "newton", tol=1e-10)
    o = le.SimOptions()
    # tol = 1e-12 m lies below 1e3 rtol x_m: the last stroke runs at rtol / 10 ...
    assert tight.info["decisive_rtol"] == o.rtol / 10
    assert loose.info["decisive_rtol"] == o.rtol
    # ... and is that stroke: the answer is x_max there, no stroke after it.
    fine = le.simulate(EQ3, tight.lam, options=le.SimOptions(rtol=o.rtol / 10, atol=o.atol / 10))
    assert tight.x_max == pytest.approx(fine.x_max, abs=1e-13)
    assert abs(fine.x_max - EQ3.x_s) <= 1e-12
    assert tight.n_sim == len(tight.history) == sum(tight.info["strokes_per_level"])
