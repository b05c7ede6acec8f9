"""The exact reference (linear_engine.reference) against docs/reference.md
and against an independent SciPy DOP853 integration of Eq. 3."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad, solve_ivp

from linear_engine import EngineParams
from linear_engine import reference as ref
from presets import EQ3, BDC


# docs/reference.md, "Known values".
KNOWN_LAM_STAR = [
    ("eq3", EQ3, 1.0404056387532),
    ("eq3-x0=0", EQ3.replace(x0=0.0), 0.50659404635),
    ("eq3-f_f=100", EQ3.replace(f_f=100.0), 0.98573580422),
    ("bdc", BDC, 1.46100044318),
]

# Parameter sets for the comparison with solve_ivp: the presets, the other
# start, friction, other exponents and bores, a non-symmetric p_l_at.
CASES = {
    "eq3": EQ3,
    "bdc": BDC,
    "eq3-x0=0": EQ3.replace(x0=0.0),
    "eq3-f_f=150": EQ3.replace(f_f=150.0),
    "eq3-n=1.2": EQ3.replace(n=1.2),
    "eq3-n=1.4": EQ3.replace(n=1.4),
    "eq3-b_l=0.035": EQ3.replace(b_l=0.035),
    "bdc-b_l=0.07-x0=-0.01": BDC.replace(b_l=0.07, x0=-0.01),
}
LAMS = (0.5, 0.8, 1.1, 1.5, 2.0, 3.0)


def _ivp_force(p: EngineParams, x: float, v: float, lam: float) -> float:
    """Eq. 3 written out again, independently of linear_engine.reference."""
    A = math.pi * p.b_l ** 2 / 4
    P_l = p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** p.n
    P_r = p.p_r * ((p.x_m - p.p_r_at) / (p.x_m - x)) ** p.n
    H = p.q_in * (p.n - 1) * (p.x_m - p.x_s) ** (p.n - 1) / (p.x_m + x) ** p.n
    return A * P_l - lam ** 2 * A * P_r + H - p.f_f - p.c_e * v


def ivp_turn(p: EngineParams, lam: float) -> tuple[float, float]:
    """(x_max, t_turn) by DOP853 with a terminal event on v = 0 (+ to -)."""
    def rhs(t, z):
        return (z[1], _ivp_force(p, z[0], z[1], lam) / p.m_s)

    def stop(t, z):
        return z[1]
    stop.terminal, stop.direction = True, -1

    sol = solve_ivp(rhs, (0.0, 1.0), (p.x0, 0.0), method="DOP853", rtol=1e-12,
                    atol=(1e-14, 1e-12), events=stop)
    assert sol.status == 1 and len(sol.t_events[0]) == 1, sol.message
    return float(sol.y_events[0][0][0]), float(sol.t_events[0][0])


def _w_tol(p, x, lam):
    """Round-off floor of W near its root: the terms' size, and F times one ulp of x."""
    t = ref.work_terms(p, x)
    return 1e-13 * (t["left"] + t["heat"] + lam ** 2 * t["kick"]) + \
        4 * abs(ref.force(p, x, lam)) * np.spacing(abs(x))


# -- known values -------------------------------------------------------------
@pytest.mark.parametrize("name,p,expected", KNOWN_LAM_STAR, ids=[c[0] for c in KNOWN_LAM_STAR])
def test_lam_star_known_values(name, p, expected):
    assert ref.lam_star(p) == pytest.approx(expected, rel=0, abs=1e-10)


@pytest.mark.parametrize("name,p,expected", KNOWN_LAM_STAR, ids=[c[0] for c in KNOWN_LAM_STAR])
def test_x_max_at_lam_star_is_x_s(name, p, expected):
    lam = ref.lam_star(p)
    xm = ref.x_max(p, lam)
    assert abs(xm - p.x_s) <= 1e-13
    assert abs(ref.work(p, xm, lam)) <= _w_tol(p, xm, lam)
    assert abs(ref.work(p, p.x_s, lam)) <= _w_tol(p, p.x_s, lam)


