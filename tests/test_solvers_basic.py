"""The heuristic (paper's Eqs. 6-8), the SciPy baseline and the closed form,
through ``linear_engine.solve``: known roots, failure causes, the bounds of
Eq. 4, and the heuristic's observed order of convergence."""
from __future__ import annotations

import math

import numpy as np
import pytest

import linear_engine as le
from linear_engine import reference as ref
from linear_engine.results import Cause
from linear_engine.solvers import scipy_baseline
from linear_engine.solvers.base import RootProblem
from linear_engine.solvers.scipy_baseline import x_max_scipy
from linear_engine.xmax import XmaxEvaluator
from presets import EQ3, BDC

METHODS = ("heuristic", "scipy", "analytic")

# Non-symmetric cases: direct collocation and friends can be accidentally
# exact on the symmetric preset (docs/numerics.md).
CASES = {
    "paper-eq3": EQ3,
    "paper-bdc": BDC,
    "eq3-x0=0": EQ3.replace(x0=0.0),
    "eq3-p_l_at=+x_s": EQ3.replace(p_l_at=EQ3.x_s),
    "eq3-x_s=0.02": EQ3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0),
}
RUNS = [(m, name, lam0) for m in METHODS for name in CASES for lam0 in (1.0, 2.0)]

# lam at which F(x0) = 0 on paper-eq3: above it the piston does not move.
_F_LOW, _F_HIGH = ref.force(EQ3, EQ3.x0, 1e-9), ref.force(EQ3, EQ3.x0, 1.0)
LAM_FLAT = math.sqrt(_F_LOW / (_F_LOW - _F_HIGH))


def _inside(p, history):
    return all(p.lam_min <= h.lam <= p.lam_max for h in history)


# -- known roots -------------------------------------------------------------
@pytest.mark.parametrize("method,name,lam0", RUNS, ids=[f"{m}-{n}-{l:g}" for m, n, l in RUNS])
def test_finds_the_closed_form_root(method, name, lam0):
    p = CASES[name]
    r = le.solve(p, method, lam0)
    assert r.converged, r.message
    assert r.tol == 1e-12                   # the default tol of solve, m
    assert abs(r.residual) <= 1e-12
    assert abs(r.lam - ref.lam_star(p)) <= 1e-9
    assert r.history and r.n_sim >= 1 and r.time_s > 0
    assert r.history[-1].lam == pytest.approx(r.lam, abs=1e-9)


def test_known_values_of_the_presets():
    assert le.solve(EQ3, "heuristic", 1.0).lam == pytest.approx(1.0404056387532, abs=1e-9)
    assert le.solve(BDC, "heuristic", 2.0).lam == pytest.approx(1.46100044318, abs=1e-9)


@pytest.mark.parametrize("lam0", (1.0, 2.0))
def test_heuristic_history_starts_at_lam0_and_counts(lam0):
    r = le.solve(BDC, "heuristic", lam0)
    assert r.history[0].lam == lam0
    assert len(r.history) == r.iterations + 1
    # Every iterate is one stroke (none on the flat branch here), and one more
    # where the schedule integrated an iterate again at the decisive level; the
    # re-check of solve hits the evaluator's cache.
    assert r.info["n_check"] == 0
    assert r.n_sim == len({h.lam for h in r.history}) + r.info["n_again"]
    # record() fills in the step between consecutive iterates.
    for a, b in zip(r.history, r.history[1:]):
        assert a.step == pytest.approx(b.lam - a.lam, abs=1e-15)


def test_heuristic_first_steps_follow_eqs_6_to_8():
    # From lam0 = 1 on paper-eq3 x_max(1) > x_s: p_0 = +1, lam_1 = 1 + s0;
    # x_max(1.5) < x_s crosses, so Eq. 7: s_1 = s0 |x_s - x_1| / |x_0 - x_1|
    # and lam_2 = lam_1 - s_1.
    s0 = 0.5
    h = le.solve(EQ3, "heuristic", 1.0, s0=s0).history
    assert h[0].x_max > EQ3.x_s and h[1].lam == 1.0 + s0
    assert h[1].x_max < EQ3.x_s
    s1 = s0 * abs(EQ3.x_s - h[1].x_max) / abs(h[0].x_max - h[1].x_max)
    assert h[2].lam == pytest.approx(h[1].lam - s1, rel=1e-15)


