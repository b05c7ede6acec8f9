"""The periodic cycle (docs/cycle.md) against an independent SciPy implementation written
here (solve_ivp with events; forces written out; nothing shared with the library), the
exact energy invariant, the march's measured decay and the stroke problem."""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import root

import linear_engine as le
from linear_engine import ParameterError
from linear_engine.cycle import CycleFailure, simulate_cycle
from linear_engine.results import Cause
from presets import EQ3, BDC

TOL = 1e-12

# name -> (params, x_l, x_r): both presets and two non-symmetric cases (targets off
# +-x_s, kickback head and exponent of their own, friction of both kinds).
CASES = {
    "eq3": (EQ3, -EQ3.x_s, EQ3.x_s),
    "bdc": (BDC, -BDC.x_s, BDC.x_s),
    "eq3-asym": (EQ3.replace(f_f=30.0, c_f=5.0), -0.0205, 0.0215),
    "bdc-kick": (BDC.replace(x_mr=0.030, n_r=1.4, p_r_at=-0.02, f_f=15.0, c_f=8.0),
                 -0.0222, 0.0212),
}


# -- the independent implementation ----------------------------------------------------
def _strokes(p, lam, x_l):
    A = math.pi * p.b_l ** 2 / 4
    x_mr = p.x_m if p.x_mr is None else p.x_mr
    n_r = p.n if p.n_r is None else p.n_r
    c = p.c_e + p.c_f

    def gas(x):
        return (A * p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** p.n
                - lam ** 2 * A * p.p_r * ((x_mr - p.p_r_at) / (x_mr - x)) ** n_r)

    def power(t, y):
        heat = p.q_in * (p.n - 1) * (p.x_m + x_l) ** (p.n - 1) / (p.x_m + y[0]) ** p.n
        return [y[1], (gas(y[0]) + heat - p.f_f - c * y[1]) / p.m_s, y[1] ** 2]

    def back(t, y):
        return [y[1], (gas(y[0]) + p.f_f - c * y[1]) / p.m_s, y[1] ** 2]
    return power, back


