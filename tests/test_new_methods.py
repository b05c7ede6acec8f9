"""newton-fd, secant, illinois and halley: the contract of solve, accuracy against the
closed form, and halley's second derivative against the closed form and central differences."""
import math

import pytest

import linear_engine as le
from linear_engine import reference
from linear_engine.second_order import curvature
from linear_engine.stroke import SimOptions

NEW = ("newton-fd", "secant", "illinois", "halley")
EQ3 = le.EngineParams.from_preset("paper-eq3")
BDC = le.EngineParams.from_preset("paper-bdc")
CASES = {
    "paper-eq3": EQ3,
    "paper-bdc": BDC,
    # off the symmetry x0 = -x_s, p_l_at = 0 of paper-eq3
    "non-symmetric-a": EQ3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0),
    "non-symmetric-b": BDC.replace(x0=-0.01, p_l_at=0.01, f_f=50.0),
}


@pytest.mark.parametrize("method", NEW)
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("lam0", [1.0, 2.0])
def test_reaches_closed_form(method, case, lam0):
    p = CASES[case]
    r = le.solve(p, method, lam0=lam0)
    assert r.converged, r.message
    assert abs(r.lam - reference.lam_star(p)) <= 1e-9
    # the contract: re-checked residual, a history from lam0 to lam, strokes counted
    assert abs(r.residual) <= r.tol
    assert r.history[0].lam == pytest.approx(lam0) or method == "halley"
    assert r.history[-1].lam == r.lam
    # a flat-branch point integrates nothing; every other point is one counted stroke
    moving = sum(h.x_max != p.x0 for h in r.history)
    assert r.n_sim >= moving >= 1
    assert r.iterations >= 1


def test_newton_fd_counts_its_difference_strokes():
    r = le.solve(EQ3, "newton-fd", lam0=2.0, sim_options=SimOptions(sensitivities=False))
    assert r.converged, r.message
    # every iterate but the last takes one more stroke for the difference
    assert r.n_sim >= 2 * len(r.history) - 1


def test_newton_fd_step_option_is_checked():
    with pytest.raises(le.ParameterError, match="fd_step"):
        le.solve(EQ3, "newton-fd", fd_step=-1.0)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("lam", [0.8, 1.2, 1.6, 2.5])
def test_halley_second_derivative_matches_closed_form(case, lam):
    p = CASES[case]
    if not reference.moves(p, lam):
        pytest.skip("flat branch")
    c = curvature(p, lam)
    exact = reference.d2x_max_dlam2(p, lam)
    assert c.d2x_max_dlam2 == pytest.approx(exact, rel=1e-6)
    h = 1e-4 * lam
    central = (reference.dx_max_dlam(p, lam + h) - reference.dx_max_dlam(p, lam - h)) / (2 * h)
    # the central difference's own truncation error is ~h^2 |x''''|: 1e-6 holds
    assert exact == pytest.approx(central, rel=1e-6)
    assert c.dx_max_dlam == pytest.approx(reference.dx_max_dlam(p, lam), rel=1e-8)


def test_closed_form_second_derivative_flat_branch_is_zero():
    p = CASES["non-symmetric-b"]
    lam = 2.0
    assert not reference.moves(p, lam)
    assert reference.d2x_max_dlam2(p, lam) == 0.0


def test_halley_is_third_order_on_paper_eq3():
    # from lam0 = 0.4, far below lam* = 1.04, the errors fall with
    # log(e_k+1/e_k) / log(e_k/e_k-1) near 3 while above the accuracy floor
    p = EQ3
    ls = reference.lam_star(p)
    r = le.solve(p, "halley", lam0=0.4)
    assert r.converged, r.message
    e = [abs(h.lam - ls) for h in r.history]
    e = [x for x in e if x > 1e-10]
    assert len(e) >= 3
    q = [math.log(e[k + 1] / e[k]) / math.log(e[k] / e[k - 1]) for k in range(1, len(e) - 1)]
    assert 2.5 <= q[-1] <= 3.6, (e, q)


@pytest.mark.parametrize("method", NEW)
def test_root_outside_bounds_is_a_failure(method):
    p = EQ3.replace(lam_max=0.9)        # lam* = 1.04 lies above
    r = le.solve(p, method, lam0=0.5)
    assert not r.converged
    assert "root outside bounds" in r.message