def test_heuristic_doubles_its_step_until_the_first_crossing():
    # s0 is absolute: from lam0 = 0.3 with s0 = 0.01 a constant step would need
    # about 74 steps to reach lam* = 1.04; doubled it crosses after 7 (issue 11,
    # a fuzz set with lam* ~ 100 ran out of max_iter).
    r = le.solve(EQ3, "heuristic", 0.3, s0=0.01, max_iter=30)
    assert r.converged, r.message
    steps = [b.lam - a.lam for a, b in zip(r.history, r.history[1:])]
    first_cross = next(k for k, (a, b) in enumerate(zip(r.history, r.history[1:]))
                       if (a.x_max - EQ3.x_s) * (b.x_max - EQ3.x_s) < 0)
    assert steps[:first_cross + 1] == pytest.approx([0.01 * 2 ** k for k in range(first_cross + 1)])
    assert first_cross == 6 and abs(r.lam - ref.lam_star(EQ3)) <= 1e-9


def test_scipy_counts_every_integration():
    r = le.solve(EQ3, "scipy", 1.0)
    # One solve_ivp call per evaluated lam (all move), plus the re-check by simulate.
    assert r.n_sim - r.info["n_check"] == len(r.history) and r.info["n_check"] == 1
    assert r.history[0].lam == EQ3.lam_min and r.history[1].lam == EQ3.lam_max


def test_analytic_is_one_iterate():
    r = le.solve(BDC, "analytic", 1.0)
    assert len(r.history) == 1 and r.history[0].lam == r.lam
    assert r.n_sim == r.info["n_check"] == 1     # only the re-check integrates


def test_scipy_with_generator_load_agrees_with_heuristic():
    # c_e > 0 has no closed form: the two independent integrators must agree.
    p = EQ3.replace(c_e=5.0)
    a = le.solve(p, "scipy", 1.0)
    b = le.solve(p, "heuristic", 1.0)
    assert a.converged and b.converged, (a.message, b.message)
    assert abs(a.lam - b.lam) <= 1e-9
    assert a.lam < ref.lam_star(EQ3)        # the load takes energy: less kickback needed


# -- failure causes ------------------------------------------------------------
def test_heuristic_max_iter_is_named():
    r = le.solve(EQ3, "heuristic", 1.0, max_iter=1)
    assert not r.converged and r.cause is Cause.MAX_ITERATIONS
    assert "max_iter = 1 reached" in r.message
    assert r.iterations == 1 and len(r.history) == 2


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bounds,which", [({"lam_max": 1.0}, "lam_max"),
                                          ({"lam_min": 1.1}, "lam_min")])
def test_root_outside_bounds(method, bounds, which):
    p = EQ3.replace(**bounds)
    r = le.solve(p, method, min(max(1.0, p.lam_min), p.lam_max))
    assert not r.converged and r.cause is Cause.ROOT_OUTSIDE_BOUNDS
    assert which in r.message
    assert _inside(p, r.history) or method == "analytic"


def test_heuristic_stops_on_a_bound_pointing_outward():
    p = EQ3.replace(lam_max=1.0)
    r = le.solve(p, "heuristic", 1.0)
    assert r.iterations == 0 and [h.lam for h in r.history] == [1.0]


def test_scipy_reports_an_unbracketed_root():
    p = EQ3.replace(lam_max=1.0)
    prob = RootProblem(p, 1.0, 1e-12, XmaxEvaluator(p))
    out = scipy_baseline.run(prob, scipy_baseline.Options())
    assert out.cause is Cause.ROOT_OUTSIDE_BOUNDS and "not bracketed" in out.failure
    assert out.n_sim_extra == 2


def test_analytic_with_a_generator_load_is_not_applicable():
    r = le.solve(EQ3.replace(c_e=1.0), "analytic")
    assert not r.converged and r.cause is Cause.NOT_APPLICABLE and math.isnan(r.lam)
    assert "c_e = 0" in r.message and r.n_sim == 0


def test_analytic_when_friction_eats_the_drive():
    r = le.solve(EQ3.replace(f_f=1000.0), "analytic")
    assert not r.converged and math.isnan(r.lam)
    assert r.cause is Cause.ROOT_OUTSIDE_BOUNDS


@pytest.mark.parametrize("method", ("heuristic", "scipy"))
def test_flat_branch_everywhere(method):
    p = EQ3.replace(lam_min=LAM_FLAT + 0.1, lam_max=LAM_FLAT + 1.0)
    r = le.solve(p, method, LAM_FLAT + 0.5)
    assert not r.converged and r.cause is Cause.FLAT_BRANCH
    assert r.iterations <= 2 and _inside(p, r.history)