def _turn(rhs, x0, direction):
    ev = lambda t, y: y[1]
    ev.terminal, ev.direction = True, -direction
    r = solve_ivp(rhs, (0.0, 5.0), [x0, 0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-16,
                  events=ev, dense_output=True)
    assert r.status == 1
    y = r.y_events[0][0]
    return y[0], y[2], r.t_events[0][0], r


def ref_cycle(p, lam, x_l):
    """(x_R, x_L', integral v^2 dt over the cycle, period, peak speeds)."""
    power, back = _strokes(p, lam, x_l)
    x_r, q1, t1, r1 = _turn(power, x_l, 1.0)
    x_n, q2, t2, r2 = _turn(back, x_r, -1.0)
    peaks = [np.max(np.abs(r.sol(np.linspace(0, t, 20001))[1])) for r, t in ((r1, t1), (r2, t2))]
    return x_r, x_n, q1 + q2, t1 + t2, peaks


@functools.lru_cache(maxsize=None)
def ref_design(name, free="c_e"):
    p, x_l, x_r = CASES[name]
    u0 = np.array([1.0, 20.0 if free == "c_e" else getattr(p, free)])

    def res(u):
        q = p.replace(**{free: u[1] * u0[1]})
        a, b, *_ = ref_cycle(q, u[0], x_l)
        return [(a - x_r) / p.x_s, (b - x_l) / p.x_s]
    sol = root(res, np.array([1.2, 1.0]), method="hybr", options={"xtol": 1e-14})
    assert max(abs(np.array(res(sol.x)))) < 1e-12 / p.x_s   # (hybr may say xtol is too small)
    return sol.x[0], sol.x[1] * u0[1]


def check_invariant(p, r):
    """E_e + E_cf + 2 f_f (x_R - x_L) = q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)), with E_e,
    E_cf from an independent quadrature of v^2 along the cycle (never from the balance)."""
    q = p.replace(**{r.free: r.free_value}) if r.free else p
    x_r, x_n, v2, period, peaks = ref_cycle(q, r.lam, r.x_l)
    e_e, e_cf = q.c_e * v2, q.c_f * v2
    rhs = q.q_in * (1 - ((q.x_m + r.x_l) / (q.x_m + x_r)) ** (q.n - 1))
    assert abs(e_e + e_cf + 2 * q.f_f * (x_r - r.x_l) - rhs) <= 1e-9 * rhs
    # and the library's outputs against the same quadrature
    assert r.energy_out == pytest.approx(e_e, rel=1e-9, abs=1e-12)
    assert r.e_viscous == pytest.approx(e_cf, rel=1e-9, abs=1e-12)
    assert r.frequency == pytest.approx(1 / period, rel=1e-9)
    assert r.v_peak_power == pytest.approx(peaks[0], rel=1e-6)
    assert r.v_peak_return == pytest.approx(peaks[1], rel=1e-6)
    assert r.efficiency == pytest.approx(e_e / q.q_in, rel=1e-9)


# -- design: every method, two starts, against the independent check -------------------
STARTS = [dict(), dict(lam0=1.3, start=45.0)]


@pytest.mark.parametrize("start", range(len(STARTS)))
@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("method", ["newton", "ipopt", "shooting",
                                    pytest.param("scipy", marks=pytest.mark.slow)])
def test_design_against_independent_check(name, method, start):
    p, x_l, x_r = CASES[name]
    r = le.solve_cycle(p, x_l=x_l, x_r=x_r, method=method, tol=TOL, **STARTS[start])
    assert r.converged, r.message
    assert r.cause == "converged" and r.problem == "design" and r.free == "c_e"
    lam, c_e = ref_design(name)
    assert abs(r.lam - lam) <= 1e-9 * lam
    assert abs(r.free_value - c_e) <= 1e-9 * c_e
    assert max(map(abs, r.residual)) <= TOL
    assert (r.x_l, r.x_r) == (x_l, pytest.approx(x_r, abs=TOL))
    assert r.n_sim >= r.iterations + 1 and r.time_s > 0 and len(r.history) >= 1
    check_invariant(p, r)


@pytest.mark.parametrize("free, base", [("p_l", BDC.replace(c_e=25.0)),
                                        ("m_s", BDC.replace(c_e=25.0, f_f=10.0)),
                                        ("q_in", EQ3.replace(c_e=20.0, f_f=10.0)),
                                        ("f_f", EQ3.replace(c_e=20.0))])
def test_other_free_keys(free, base):
    r = le.solve_cycle(base, free=free, tol=TOL)
    assert r.converged, r.message
    q = base.replace(**{free: r.free_value})
    x_r, x_n, *_ = ref_cycle(q, r.lam, r.x_l)
    assert abs(x_r - base.x_s) <= 1e-10 and abs(x_n - r.x_l) <= 1e-10
    check_invariant(base, r)


def test_stroke_consistency():
    """The power stroke of a periodic design from -x_s is the stroke problem with its c_e."""
    for p in (EQ3, BDC):
        r = le.solve_cycle(p, tol=TOL)
        s = le.solve(p.replace(c_e=r.free_value, x0=-p.x_s), method="newton", tol=1e-12)
        assert s.converged and abs(s.lam - r.lam) <= 1e-9 * r.lam


# -- the multiplier mu and the operating point -----------------------------------------
def test_mu_against_march_and_central_differences():
    d = le.solve_cycle(BDC, tol=TOL)
    p = BDC.replace(c_e=d.free_value)
    x_star = d.x_l
    nw = le.operating_point(p, d.lam, x_l0=x_star + 1e-3, tol=1e-13)
    assert nw.converged and abs(nw.x_l - x_star) <= 1e-11
    assert nw.mu == pytest.approx(d.mu, rel=1e-8)
    mr = le.operating_point(p, d.lam, x_l0=x_star + 1e-3, method="march", tol=1e-12,
                            progress=False)
    assert mr.converged and mr.iterations == mr.n_sim - 1
    assert abs(mr.x_l - nw.x_l) <= 1e-12 / (1 - nw.mu) * 2
    dev = np.array([h.x_l for h in mr.history]) - nw.x_l
    ratio = dev[1:] / dev[:-1]
    use = (np.abs(dev[:-1]) < 1e-6) & (np.abs(dev[1:]) > 1e-9)
    assert use.sum() >= 5
    assert np.all(np.abs(ratio[use] - nw.mu) <= 1e-3 * nw.mu)
    h = 1e-6
    fd = (ref_cycle(p, d.lam, x_star + h)[1] - ref_cycle(p, d.lam, x_star - h)[1]) / (2 * h)
    assert fd == pytest.approx(nw.mu, rel=1e-6)
    check_invariant(p, nw)
    assert nw.stable and nw.problem == "operating_point" and nw.free is None


@pytest.mark.parametrize("method", ["newton", "ipopt", "shooting",
                                    pytest.param("scipy", marks=pytest.mark.slow)])
def test_operating_point_methods_agree(method):
    d = le.solve_cycle(EQ3.replace(f_f=20.0), tol=TOL)
    p = EQ3.replace(f_f=20.0, c_e=d.free_value)
    a = le.operating_point(p, d.lam, x_l0=d.x_l - 5e-4, tol=1e-12, method=method)
    assert a.converged, a.message
    assert abs(a.x_l - d.x_l) <= 1e-11 and a.mu == pytest.approx(d.mu, rel=1e-8)
    check_invariant(p, a)


def test_sensitivities_against_central_differences():
    p, x_l, _ = CASES["bdc-kick"]
    p = p.replace(c_e=15.0)
    r = simulate_cycle(p, 1.4, x_l)
    h = 1e-6
    for j, bump in enumerate([lambda d: (p, 1.4 + d, x_l),
                              lambda d: (p.replace(c_e=15.0 + 15 * d), 1.4, x_l),
                              lambda d: (p, 1.4, x_l + 0.03 * d)]):
        up, dn = ref_cycle(*bump(h)), ref_cycle(*bump(-h))
        sc = (1.0, 15.0, 0.03)[j]
        assert r.dx_r[j] == pytest.approx((up[0] - dn[0]) / (2 * h * sc), rel=1e-5)
        assert r.dx_l_next[j] == pytest.approx((up[1] - dn[1]) / (2 * h * sc), rel=1e-5)


# -- failures and bad input -------------------------------------------------------------
def test_no_periodic_orbit_losses_exceed_heat():
    r = le.solve_cycle(EQ3.replace(f_f=400.0), tol=1e-10)
    assert not r.converged and r.cause in (Cause.FREE_KEY_OUT_OF_BOUNDS.value, Cause.STICKS.value)
    assert r.cause in r.message


@pytest.mark.parametrize("method", ["newton", "ipopt", "shooting",
                                    pytest.param("scipy", marks=pytest.mark.slow)])
def test_no_periodic_orbit_lam_bound(method):
    # the orbit exists at lam = 0.98, outside [lam_min, lam_max]: never reported as converged
    r = le.solve_cycle(EQ3.replace(lam_max=0.9), tol=1e-10, method=method)
    assert not r.converged and r.cause == Cause.NO_PERIODIC_ORBIT.value
    assert "lam" in r.message


def test_overdamped_is_reported_fast():
    r = le.solve_cycle(EQ3, start=1e5)
    assert not r.converged and r.cause == Cause.OVERDAMPED.value and r.time_s < 5


def test_sticks_is_its_own_failure():
    # friction that holds the piston at x_R: the gas force there is below f_f
    p = EQ3.replace(f_f=1000.0)
    with pytest.raises(CycleFailure) as info:
        simulate_cycle(p, 1.0)
    assert info.value.cause == Cause.STICKS
    power, _ = _strokes(p, 1.0, -p.x_s)           # independently: the power stroke's end
    x_r = _turn(power, -p.x_s, 1.0)[0]
    gas = power(0, [x_r, 0.0])[1] * p.m_s + p.f_f - p.q_in * (p.n - 1) * (p.x_m - p.x_s) ** (
        p.n - 1) / (p.x_m + x_r) ** p.n
    assert abs(gas) <= p.f_f
    r = le.operating_point(p, 1.0)
    assert not r.converged and r.cause == Cause.STICKS.value and "sticks" in r.message


BAD = [
    (dict(free="bore"), "free", "unknown key"),
    (dict(free="lam"), "free", "always an unknown"),
    (dict(free=("c_e", "c_e")), "free", "one key"),
    (dict(free="x_s"), "free", "one of"),
    (dict(free="p_r"), "free", "lam^2 p_r"),
    (dict(free="m_s"), "free", "no losses"),
    (dict(free="q_in"), "free", "forces q_in = 0"),
    (dict(start=-1.0), "start", "> 0"),
    (dict(start=0.0), "start", "> 0"),
    (dict(lam0=0.0), "lam0", "> 0"),
    (dict(x_l=0.01, x_r=0.0), "x_l", "< x_r"),
    (dict(x_l=0.01, x_r=0.01), "x_l", "< x_r"),
    (dict(x_l=-0.03), "x_l", "between the heads"),
    (dict(x_r=0.0276), "x_r", "between the heads"),
    (dict(x_r=float("nan")), "x_r", "finite"),
    (dict(method="march"), "method", "one of"),
    (dict(tol=0.0), "tol", "> 0"),
]


@pytest.mark.parametrize("kw, key, words", BAD)
def test_bad_input(kw, key, words):
    with pytest.raises(ParameterError) as info:
        le.solve_cycle(EQ3, **kw)
    assert info.value.key == key and words in info.value.rule


def test_bad_input_operating_point():
    with pytest.raises(ParameterError) as info:
        le.operating_point(EQ3, 0.0)
    assert info.value.key == "lam"
    with pytest.raises(ParameterError) as info:
        le.operating_point(EQ3, 1.0, x_l0=-0.03)
    assert info.value.key == "x_l0"
    with pytest.raises(ParameterError) as info:
        le.operating_point(EQ3, 1.0, method="march", max_iter=3)
    assert info.value.key == "max_iter"


def test_result_to_dict_is_strict_json():
    import json
    r = le.solve_cycle(EQ3)
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    for k in ("lam", "free_value", "frequency", "power", "efficiency", "mu", "stable",
              "t_power", "t_return", "p_peak_l", "p_peak_r", "compression_ratio_l",
              "compression_ratio_r", "v_peak", "friction_losses", "history", "cause"):
        assert k in d


def test_fewer_sensitivity_directions_same_numbers():
    p = BDC.replace(c_e=20.0, c_f=3.0)
    full = simulate_cycle(p, 1.4)
    for dirs in (("x_l",), ("lam", "free"), ()):
        r = simulate_cycle(p, 1.4, directions=dirs)
        # the error control sees other states: equal to the integrator's accuracy
        assert abs(r.x_r - full.x_r) <= 1e-12 and abs(r.x_l_next - full.x_l_next) <= 1e-12
        for j, d in enumerate(("lam", "free", "x_l")):
            if d in dirs:
                assert r.dx_l_next[j] == pytest.approx(full.dx_l_next[j], rel=1e-8)
            else:
                assert math.isnan(r.dx_l_next[j])


def test_operating_points_several_fixed_points():
    """Newton from -x_s runs to the left head (the map expands there: mu > 1, and the
    drift keeps its sign down to the head); the dispatcher then starts it again where the
    engine started at -x_s settles, and it finds the stable point the march reaches from
    -x_s, as Newton from -0.018 m does directly."""
    p = EQ3.replace(f_f=50.0, c_e=60.0)
    assert le.simulate_cycle(p, 1.1, -p.x_s).mu > 1
    again = le.operating_point(p, 1.1, tol=1e-13)
    assert again.converged and again.info["restart"]["cycles"] >= 1
    assert "from x_l0 = -0.0225 m newton failed (stroke_into_head)" in again.message
    n = le.operating_point(p, 1.1, x_l0=-0.018, tol=1e-13)
    m = le.operating_point(p, 1.1, method="march", tol=1e-13, progress=False)
    assert n.converged and m.converged and n.stable and "restart" not in n.info
    assert abs(n.x_l - m.x_l) <= 4e-13 / (1 - n.mu)
    assert abs(again.x_l - m.x_l) <= 4e-13 / (1 - n.mu)
    x_r, x_n, *_ = ref_cycle(p, 1.1, n.x_l)
    assert abs(x_n - n.x_l) <= 1e-11 and abs(x_r - n.x_r) <= 1e-11
    check_invariant(p, n)


def test_random_cycles_against_independent_integration():
    rng = np.random.default_rng(7)
    for _ in range(6):
        p = BDC.replace(c_e=float(rng.uniform(0, 40)), c_f=float(rng.uniform(0, 10)),
                        f_f=float(rng.uniform(0, 40)), x_mr=float(rng.uniform(0.0235, 0.04)),
                        n_r=float(rng.uniform(1.1, 1.5)), m_s=float(rng.uniform(1, 4)))
        lam, x_l = float(rng.uniform(1.1, 1.6)), float(rng.uniform(-0.0235, -0.02))
        try:
            r = simulate_cycle(p, lam, x_l)
        except CycleFailure:
            continue
        x_r, x_n, v2, period, _ = ref_cycle(p, lam, x_l)
        assert abs(r.x_r - x_r) <= 1e-11 and abs(r.x_l_next - x_n) <= 1e-11
        assert r.v2_power + r.v2_return == pytest.approx(v2, rel=1e-9)
        assert r.t_power + r.t_return == pytest.approx(period, rel=1e-9)


@pytest.mark.parametrize("factor", [0.5, 0.97, 0.99, 1.0, 1.1, 2.0])
def test_any_stroke_time_guess_gives_the_same_cycle(factor):
    # A guess short of the stroke times ends the first chunk before the turn: Newton
    # then starts from that chunk's end (or a further chunk follows); long, the turn
    # lies inside the grid. Every guess gives the cycle of the independent integration.
    p = EQ3.replace(c_e=25.0, f_f=30.0, c_f=5.0)
    ref = simulate_cycle(p, 1.0, -0.0205, directions=("lam", "free"))
    r = simulate_cycle(p, 1.0, -0.0205, directions=("lam", "free"),
                       t_guess=(factor * ref.t_power, factor * ref.t_return))
    x_r, x_n, q, period, _ = ref_cycle(p, 1.0, -0.0205)
    assert abs(r.x_r - x_r) <= 1e-11 and abs(r.x_l_next - x_n) <= 1e-11
    assert r.t_power + r.t_return == pytest.approx(period, rel=1e-9)
    assert r.dx_r[:2] == pytest.approx(ref.dx_r[:2], rel=1e-7)


def test_a_residual_just_within_tol_takes_one_more_step():
    # From a start whose residual is half of tol, Newton takes the step its Jacobian gives
    # (no cycle simulated for it) instead of stopping there: the re-check then finds the
    # residual far below tol, not just under it (where another integration can put it over).
    tol = 1e-10
    ref = le.solve_cycle(EQ3, tol=1e-12)
    run = simulate_cycle(EQ3.replace(c_e=ref.free_value), ref.lam, ref.x_l,
                         directions=("lam", "free"))
    lam0 = ref.lam + 0.5 * tol / abs(run.dx_r[0])          # |x_R - x_s| about tol / 2
    r = le.solve_cycle(EQ3, lam0=lam0, start=ref.free_value, tol=tol)
    assert r.converged and r.iterations == 1 and r.info["last_step_unevaluated"]
    assert max(map(abs, r.residual)) < 0.05 * tol
    assert abs(r.lam - ref.lam) < 0.1 * abs(lam0 - ref.lam)
    # the operating point alike, from x_L with a drift of about tol / 2
    op = le.operating_point(BDC.replace(c_e=19.0743442136), 1.415153287319, tol=1e-12)
    x0 = op.x_l + 0.5 * tol / abs(op.mu - 1)
    o = le.operating_point(BDC.replace(c_e=19.0743442136), 1.415153287319, x_l0=x0, tol=tol)
    assert o.converged and o.iterations == 1 and o.info["last_step_unevaluated"]
    assert abs(o.x_l - op.x_l) < 0.1 * abs(x0 - op.x_l)
