"""The tolerance schedule of the iterative methods (solvers.base.Schedule):
loose strokes far from the root, the last at the decisive level, no stroke
spent twice, and no verdict decided by integrator error.
"""
from __future__ import annotations

import dataclasses
import json

import pytest

import linear_engine as le
from linear_engine import cli, reference
from linear_engine.results import Cause
from linear_engine.solvers import DEFAULT_TOL
from linear_engine.solvers import ipopt as ipopt_solver
from linear_engine.solvers.base import Outcome, RootProblem, Schedule
from linear_engine.xmax import XmaxEvaluator
from presets import EQ3, BDC

ASYM = EQ3.replace(x0=-0.01, p_l_at=-0.01, p_r_at=0.005)
PRESETS = {"paper-eq3": EQ3, "paper-bdc": BDC, "asymmetric": ASYM}


# -- issue 11, item 1: the start that failed its confirmation ---------------------------------------
@pytest.mark.parametrize("method", ["newton", "heuristic"])
def test_start_whose_last_iterate_failed_confirmation_converges(method):
    r = le.solve(EQ3, method, lam0=3.0709128)
    assert r.converged and r.cause is Cause.CONVERGED, r.message
    assert abs(r.lam - reference.lam_star(EQ3)) <= 1e-10
    assert abs(reference.x_max(EQ3, r.lam) - EQ3.x_s) <= 1e-12 + 1e-13