def test_lam_star_below_bound_for_printed_eq3():
    # docs/reference.md, "Why the printed Eq. 3 cannot give 1.461".
    for x_m in (0.023, 0.0275, 0.04, 0.1):
        for x0 in (0.0, -EQ3.x_s):
            assert ref.lam_star(EQ3.replace(x_m=x_m, x0=x0)) < EQ3.lam_bound


# -- the closed form itself ----------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
def test_work_matches_quadrature_of_force(name):
    p = CASES[name]
    lam = 1.3
    for x in np.linspace(p.x0, p.x_m, 9)[1:-1]:
        num, _ = quad(lambda s: _ivp_force(p, s, 0.0, lam), p.x0, x, epsabs=1e-13, epsrel=1e-12, limit=200)
        assert ref.work(p, x, lam) == pytest.approx(num, rel=1e-11, abs=1e-12)
    t = ref.work_terms(p, 0.01)
    assert ref.work(p, 0.01, lam) == pytest.approx(
        t["left"] + t["heat"] - lam ** 2 * t["kick"] - t["friction"], rel=1e-14)
    assert t["friction"] == pytest.approx(p.f_f * (0.01 - p.x0))
    assert min(t["left"], t["kick"]) > 0 and t["heat"] >= 0


def test_force_vectorised_and_work_is_vectorised():
    x = np.linspace(-0.02, 0.02, 7)
    f = ref.force(EQ3, x, 1.2)
    assert f.shape == x.shape
    assert np.all(np.diff(f) < 0)  # F strictly decreasing
    assert f[3] == pytest.approx(_ivp_force(EQ3, x[3], 0.0, 1.2), rel=1e-14)
    w = ref.work(EQ3, x, 1.2)
    assert w.shape == x.shape
    assert w[2] == pytest.approx(ref.work(EQ3, x[2], 1.2), rel=1e-15)
    assert ref.force(EQ3.replace(c_e=10.0), 0.0, 1.0, v=2.0) == pytest.approx(
        ref.force(EQ3, 0.0, 1.0) - 20.0, rel=1e-14)
    with pytest.raises(ValueError, match="x_m"):
        ref.force(EQ3, EQ3.x_m, 1.0)


# -- against solve_ivp ---------------------------------------------------------
def _moving_cases():
    for name, p in CASES.items():
        for lam in LAMS:
            if ref.moves(p, lam):
                yield name, lam


MOVING = list(_moving_cases())


def test_enough_moving_cases():
    assert len(MOVING) >= 40


@pytest.mark.parametrize("name,lam", MOVING, ids=[f"{n}-lam={l}" for n, l in MOVING])
def test_x_max_and_t_turn_against_solve_ivp(name, lam):
    p = CASES[name]
    x_ivp, t_ivp = ivp_turn(p, lam)
    assert abs(ref.x_max(p, lam) - x_ivp) <= 1e-10
    assert ref.t_turn(p, lam) == pytest.approx(t_ivp, rel=1e-8)


@pytest.mark.parametrize("name", list(CASES))
def test_x_max_strictly_decreasing_and_a_root(name):
    p = CASES[name]
    lams = [lam for lam in np.linspace(0.3, 4.0, 60) if ref.moves(p, lam)]
    assert len(lams) >= 10
    xs = np.array([ref.x_max(p, lam) for lam in lams])
    assert np.all(np.diff(xs) < 0)
    assert np.all((xs > p.x0) & (xs < p.x_m))
    for lam, xm in zip(lams, xs):
        assert abs(ref.work(p, xm, lam)) <= _w_tol(p, xm, lam)
        assert ref.force(p, xm, lam) < 0


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("lam", (0.6, 1.0, 1.7, 2.5))
def test_dx_max_dlam_against_finite_difference(name, lam):
    p = CASES[name]
    h = 1e-5 * lam
    if not ref.moves(p, lam + h):
        pytest.skip("flat branch")
    fd = (ref.x_max(p, lam + h) - ref.x_max(p, lam - h)) / (2 * h)
    d = ref.dx_max_dlam(p, lam)
    assert d < 0
    assert d == pytest.approx(fd, rel=1e-6)


# -- edge cases ----------------------------------------------------------------
def test_flat_branch():
    p = EQ3.replace(x0=0.0)
    lam = 3.0
    assert ref.force(p, p.x0, lam) <= 0
    assert not ref.moves(p, lam)
    assert ref.x_max(p, lam) == p.x0
    assert ref.dx_max_dlam(p, lam) == 0.0
    assert ref.t_turn(p, lam) == 0.0