def test_heuristic_walks_off_the_flat_branch():
    # Starting where the piston does not move: p_j = -1 is the right way.
    p = EQ3.replace(lam_max=6.0)
    r = le.solve(p, "heuristic", 5.9)
    assert not ref.moves(p, 5.9)
    assert r.converged, r.message
    assert abs(r.lam - ref.lam_star(p)) <= 1e-9 and _inside(p, r.history)


@pytest.mark.parametrize("key,value", [("s0", 0.0), ("s0", -1.0), ("s0", math.inf),
                                       ("max_iter", 0), ("max_iter", 2.5)])
def test_heuristic_options_are_validated(key, value):
    with pytest.raises(le.ParameterError) as exc:
        le.solve(EQ3, "heuristic", 1.0, **{key: value})
    assert exc.value.key == key


@pytest.mark.parametrize("key,value", [("rtol", 0.0), ("atol", -1.0), ("xtol", 0.0),
                                       ("lam_rtol", 1e-17), ("max_iter", 0)])
def test_scipy_options_are_validated(key, value):
    with pytest.raises(le.ParameterError) as exc:
        le.solve(EQ3, "scipy", 1.0, **{key: value})
    assert exc.value.key == key


def test_analytic_has_no_options():
    with pytest.raises(le.ParameterError):
        le.solve(EQ3, "analytic", s0=0.5)


# -- Eq. 4: the heuristic never leaves [lam_min, lam_max] ---------------------
@pytest.mark.parametrize("name", ("paper-eq3", "paper-bdc"))
@pytest.mark.parametrize("start,s0", [("lam_max", 0.5), ("lam_max", 100.0),
                                      ("lam_min", 100.0), ("lam_min", 0.5), (1.0, 100.0)])
def test_heuristic_stays_inside_the_bounds(name, start, s0):
    p = CASES[name]
    lam0 = getattr(p, start) if isinstance(start, str) else start
    r = le.solve(p, "heuristic", lam0, s0=s0)
    assert r.history[0].lam == lam0
    assert _inside(p, r.history)
    assert r.converged, r.message
    assert abs(r.lam - ref.lam_star(p)) <= 1e-9


def test_heuristic_clips_a_step_to_the_bound():
    r = le.solve(EQ3, "heuristic", EQ3.lam_max, s0=100.0)
    assert r.history[1].lam == EQ3.lam_min


# -- the SciPy stroke -------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("lam", (0.25, 0.6, 1.0, 1.5, 3.0))
def test_x_max_scipy_matches_the_closed_form(name, lam):
    p = CASES[name]
    x, t = x_max_scipy(p, lam)
    assert abs(x - ref.x_max(p, lam)) <= 1e-10
    assert t == pytest.approx(ref.t_turn(p, lam), rel=1e-9, abs=1e-15)


def test_x_max_scipy_flat_branch():
    assert x_max_scipy(EQ3, LAM_FLAT + 0.1) == (EQ3.x0, 0.0)


# -- observed order of the heuristic ----------------------------------------------
def _order(errors, lo=1e-10, hi=1e-2):
    """Order per evaluation: slope of log(-log e) against the iterate number.

    The heuristic's errors are not monotone (an Eq. 8 step jumps back to
    about the previous error), so fit the best error so far, over the range
    where it is above the stroke's accuracy floor and past the first crossing.
    """
    best = np.minimum.accumulate(np.asarray(errors))
    j = [i for i, e in enumerate(best) if lo < e < hi]
    assert len(j) >= 4, f"too few iterates in ({lo}, {hi}): {list(best)}"
    slope = np.polyfit(j, [math.log(-math.log(best[i])) for i in j], 1)[0]
    return math.exp(slope)


@pytest.mark.parametrize("name", ("paper-eq3", "paper-bdc"))
@pytest.mark.parametrize("lam0", (1.0, 2.0))
def test_heuristic_order_of_convergence(name, lam0):
    # docs/numerics.md, "The heuristic's order": about 1.34 per evaluation ((1 + sqrt 2)^(1/3) for
    # the Eq. 7, Eq. 7, Eq. 8 cycle); measured here 1.32-1.37.
    p = CASES[name]
    r = le.solve(p, "heuristic", lam0, tol=1e-13)
    lam_star = ref.lam_star(p)
    q = _order([abs(h.lam - lam_star) for h in r.history])
    assert 1.1 <= q <= 1.7, q