def test_start_whose_last_iterate_failed_confirmation_cli_exit_0(capsys):
    assert cli.main(["solve", "--lam0", "3.0709128", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["converged"] and doc["cause"] == "converged"


# -- a solve that spends no stroke twice ----------------------------------------------------------
@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("lam0", [1.0, 2.0])
def test_newton_spends_no_stroke_twice(name, lam0):
    p = PRESETS[name]
    r = le.solve(p, "newton", lam0=lam0)
    assert r.converged and abs(r.lam - reference.lam_star(p)) <= 1e-10
    levels = r.info["strokes_per_level"]
    # Every stroke is one iterate at a new lam; the answer is the last one (no
    # confirmation stroke after it), which ran at the decisive level.
    assert r.n_sim == len(r.history) == len({h.lam for h in r.history}) == sum(levels)
    assert r.info["n_check"] == 0 and r.history[-1].lam == r.lam
    assert levels[-2] >= 1 and r.info["decisive_rtol"] == le.SimOptions().rtol / 10
    assert levels[-1] == 0                  # no escalation to the finest level here
    # The early iterates, far from the root, ran at the loose level.
    assert levels[0] >= 1
    # Fewer strokes than iterating at the user's level and confirming after.
    assert r.n_sim <= {"paper-eq3": 5, "paper-bdc": 6, "asymmetric": 6}[name]


@pytest.mark.parametrize("name", PRESETS)
def test_heuristic_counts_its_strokes(name):
    p = PRESETS[name]
    r = le.solve(p, "heuristic", lam0=1.0)
    assert r.converged and abs(r.lam - reference.lam_star(p)) <= 1e-10
    assert r.n_sim == sum(r.info["strokes_per_level"]) == len(r.history) + r.info["n_again"]


def test_a_tol_the_user_level_resolves_needs_no_tighter_stroke():
    r = le.solve(EQ3, "newton", tol=1e-9)
    assert r.converged and r.info["decisive_rtol"] == le.SimOptions().rtol
    assert r.info["strokes_per_level"][-2:] == [0, 0]   # no stroke at rtol / 10 or / 100


# -- integrator error never decides ----------------------------------------------------------------
def _problem(p, tol=1e-12):
    return RootProblem(p, 1.0, tol, XmaxEvaluator(p))


def test_within_tol_at_a_coarse_level_is_not_converged():
    prob = _problem(EQ3)
    sched = Schedule(prob)
    lam = reference.lam_star(EQ3)
    loose, base, fine, finest = prob.levels
    assert sched.decisive is fine
    x, s, ev = sched.x_max(lam, predicted=1.0)          # far: the loose level
    assert ev is loose
    # Whatever its value, a loose stroke decides neither convergence nor a sign
    # below its own error.
    assert not sched.converged(0.0, loose) and not sched.converged(0.0, base)
    assert not sched.trusted(1e-10, loose) and sched.trusted(1e-10, fine)
    # Close to the root the stroke runs at the decisive level.
    assert sched.level(1e-10) is fine


def test_error_estimate_from_the_change_against_a_coarser_stroke():
    prob = _problem(EQ3)
    sched = Schedule(prob)
    lam = reference.lam_star(EQ3)
    sched.x_max(lam + 1e-9, predicted=1e-6)             # the user's level
    sched.x_max(lam, predicted=0.0)                     # decisive
    true_fine = abs(prob.levels[-2](lam).x_max - reference.x_max(EQ3, lam))
    # The estimate bounds the decisive level's true error (closed form) and is
    # far below tol here.
    assert sched.err is not None and true_fine <= sched.err + 1e-14 and sched.err < 1e-13


@pytest.mark.parametrize("rtol", [1e-12, 1e-10])
def test_tol_the_integrator_cannot_resolve_is_an_honest_failure(rtol):
    # tol = 1e-4 rtol m is above the floor (4 eps x_m) but below the error of
    # the confirmation level (rtol / 10) and of the finest (rtol / 100), to
    # which the solve escalates: said so, after a few strokes, and the closed
    # form confirms that the integrator's error at that lam exceeds tol.
    opts = le.SimOptions(rtol=rtol, atol=rtol / 100)
    r = le.solve(EQ3, "newton", tol=1e-4 * rtol, sim_options=opts)
    assert r.info["decisive_rtol"] == pytest.approx(rtol / 100)
    assert not r.converged and r.cause is Cause.TOL_NOT_RESOLVABLE and r.n_sim <= 10
    assert "loosen tol" in r.message
    fine = dataclasses.replace(opts, rtol=rtol / 100, atol=opts.atol / 100)
    true_err = abs(le.simulate(EQ3, r.lam, options=fine).x_max - reference.x_max(EQ3, r.lam))
    assert true_err > r.tol
    assert r.info["integrator_error_estimate"] == pytest.approx(true_err, rel=0.5)
    # A tol above the estimate converges, right by the closed form.
    r = le.solve(EQ3, "newton", tol=2 * r.info["integrator_error_estimate"], sim_options=opts)
    assert r.converged and abs(reference.x_max(EQ3, r.lam) - EQ3.x_s) <= r.tol


#: Fuzz set 944 (seed 20261215): a 0.23 m cylinder, the start 3% of x_m off the
#: left head. The confirmation level's error estimate was 2.5e-12 m > tol.
LONG = EQ3.replace(b_l=0.006446618880187088, p_l=9372808.498109076, p_r=42232.98537981388,
                   q_in=171.5455868150636, x_s=0.07820614162204886, n=1.3457030002481578,
                   x_m=0.23591997487695943, m_s=0.3757501790868643, x0=-0.22928434599626463,
                   p_l_at=0.04317103797116067, p_r_at=-0.12540199290458226,
                   f_f=2954.645047012469, lam_min=10.11057662909578, lam_max=35.1978722875652)


@pytest.mark.parametrize("method", ["newton", "heuristic", "ipopt", "shooting", "collocation"])
def test_a_long_stroke_escalates_to_the_finest_level(method):
    # Every method failed here (tolerance_not_resolvable, solver_failure or
    # discretization_error), although the integrator resolves the stroke 10x
    # finer: now the finest level decides, and the closed form agrees.
    r = le.solve(LONG, method, lam0=14.93081205116254)
    assert r.converged and r.cause is Cause.CONVERGED, r.message
    assert abs(reference.x_max(LONG, r.lam) - LONG.x_s) <= 1e-12 + 1e-13
    if method == "newton":
        assert r.info["decisive_rtol"] == pytest.approx(le.SimOptions().rtol / 100)
        assert r.info["strokes_per_level"][-1] >= 1


def test_a_close_answer_is_polished_not_failed(monkeypatch):
    # IPOPT stopped 6.9e-13 m from x_s (tol 1e-12 m), where the error estimate of
    # the decisive level (6.8e-13 m) made |r| + err > tol: that was reported as
    # "tolerance not resolvable" although newton and scipy converge there.
    # (Where IPOPT stops depends on the integrator's rounding; the polish itself
    # is tested below on an answer placed 5 tol off.)
    p = EQ3.replace(b_l=0.01668620631441726, p_l=896216.1199372518, p_r=15678.350324474923,
                    q_in=0.001423083302145578, x_s=0.11871760288448609, n=1.4210103968115484,
                    x_m=0.4125624743203756, m_s=0.4258569227145891, x0=-0.3344809224339387,
                    p_l_at=0.3965408186506189, p_r_at=0.37699323165444365, c_e=14.029805597194786,
                    lam_min=34.18945207435314, lam_max=511.80830031171917)
    r = le.solve(p, "ipopt", lam0=218.97142669396897)
    base = le.solve(p, "scipy", lam0=218.97142669396897)
    assert r.converged and r.cause is Cause.CONVERGED and base.converged
    slope = abs(le.simulate(p, r.lam).dx_max_dlam)
    assert abs(r.lam - base.lam) <= 2 * DEFAULT_TOL / slope
    close = base.lam + 5 * DEFAULT_TOL / slope
    monkeypatch.setattr(ipopt_solver, "run", lambda prob, opts: Outcome(close, 3))
    r = le.solve(p, "ipopt", lam0=218.97142669396897)
    assert r.converged and r.cause is Cause.CONVERGED, r.message
    assert r.info["n_polish"] >= 1 and len(r.history) >= 1
    assert abs(r.lam - base.lam) <= 2 * DEFAULT_TOL / slope