def _dforce_dx(p, x, lam):
    """dF/dx of Eq. 3 (c_e = 0), N/m, written out."""
    A, n = math.pi * p.b_l ** 2 / 4, p.n
    c_left = A * p.p_l * (p.x_m + p.p_l_at) ** n + p.q_in * (n - 1) * (p.x_m - p.x_s) ** (n - 1)
    c_kick = lam ** 2 * A * p.p_r * (p.x_m - p.p_r_at) ** n
    return -n * c_left * (p.x_m + x) ** (-n - 1) - n * c_kick * (p.x_m - x) ** (-n - 1)


@pytest.mark.parametrize("x0", [0.0, -EQ3.x_s])
@pytest.mark.parametrize("closeness", [1e-3, 1e-6, 1e-9])
def test_barely_moving_stroke_is_tiny_and_accurate(x0, closeness):
    # F(x0) tiny positive: a small oscillation about the equilibrium,
    # x_max ~ x0 - 2 F(x0) / F'(x0) and t_turn ~ pi sqrt(m_s / -F'(x0)).
    p = EQ3.replace(x0=x0)
    A, n = math.pi * p.b_l ** 2 / 4, p.n
    drive = A * p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x0)) ** n + \
        p.q_in * (n - 1) * (p.x_m - p.x_s) ** (n - 1) / (p.x_m + x0) ** n
    kick1 = A * p.p_r * ((p.x_m - p.p_r_at) / (p.x_m - x0)) ** n
    lam = math.sqrt(drive / kick1) * (1 - closeness)  # F(x0; lam / (1 - closeness)) = 0
    assert ref.moves(p, lam)
    D = ref.x_max(p, lam) - x0
    dF = _dforce_dx(p, x0, lam)
    F0 = 2 * closeness * drive  # F(x0) to first order in closeness
    assert D > 0
    assert D == pytest.approx(-2 * F0 / dF, rel=30 * closeness + 1e-6)
    assert ref.t_turn(p, lam) == pytest.approx(math.pi * math.sqrt(p.m_s / -dF), rel=30 * closeness)
    assert ref.dx_max_dlam(p, lam) < 0
    # The flat branch just beyond.
    assert not ref.moves(p, lam / (1 - closeness) ** 2)


def test_stroke_close_to_the_head():
    p = EQ3
    lam = 0.05
    xm = ref.x_max(p, lam)
    assert p.x_s < xm < p.x_m
    assert abs(ref.work(p, xm, lam)) <= _w_tol(p, xm, lam)
    with pytest.raises(ValueError, match="crash"):
        ref.x_max(p, 0.0)


def test_lam_star_impossible_with_heavy_friction():
    with pytest.raises(ValueError, match="f_f"):
        ref.lam_star(EQ3.replace(f_f=1e5))


@pytest.mark.parametrize("func", [
    lambda p: ref.lam_star(p),
    lambda p: ref.x_max(p, 1.0),
    lambda p: ref.dx_max_dlam(p, 1.0),
    lambda p: ref.t_turn(p, 1.0),
    lambda p: ref.work(p, 0.0, 1.0),
    lambda p: ref.work_terms(p, 0.0),
], ids=["lam_star", "x_max", "dx_max_dlam", "t_turn", "work", "work_terms"])
def test_c_e_positive_raises_naming_c_e(func):
    with pytest.raises(ValueError, match=r"c_e = 2\.5"):
        func(EQ3.replace(c_e=2.5))


@settings(max_examples=40, deadline=None)
@given(x_m=st.floats(0.0235, 0.05), n=st.floats(1.1, 1.6), frac=st.floats(0.0, 0.9),
       f_f=st.floats(0.0, 200.0))
def test_lam_star_round_trip(x_m, n, frac, f_f):
    p = EQ3.replace(x_m=x_m, n=n, x0=-EQ3.x_s * frac, f_f=f_f)
    try:
        lam = ref.lam_star(p)
    except ValueError:
        return
    assert ref.moves(p, lam)
    assert abs(ref.x_max(p, lam) - p.x_s) <= 1e-13
