"""The keys c_f, x_mr and n_r (docs/cycle.md, "Keys"): rules, defaults, and the stroke
problem with them against the closed form and an independent SciPy integration."""
from __future__ import annotations

import math

import pytest
from scipy.integrate import solve_ivp

import linear_engine as le
from linear_engine import EngineParams, ParameterError, reference
from presets import EQ3, BDC



def test_defaults_follow_x_m_and_n():
    assert (EQ3.c_f, EQ3.x_mr, EQ3.n_r) == (0.0, None, None)
    r = EQ3.resolved()
    assert (r["x_mr"], r["n_r"]) == (EQ3.x_m, EQ3.n)
    q = EQ3.replace(x_m=0.031, n=1.4)
    assert (q.resolved()["x_mr"], q.resolved()["n_r"]) == (0.031, 1.4)
    assert "x_mr" not in EQ3.to_dict() and "n_r" not in EQ3.to_dict()
    s = EQ3.replace(x_mr=0.03, n_r=1.2)
    assert s.replace(x_m=0.031).resolved()["x_mr"] == 0.03      # set: independent
    assert EngineParams(**s.to_dict()) == s


@pytest.mark.parametrize("key, value, words", [
    ("c_f", -1.0, "must be >= 0"),
    ("x_mr", 0.0225, "must be > x_s"),
    ("x_mr", 0.01, "must be > x_s"),
    ("n_r", 1.0, "must be > 1"),
    ("n_r", float("nan"), "finite"),
    ("x_mr", "a", "must be a number"),
])
def test_rules(key, value, words):
    with pytest.raises(ParameterError) as info:
        EQ3.replace(**{key: value})
    assert info.value.key == key and words in info.value.rule


def test_p_r_at_must_lie_below_x_mr():
    with pytest.raises(ParameterError) as info:
        EQ3.replace(x_mr=0.025, p_r_at=0.026)
    assert info.value.key == "p_r_at" and "p_r_at < x_mr" in info.value.rule
    assert EQ3.replace(x_mr=0.04, p_r_at=0.03).p_r_at == 0.03   # beyond x_m is fine then


def test_toml_sets_them(tmp_path):
    f = tmp_path / "k.toml"
    f.write_text("x_mr = 0.03\nn_r = 1.4\nc_f = 2.5\n")
    assert EngineParams.from_toml(f) == EQ3.replace(x_mr=0.03, n_r=1.4, c_f=2.5)


def test_explicit_defaults_give_identical_numbers():
    a = le.simulate(BDC, 1.3)
    b = le.simulate(BDC.replace(x_mr=BDC.x_m, n_r=BDC.n), 1.3)
    assert (a.x_max, a.t_turn, a.dx_max_dlam) == (b.x_max, b.t_turn, b.dx_max_dlam)


KICK = [EQ3.replace(x_mr=0.031, n_r=1.4), BDC.replace(x_mr=0.026, n_r=1.25, p_r_at=-0.02),
        EQ3.replace(x_mr=0.024, f_f=50.0)]


@pytest.mark.parametrize("p", KICK)
def test_closed_form_with_x_mr_n_r(p):
    lam = reference.lam_star(p)
    s = le.simulate(p, lam)
    assert abs(s.x_max - p.x_s) <= 1e-12
    assert s.dx_max_dlam == pytest.approx(reference.dx_max_dlam(p, lam), rel=1e-8)
    assert s.t_turn == pytest.approx(reference.t_turn(p, lam), rel=1e-9)
    r = le.solve(p, method="newton", tol=1e-11)
    assert r.converged and abs(r.lam - lam) <= 1e-9 * lam


def _scipy_stroke(p, lam):
    """Independent stroke: every force written out here, turning point by an event."""
    A = math.pi * p.b_l ** 2 / 4
    x_mr = p.x_m if p.x_mr is None else p.x_mr
    n_r = p.n if p.n_r is None else p.n_r

    def f(t, y):
        x, v = y[0], y[1]
        F = (A * p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** p.n
             - lam ** 2 * A * p.p_r * ((x_mr - p.p_r_at) / (x_mr - x)) ** n_r
             + p.q_in * (p.n - 1) * (p.x_m - p.x_s) ** (p.n - 1) / (p.x_m + x) ** p.n
             - p.f_f - (p.c_e + p.c_f) * v)
        return [v, F / p.m_s, p.c_e * v * v]
    ev = lambda t, y: y[1]
    ev.terminal, ev.direction = True, -1
    r = solve_ivp(f, (0, 1.0), [p.x0, 0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-15,
                  events=ev, first_step=1e-7)
    return r.y_events[0][0][0], r.y_events[0][0][2]


@pytest.mark.parametrize("p", [EQ3.replace(c_f=40.0), BDC.replace(c_f=25.0, c_e=30.0, x_mr=0.03)])
def test_viscous_friction_against_scipy(p):
    lam = 1.1
    s = le.simulate(p, lam)
    x_ref, e_ref = _scipy_stroke(p, lam)
    assert abs(s.x_max - x_ref) <= 1e-10
    assert s.energy_out == pytest.approx(e_ref, rel=1e-8, abs=1e-12)   # c_e only
    h = 1e-5
    fd = (_scipy_stroke(p, lam + h)[0] - _scipy_stroke(p, lam - h)[0]) / (2 * h)
    assert s.dx_max_dlam == pytest.approx(fd, rel=1e-6)


def test_closed_form_refuses_viscous_friction():
    with pytest.raises(ParameterError) as info:
        reference.lam_star(EQ3.replace(c_f=1.0))
    assert info.value.key == "c_f"
