"""Edge cases that stress the numerics: each is right or says clearly why not.

Stiff walls (lam near lam_min), n near 1 and large, q_in = 0, a start near
the left head, x0 = 0 with a flat branch inside the bracket, time scales
from microseconds to seconds (m_s), and a generator load heavy enough to
overdamp the stroke.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

import linear_engine as le
from linear_engine.results import Cause
from linear_engine import reference
from linear_engine.limits import HEAD_GAP, IntegrationError
from linear_engine.solvers.base import flat_edge
from presets import EQ3, BDC



def assert_closed_form(p, lam, x_tol=1e-10, d_rtol=1e-7):
    """simulate equals the closed form, or reports a turn within HEAD_GAP x_m of the head."""
    try:
        gap = p.x_m - reference.x_max(p, lam)
    except ValueError:                       # no turn before the head at all
        gap = 0.0
    if gap <= HEAD_GAP * p.x_m:
        with pytest.raises(IntegrationError) as e:
            le.simulate(p, lam)
        assert e.value.reaches_head
        return None
    s = le.simulate(p, lam)
    assert s.moves
    assert abs(s.x_max - reference.x_max(p, lam)) <= x_tol, (lam, s.x_max - reference.x_max(p, lam))
    d = reference.dx_max_dlam(p, lam)
    assert abs(s.dx_max_dlam - d) <= d_rtol * abs(d), (lam, s.dx_max_dlam / d - 1)
    return s


def assert_every_method_finds(p, lam0, tol=1e-10, skip=()):
    lam_star = reference.lam_star(p)
    for m in le.METHODS:
        if m in skip:
            continue
        r = le.solve(p, m, lam0=lam0, tol=tol)
        assert r.converged, (m, r.message)
        assert abs(reference.x_max(p, r.lam) - p.x_s) <= tol + 1e-11, (m, r.lam, lam_star)


# -- a stiff wall: lam near lam_min, x_max near x_m ------------------------------------------
def test_head_gap_is_the_documented_limit():
    assert HEAD_GAP == 1e-7


@pytest.mark.parametrize("n, lam", [(1.05, 0.315), (1.05, 0.2806), (1.1, 0.25), (1.01, 0.3536)])
def test_stiff_wall_turning_point_and_derivative(n, lam):
    # The turn lies 6e-8 .. 4e-9 x_m from the head. Before the fixes simulate put x_max
    # 2e-10 m off (Newton on the turning time stopped early) and dx_max/dlam up to
    # 3e-2 off (forward sensitivities near the head); now 1e-16 m and ~1e-8.
    p = EQ3.replace(n=n)
    gap = (p.x_m - reference.x_max(p, lam)) / p.x_m
    if gap <= HEAD_GAP:
        with pytest.raises(IntegrationError) as e:
            le.simulate(p, lam)
        assert e.value.reaches_head
        return
    assert 1e-9 < gap < 1e-6
    assert_closed_form(p, lam, x_tol=1e-14, d_rtol=1e-6)


def test_stroke_into_the_head_is_reported_quickly():
    # The known issue: n = 1.01, lam = 0.26 on paper-eq3 turns 8.5e-16 m from x_m.
    # CVODES used to give up with a bare CV_TOO_MUCH_WORK after 0.3 s.
    p = EQ3.replace(n=1.01)
    assert p.x_m - reference.x_max(p, 0.26) < 1e-15
    t0 = time.perf_counter()
    with pytest.raises(IntegrationError) as e:
        le.simulate(p, 0.26)
    assert time.perf_counter() - t0 < 0.05
    exc = e.value
    assert exc.reaches_head and exc.x_limit == p.x_m and exc.lam == 0.26
    msg = str(exc)
    for words in ("lam = 0.26", "kickback head", "x_m - x < 1e-07 x_m", "lam is too small",
                  "raise lam_min"):
        assert words in msg, msg
    assert "CV_" not in msg


def test_loaded_stroke_into_the_head_is_reported():
    # With a load the head is not decided before integrating (the load-free
    # stroke only bounds it): integrated, then reported the same way.
    p = EQ3.replace(n=1.05, c_e=2.0)
    with pytest.raises(IntegrationError) as e:
        le.simulate(p, 0.26)
    assert e.value.reaches_head and "raise lam_min" in str(e.value)
    s = le.simulate(p, 0.32)                 # 1e-7 x_m of the head: resolved
    assert s.moves and p.x_m - s.x_max > HEAD_GAP * p.x_m


def test_the_whole_bracket_from_lam_min_on_a_stiff_wall():
    # lam_min = 0.25 drives the piston into the head for n = 1.01; the root
    # (1.0198) is elsewhere, and every method finds it, from lam0 = lam_min too.
    p = EQ3.replace(n=1.01)
    for lam0 in (p.lam_min, 1.0):
        assert_every_method_finds(p, lam0)


def test_root_behind_the_head_region_is_reported():
    # Every lam in the bracket sends the piston into the head: the cause is named.
    p = EQ3.replace(n=1.01, lam_min=0.2, lam_max=0.3)
    for m in le.METHODS:
        r = le.solve(p, m, lam0=0.25)
        # (every bound's stroke reaches the head: x_max = x_m > x_s at lam_max too)
        assert not r.converged and r.cause is Cause.ROOT_OUTSIDE_BOUNDS, (m, r.message)
        assert "kickback head" in r.message and "raise lam" in r.message, (m, r.message)


# -- n near 1 and large ---------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1.01, 1.67])
def test_polytropic_exponent_extremes(n):
    for base in (EQ3, BDC, EQ3.replace(x0=0.0)):
        p = base.replace(n=n)
        for lam in np.geomspace(0.4, 3.0, 7):
            if reference.moves(p, lam):
                assert_closed_form(p, lam)
        assert_every_method_finds(p, 1.0)


def test_n_just_above_one():
    # n = 1 + 1e-6: the heat term almost vanishes and the power laws are near 1/x.
    p = EQ3.replace(n=1 + 1e-6)
    assert_closed_form(p, 1.0)
    r = le.solve(p, "newton", lam0=1.0)
    assert r.converged and abs(r.lam - reference.lam_star(p)) < 1e-9


# -- no heat ---------------------------------------------------------------------------------------
def test_no_heat_q_in_zero():
    for base in (EQ3, BDC, EQ3.replace(x0=0.0)):
        p = base.replace(q_in=0.0)
        for lam in (0.5, 0.9, 1.2):
            if reference.moves(p, lam):
                assert_closed_form(p, lam)
        assert_every_method_finds(p, 1.0)
    # Eq. 3 as printed without heat: lam* = sqrt(p_l x_m^n / (p_r (x_m + x_s)^n)) (x0 = -x_s).
    p = EQ3.replace(q_in=0.0)
    expected = math.sqrt(p.p_l * p.x_m ** p.n / (p.p_r * (p.x_m + p.x_s) ** p.n))
    assert reference.lam_star(p) == pytest.approx(expected, rel=1e-14)


# -- a start near the left head -------------------------------------------------------------------
@pytest.mark.parametrize("rel", [1e-2, 1e-4, 1e-6])
def test_start_near_the_left_head(rel):
    p = EQ3.replace(x0=-EQ3.x_m * (1 - rel), lam_max=40.0)
    lam_star = reference.lam_star(p)
    for lam in (0.5 * lam_star, lam_star, 2 * lam_star):
        assert_closed_form(p, lam, d_rtol=1e-6)
    r = le.solve(p, "newton", lam0=lam_star / 2, tol=1e-10)
    assert r.converged and abs(reference.x_max(p, r.lam) - p.x_s) <= 1e-10


def test_start_too_near_the_left_head_is_a_parameter_error():
    # 1e-9 x_m from the head x_max was 4e-8 m off, 1e-12 x_m 1.4e-6 m: refused.
    p = EQ3.replace(x0=-EQ3.x_m * (1 - 1e-9))
    for call in (lambda: le.simulate(p, 3.0), lambda: le.solve(p, "newton")):
        with pytest.raises(le.ParameterError) as e:
            call()
        assert e.value.key == "x0" and e.value.value == p.x0
        assert "left head" in e.value.rule and "raise x0" in e.value.rule


def test_target_too_near_the_head_is_a_parameter_error():
    p = EQ3.replace(x_m=EQ3.x_s * (1 + 1e-9), x0=0.0)
    with pytest.raises(le.ParameterError) as e:
        le.solve(p, "newton")
    assert e.value.key == "x_s" and "kickback head" in e.value.rule


# -- x0 = 0: a flat branch inside the bracket ------------------------------------------------------
def test_x0_zero_flat_branch_in_the_bracket():
    p = EQ3.replace(x0=0.0)
    lam_f, _ = flat_edge(p)
    assert p.lam_min < reference.lam_star(p) < lam_f < p.lam_max
    assert not reference.moves(p, lam_f * 1.001)
    for lam0 in (p.lam_max, lam_f * 1.001, p.lam_min):
        assert_every_method_finds(p, lam0)


@pytest.mark.parametrize("eps", [1e-4, 1e-8, 1e-10, 1e-12])
def test_tiny_strokes_at_the_flat_edge(eps):
    # Just below lam_f the piston barely moves (stroke ~4e-3 * eps m). The
    # horizon used to be a free flight over the gap to the head under the tiny
    # F(x0): ~1e6 oscillation periods, and CVODES gave up (CV_TOO_MUCH_WORK).
    p = EQ3.replace(x0=0.0)
    lam_f, slope = flat_edge(p)
    lam = lam_f * (1 - eps)
    s = le.simulate(p, lam)
    x_ref = reference.x_max(p, lam)
    assert s.moves and s.x_max > p.x0
    assert abs(s.x_max - x_ref) <= 1e-16
    # The stroke time tends to pi sqrt(m_s / k) (half a small oscillation); for
    # a 4e-14 m stroke (eps = 1e-12) v stays near round-off and t_turn is 1e-5 off.
    assert s.t_turn == pytest.approx(reference.t_turn(p, lam), rel=1e-6 if eps >= 1e-10 else 1e-4)
    if eps >= 1e-8:          # below, F(x0) itself has lost its digits (conditioning)
        assert s.dx_max_dlam == pytest.approx(reference.dx_max_dlam(p, lam), rel=1e-6)
        assert s.dx_max_dlam == pytest.approx(slope, rel=1e-3)


# -- time scales from microseconds to seconds -------------------------------------------------------
@pytest.mark.parametrize("m_s", [1e-9, 1e-6, 1e-3, 1e3, 1e6])
def test_translator_mass_extremes(m_s):
    # Without a load x_max does not depend on m_s and the stroke time scales
    # as sqrt(m_s): from ~0.2 microseconds (1e-9 kg) to ~6 s (1e6 kg).
    p = EQ3.replace(m_s=m_s)
    base = le.simulate(EQ3, 1.2)
    for lam in (0.4, 1.2, 3.0):
        assert_closed_form(p, lam)
    s = le.simulate(p, 1.2)
    assert s.t_turn == pytest.approx(base.t_turn * math.sqrt(m_s / EQ3.m_s), rel=1e-9)
    assert s.t_turn == pytest.approx(reference.t_turn(p, 1.2), rel=1e-9)
    assert_every_method_finds(p, 1.0)


def test_translator_mass_with_a_load():
    # With a load the mass matters; light translators are overdamped sooner.
    for m_s, c_e in ((1e-6, 0.05), (1e3, 2e3)):
        p = EQ3.replace(m_s=m_s, c_e=c_e)
        s = le.simulate(p, 1.0)
        assert s.moves and s.energy_out > 0 and EQ3.x0 < s.x_max < EQ3.x_m
        h = 1e-5
        fd = (le.simulate(p, 1.0 + h).x_max - le.simulate(p, 1.0 - h).x_max) / (2 * h)
        assert s.dx_max_dlam == pytest.approx(fd, rel=1e-6)


# -- a load that overdamps the stroke ---------------------------------------------------------------
def test_overdamping_load_is_reported_quickly():
    # paper-eq3 at lam = 1: the rest point F(x, 0) = 0 is x = 8.19e-4 m with a critical
    # load 2 sqrt(k m_s) = 648.6 N s/m. Above ~660 N s/m the piston creeps to it and never
    # turns; simulate said "Newton on the turning time did not converge", and at
    # 1e4 N s/m CVODES ran out of steps after 37 s.
    for c_e in (700.0, 2e3, 1e4):
        p = EQ3.replace(c_e=c_e)
        t0 = time.perf_counter()
        with pytest.raises(IntegrationError) as e:
            le.simulate(p, 1.0)
        assert time.perf_counter() - t0 < 1.0
        exc = e.value
        assert not exc.reaches_head
        assert exc.x_limit == pytest.approx(8.187756341699e-4, rel=1e-9)
        assert abs(reference.force(EQ3, exc.x_limit, 1.0)) < 1e-6
        for words in ("no resolvable turning point", "overdamps", "648.6 N s/m", "lower c_e"):
            assert words in str(exc), str(exc)


def test_just_below_critical_load_still_turns():
    # At 650-660 N s/m (just above critical) the piston still overshoots the rest
    # point and turns; checked against SciPy DOP853 at rtol 1e-13.
    for c_e, x_ref, t_ref in ((600.0, 1.2120401781803539e-03, 0.0236173202057059),
                              (650.0, 8.32773356689e-04, 0.0375692),
                              (660.0, 8.189283635045e-04, 0.0589654)):
        s = le.simulate(EQ3.replace(c_e=c_e), 1.0)
        assert s.x_max == pytest.approx(x_ref, abs=1e-12)
        assert s.t_turn == pytest.approx(t_ref, rel=1e-5)


def test_solvers_across_the_overdamped_region():
    # c_e = 700 N s/m: lam below ~0.275 turns, above it the stroke creeps. Here the root
    # lies below lam_min: every method says so instead of failing on a creeping stroke.
    p = EQ3.replace(c_e=700.0)
    for m in le.METHODS:
        r = le.solve(p, m, lam0=1.0)
        if m == "analytic":             # no closed form with a load: said so, not raised
            assert r.cause is Cause.NOT_APPLICABLE
            continue
        assert not r.converged and r.cause is Cause.ROOT_OUTSIDE_BOUNDS, (m, r.message)
        assert "lower lam_min" in r.message, (m, r.message)
    # With a lighter load the root (0.254) is inside and found, from both ends.
    p = EQ3.replace(c_e=400.0)
    for m in ("heuristic", "newton", "ipopt", "scipy"):
        for lam0 in (p.lam_min, 1.0):
            r = le.solve(p, m, lam0=lam0)
            assert r.converged and r.lam == pytest.approx(0.2539911729, abs=1e-9), (m, r.message)
