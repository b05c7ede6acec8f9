"""simulate() against the closed-form reference and SciPy."""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import linear_engine as le
from linear_engine import reference
from linear_engine.stroke import IntegrationError, SimOptions, simulate
from linear_engine.xmax import XmaxEvaluator, xmax_function
from presets import EQ3, BDC

CASES = {
    "paper-eq3": EQ3,
    "paper-bdc": BDC,
    "x0=0": EQ3.replace(x0=0.0),
    "f_f=100": EQ3.replace(f_f=100.0),
    "n=1.2,b_l=0.08": EQ3.replace(n=1.2, b_l=0.08),
    "n=1.4,m_s=0.5": EQ3.replace(n=1.4, m_s=0.5),
    "x_s!=-x0": EQ3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0),
}
LAMS = [0.5, 0.8, 1.0, 1.3, 1.7, 2.2, 3.0]


@pytest.mark.parametrize("name", CASES)
def test_x_max_and_derivative_match_closed_form(name):
    p = CASES[name]
    for lam in LAMS:
        if not reference.moves(p, lam):
            continue
        r = simulate(p, lam)
        assert abs(r.x_max - reference.x_max(p, lam)) <= 1e-10, (name, lam)
        ref_d = reference.dx_max_dlam(p, lam)
        assert abs(r.dx_max_dlam - ref_d) <= 1e-7 * abs(ref_d), (name, lam)
        assert r.t_turn == pytest.approx(reference.t_turn(p, lam), rel=1e-8)


def test_turning_point_to_1e12_at_known_roots():
    for p in (EQ3, BDC, EQ3.replace(x0=0.0)):
        r = simulate(p, reference.lam_star(p))
        assert abs(r.x_max - p.x_s) <= 1e-12


def test_whole_bound_range_including_stiff_wall():
    """lam near lam_min drives the piston against the kickback head."""
    for lam in np.geomspace(EQ3.lam_min, EQ3.lam_max, 15):
        r = simulate(EQ3, lam)
        assert r.x_max < EQ3.x_m
        assert abs(r.x_max - reference.x_max(EQ3, lam)) <= 1e-10, lam


def test_trajectory_is_a_first_stroke():
    r = simulate(EQ3, 1.2)
    assert r.t[0] == 0 and r.x[0] == EQ3.x0 and r.t[-1] == r.t_turn
    assert np.all(np.diff(r.t) > 0) and np.all(np.diff(r.x) > 0)
    assert np.all(r.v[1:-1] > 0) and r.v[-1] == 0
    assert len(r.t) >= 30
    # the returned trajectory lies on SciPy's
    sol = solve_ivp(_rhs(EQ3, 1.2), (0, r.t_turn), [EQ3.x0, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    assert np.max(np.abs(sol.sol(r.t)[0] - r.x)) < 1e-10


def test_t_guess_does_not_change_the_answer():
    base = simulate(EQ3, 1.3)
    for guess in (1e-6, 1e-3, base.t_turn, 0.1, 10.0):
        r = simulate(EQ3, 1.3, t_guess=guess)
        assert abs(r.x_max - base.x_max) <= 1e-12, guess


def _rhs(p, lam):
    def f(t, z):
        return [z[1], reference.force(p, z[0], lam, v=z[1]) / p.m_s]
    return f


def test_energy_out_against_quadrature_of_scipy_trajectory():
    p = EQ3.replace(c_e=40.0)
    r = simulate(p, 0.9)
    event = lambda t, z: z[1]
    event.terminal, event.direction = True, -1
    sol = solve_ivp(_rhs(p, 0.9), (0, 1.0), [p.x0, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-14, events=event, dense_output=True)
    t_end = sol.t_events[0][0]
    e_ref, _ = quad(lambda t: p.c_e * sol.sol(t)[1] ** 2, 0, t_end, epsabs=1e-13, limit=200)
    assert r.energy_out == pytest.approx(e_ref, rel=1e-8)
    assert r.x_max == pytest.approx(sol.y_events[0][0][0], abs=1e-10)
    assert r.t_turn == pytest.approx(t_end, rel=1e-8)
    assert r.power == pytest.approx(e_ref / t_end, rel=1e-8)
    assert simulate(EQ3, 0.9).energy_out == 0.0


def test_derivative_with_load_against_finite_difference():
    p = EQ3.replace(c_e=40.0, f_f=50.0)
    h = 1e-5
    fd = (simulate(p, 1.1 + h).x_max - simulate(p, 1.1 - h).x_max) / (2 * h)
    assert simulate(p, 1.1).dx_max_dlam == pytest.approx(fd, rel=1e-6)


def test_flat_branch_returns_x0_with_flag():
    p = EQ3.replace(x0=0.0)
    lam = 3.5
    assert not reference.moves(p, lam)
    r = simulate(p, lam)
    assert not r.moves and r.x_max == p.x0 and r.dx_max_dlam == 0 and r.t_turn == 0


def test_integrator_failure_names_lam_and_reason():
    with pytest.raises(IntegrationError) as e:
        simulate(EQ3, 1.0, options=SimOptions(max_num_steps=3))
    assert e.value.lam == 1.0 and "CV_TOO_MUCH_WORK" in str(e.value)
    assert "lam = 1.0" in str(e.value)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "1"])
def test_bad_lam_is_a_parameter_error(bad):
    with pytest.raises(le.ParameterError) as e:
        simulate(EQ3, bad)
    assert e.value.key == "lam"


def test_xmax_function_embeds_in_casadi_graph():
    f = xmax_function(BDC)
    lam = ca.MX.sym("lam")
    g = ca.Function("g", [lam], [f(lam), ca.jacobian(f(lam) ** 2, lam)])
    val, jac = g(1.3)
    ref = reference.x_max(BDC, 1.3)
    assert float(val) == pytest.approx(ref, abs=1e-10)
    assert float(jac) == pytest.approx(2 * ref * reference.dx_max_dlam(BDC, 1.3), rel=1e-7)
    # value and derivative at one lam cost one stroke
    assert f.ev.n_sim == 1


def test_evaluator_counts_and_caches():
    ev = XmaxEvaluator(EQ3)
    ev(1.0), ev(1.0), ev(1.1)
    assert ev.n_sim == 2


@pytest.mark.parametrize("c_e", [0.05, 0.5, 40.0, 400.0])
def test_energy_out_from_the_balance_against_simpson_on_a_dense_trajectory(c_e):
    # energy_out comes from the energy balance at the turn, W(x_max) = E_load;
    # here it is checked against Simpson's rule on c_e v^2 of SciPy's own
    # trajectory. The balance's error is |F(x_max)| (~5 kN) times the error
    # of x_max: ~1e-10 J, whatever the load.
    p = EQ3.replace(c_e=c_e, f_f=20.0)
    lam = 1.0
    s = simulate(p, lam)
    event = lambda t, z: z[1]
    event.terminal, event.direction = True, -1
    sol = solve_ivp(_rhs(p, lam), (0, 1.0), [p.x0, 0.0], method="DOP853", rtol=1e-13,
                    atol=1e-15, events=event, dense_output=True)
    t = np.linspace(0.0, sol.t_events[0][0], 8001)
    power = p.c_e * sol.sol(t)[1] ** 2
    h = t[1] - t[0]
    e_ref = h / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
    assert abs(s.energy_out - e_ref) <= 1e-8 * e_ref + 1e-9
    assert abs(s.x_max - sol.y_events[0][0][0]) <= 1e-10
