"""Injected failures: each method reports converged = False, names the cause and
what to try, and the command line exits 1 (its result still printed).

An integrator out of steps (a tiny ``max_num_steps``), ``max_iter = 1``, a root
outside ``[lam_min, lam_max]``, IPOPT stopping early, and a solver that claims
success at a wrong ``lam`` (solve re-checks, it never trusts a status).
"""
from __future__ import annotations

import json

import casadi as ca
import pytest

import linear_engine as le
from linear_engine import cli
from linear_engine.xmax import XmaxEvaluator

EQ3 = le.EngineParams.from_preset("paper-eq3")          # lam* = 1.0404, bounds 0.25 .. 4
TINY = le.SimOptions(max_num_steps=3)
ITERATED = [m for m in le.METHODS if m != "analytic"]   # analytic has no iterations


def assert_reported(r, *words):
    assert not r.converged
    assert r.message.startswith("not converged: ")
    for w in words:
        assert w in r.message, (w, r.message)


# -- the integrator runs out of steps -----------------------------------------------------------
@pytest.mark.parametrize("method", le.METHODS)
def test_integrator_out_of_steps(method):
    r = le.solve(EQ3, method, lam0=1.0, sim_options=TINY)
    # The cause (CVODES's flag and the limit), and what to try.
    assert_reported(r, "CV_TOO_MUCH_WORK", "max_num_steps = 3", "sim_options",
                    "larger max_num_steps")
    assert r.n_sim == 0 or method == "scipy"           # no stroke of CVODES succeeded


def test_integrator_out_of_steps_after_the_first_strokes():
    # Steps enough for a stroke at lam near 1 but not for the stiff wall at lam_min:
    # the method fails where it steps there, and says so; or it never goes there.
    opts = le.SimOptions(max_num_steps=60)
    for method in ("heuristic", "newton", "ipopt"):
        r = le.solve(EQ3, method, lam0=EQ3.lam_min, sim_options=opts)
        if r.converged:
            assert abs(r.lam - le.reference.lam_star(EQ3)) <= 1e-9
        else:
            assert "CV_TOO_MUCH_WORK" in r.message and "max_num_steps = 60" in r.message


# -- max_iter = 1 ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ITERATED)
def test_max_iter_one(method):
    r = le.solve(EQ3, method, lam0=2.0, max_iter=1)
    assert_reported(r, "the root lies inside the bounds", "try more iterations (max_iter)")
    assert r.iterations <= 1
    cause = {"heuristic": "max_iter = 1 reached", "newton": "max_iter = 1 reached",
             "ipopt": "Maximum_Iterations_Exceeded", "collocation": "Maximum_Iterations_Exceeded",
             "shooting": "max_iteration_reached", "scipy": "max_iter = 1",
             "newton-fd": "max_iter = 1 reached", "secant": "max_iter = 1 reached",
             "illinois": "max_iter = 1 reached", "halley": "max_iter = 1 reached"}[method]
    assert cause in r.message


# -- the root outside [lam_min, lam_max] ---------------------------------------------------------------
@pytest.mark.parametrize("method", le.METHODS)
@pytest.mark.parametrize("change, words", [
    ({"lam_max": 1.0}, ["root outside bounds", "lam_max = 1.0", "> x_s", "raise lam_max"]),
    ({"lam_min": 1.1}, ["root outside bounds", "lam_min = 1.1", "< x_s", "lower lam_min"]),
])
def test_root_outside_the_bounds(method, change, words):
    p = EQ3.replace(**change)
    for lam0 in (p.lam_min, p.lam_max):
        r = le.solve(p, method, lam0=lam0)
        assert_reported(r, *words)
        if method in ("heuristic", "newton", "scipy", "analytic"):   # the bracketing ones
            assert r.n_sim <= 12, (method, r.n_sim)       # found out quickly, not by max_iter


# -- IPOPT stopping early ------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["ipopt", "collocation"])
def test_ipopt_stops_early(method):
    r = le.solve(EQ3, method, lam0=2.0, max_iter=2)
    assert_reported(r, "IPOPT returned Maximum_Iterations_Exceeded", "try more iterations")
    assert r.info["ipopt_status"] == "Maximum_Iterations_Exceeded"


def test_ipopt_claiming_success_at_a_wrong_lam(monkeypatch):
    """nlpsol does not raise on failure and its status can be wrong: solve re-checks."""
    real = ca.nlpsol

    class Liar:
        def __init__(self, *args, **kwargs):
            self.solver = real(*args, **kwargs)

        def __call__(self, **kw):
            return {"x": ca.DM(kw["x0"]), "f": ca.DM(0), "g": ca.DM(0)}     # no iteration at all

        def stats(self):
            return {"return_status": "Solve_Succeeded", "success": True, "iter_count": 0}
    monkeypatch.setattr(ca, "nlpsol", Liar)
    r = le.solve(EQ3, "ipopt", lam0=2.0)
    assert r.lam == 2.0 and r.info["ipopt_status"] == "Solve_Succeeded"
    assert_reported(r, "|x_max - x_s| =", "> tol", "the root lies inside the bounds")


# -- the command line: exit 1, the result still printed ----------------------------------------------
def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv, words", [
    (["solve", "--option", "max_iter=1", "--lam0", "2"], ["max_iter = 1 reached", "try more"]),
    (["solve", "--method", "ipopt", "--option", "max_iter=1", "--lam0", "2"],
     ["Maximum_Iterations_Exceeded"]),
    (["solve", "--method", "heuristic", "--set", "lam_min=1.1", "--lam0", "2"],
     ["root outside bounds", "lower lam_min"]),
    (["solve", "--method", "collocation", "--set", "lam_max=1.0"],
     ["root outside bounds", "raise lam_max"]),
])
def test_cli_solve_exit_1(capsys, argv, words):
    code, out, err = run(capsys, *argv)
    assert code == 1 and err == ""
    assert "converged : NO" in " ".join(out.split()) or "NO" in out
    for w in words:
        assert w in out, (w, out)
    code, out, err = run(capsys, *argv, "--json")
    doc = json.loads(out)
    assert code == 1 and doc["converged"] is False and all(w in doc["message"] for w in words)


def test_cli_integrator_out_of_steps_exit_1(capsys, monkeypatch):
    # The command line has no integrator options (see the report): inject them.
    monkeypatch.setattr(le.solvers, "XmaxEvaluator", lambda p, options=None: XmaxEvaluator(p, TINY))
    code, out, err = run(capsys, "solve", "--json")
    doc = json.loads(out)
    assert code == 1 and err == "" and doc["converged"] is False
    assert "CV_TOO_MUCH_WORK" in doc["message"] and "max_num_steps" in doc["message"]
    code, out, err = run(capsys, "compare", "--json")
    doc = json.loads(out)
    assert code == 1 and err == "" and doc["all_converged"] is False
    assert all(not r["converged"] and "CV_TOO_MUCH_WORK" in r["message"] for r in doc["results"])


def test_cli_compare_root_outside_exit_1(capsys):
    code, out, err = run(capsys, "compare", "--set", "lam_max=1.0")
    assert code == 1 and err == ""
    for m in le.METHODS:
        assert f"{m}: not converged: root outside bounds" in out, out
