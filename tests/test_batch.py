"""simulate_many and solve_many: the same answers as simulate and solve, per point,
against the closed form and SciPy; failures stay with their point."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import linear_engine as le
from linear_engine import reference
from linear_engine.batch import MAX_COPIES

EQ3 = le.EngineParams.from_preset("paper-eq3")
BDC = le.EngineParams.from_preset("paper-bdc")
NONSYM = EQ3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0)
LOAD = EQ3.replace(c_e=40.0)
#: simulate_many and simulate integrate with different steps (the stacked
#: system takes the steps its hardest copy needs): they agree to their errors.
AGREE = 3e-13


def _assert_same(many, one):
    assert many.moves == one.moves
    assert abs(many.x_max - one.x_max) <= AGREE
    assert many.t_turn == pytest.approx(one.t_turn, rel=1e-10)
    assert many.dx_max_dlam == pytest.approx(one.dx_max_dlam, rel=1e-8)
    # energy_out = W(x_max): |dW/dx| = |F(x_max)| (~5 kN here) times the x_max difference
    assert many.energy_out == pytest.approx(one.energy_out, rel=1e-8, abs=1e-12)


def test_whole_bound_range_against_closed_form_and_simulate():
    lams = np.geomspace(EQ3.lam_min, EQ3.lam_max, 40)      # stiff wall to short strokes
    many = le.simulate_many(EQ3, lams)
    assert len(many) == len(lams)
    for lam, s in zip(lams, many):
        assert isinstance(s, le.SimResult) and s.lam == lam
        if not reference.moves(EQ3, lam):
            assert not s.moves and s.x_max == EQ3.x0
            continue
        assert abs(s.x_max - reference.x_max(EQ3, lam)) <= 1e-10, lam
        d = reference.dx_max_dlam(EQ3, lam)
        assert abs(s.dx_max_dlam - d) <= 1e-7 * abs(d), lam
        assert s.t_turn == pytest.approx(reference.t_turn(EQ3, lam), rel=1e-8)
        _assert_same(s, le.simulate(EQ3, lam))


def test_known_roots_to_1e12():
    ps = [EQ3, BDC, EQ3.replace(x0=0.0), NONSYM]
    for p, s in zip(ps, le.simulate_many(ps, [reference.lam_star(p) for p in ps])):
        assert abs(s.x_max - p.x_s) <= 1e-12


def test_one_parameter_set_per_point_with_and_without_load():
    # c_e = 0 and c_e > 0 have different state vectors: two stacked calls, one answer list.
    ps = [EQ3, LOAD, BDC, LOAD.replace(f_f=50.0, m_s=3.0), NONSYM] * 3
    lams = np.linspace(0.9, 1.3, len(ps))
    for p, lam, s in zip(ps, lams, le.simulate_many(ps, lams)):
        _assert_same(s, le.simulate(p, lam))


def test_more_points_than_one_stacked_system():
    lams = np.linspace(0.95, 1.15, MAX_COPIES + 9)
    many = le.simulate_many(LOAD, lams)
    for lam, s in zip(lams, many):
        _assert_same(s, le.simulate(LOAD, lam))


def test_trajectory_energy_and_derivative_with_load_against_scipy():
    p = LOAD.replace(f_f=30.0)
    lams = [0.8, 0.95, 1.1]
    for lam, s in zip(lams, le.simulate_many(p, lams)):
        def rhs(t, z):
            return [z[1], reference.force(p, z[0], lam, v=z[1]) / p.m_s]
        event = lambda t, z: z[1]                       # noqa: E731
        event.terminal, event.direction = True, -1
        sol = solve_ivp(rhs, (0, 1.0), [p.x0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14,
                        events=event, dense_output=True)
        t_end = sol.t_events[0][0]
        assert s.x_max == pytest.approx(sol.y_events[0][0][0], abs=1e-10)
        assert s.t_turn == pytest.approx(t_end, rel=1e-8)
        # The load's energy by Simpson's rule on a dense trajectory (not the energy balance).
        t = np.linspace(0.0, t_end, 4001)
        power = p.c_e * sol.sol(t)[1] ** 2
        h = t[1] - t[0]
        e_ref = h / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
        assert s.energy_out == pytest.approx(e_ref, rel=1e-8)
        assert np.max(np.abs(sol.sol(s.t)[0] - s.x)) < 1e-10
    hstep = 1e-5
    fd = [(a.x_max - b.x_max) / (2 * hstep) for a, b in
          zip(le.simulate_many(p, [lam + hstep for lam in lams]),
              le.simulate_many(p, [lam - hstep for lam in lams]))]
    for s, d in zip(le.simulate_many(p, lams), fd):
        assert s.dx_max_dlam == pytest.approx(d, rel=1e-6)


def test_t_guesses_do_not_change_the_answers():
    lams = [1.0, 1.3, 2.0]
    base = le.simulate_many(EQ3, lams)
    for scale in (1e-4, 0.5, 0.99, 1.0, 1.01, 3.0):
        guessed = le.simulate_many(EQ3, lams, t_guesses=[scale * s.t_turn for s in base])
        for a, b in zip(guessed, base):
            assert abs(a.x_max - b.x_max) <= AGREE
    again = le.simulate_many(EQ3, lams, t_guesses=[None, math.nan, -1.0])
    for a, b in zip(again, base):
        assert abs(a.x_max - b.x_max) <= AGREE


def test_failures_stay_with_their_point():
    flat = EQ3.replace(x0=0.0)
    creep = EQ3.replace(c_e=1e4)                    # overdamps: no turning point
    near_head = EQ3.replace(x0=-EQ3.x_m * (1 - 1e-9))
    ps = [EQ3, flat, EQ3, creep, near_head, LOAD]
    lams = [1.04, 3.5, 0.01, 1.0, 1.0, 1.0]
    out = le.simulate_many(ps, lams)
    for i in (0, 5):
        _assert_same(out[i], le.simulate(ps[i], lams[i]))
    assert isinstance(out[1], le.SimResult) and not out[1].moves and out[1].x_max == flat.x0
    for i in (2, 3):                                # what simulate raises, as an object
        assert isinstance(out[i], le.IntegrationError)
        with pytest.raises(le.IntegrationError) as e:
            le.simulate(ps[i], lams[i])
        assert str(out[i]) == str(e.value) and out[i].x_limit == e.value.x_limit
    assert out[2].reaches_head
    assert isinstance(out[4], le.ParameterError) and out[4].key == "x0"


def test_failed_stacked_call_is_redone_point_by_point():
    tiny = le.SimOptions(max_num_steps=3)
    out = le.simulate_many(EQ3, [1.0, 1.2], options=tiny)
    for lam, r in zip([1.0, 1.2], out):
        assert isinstance(r, le.IntegrationError) and r.lam == lam
        assert "CV_TOO_MUCH_WORK" in str(r) and "max_num_steps = 3" in str(r)


def test_bad_input_names_the_point():
    with pytest.raises(le.ParameterError) as e:
        le.simulate_many(EQ3, [1.0, 0.0])
    assert e.value.key == "lams[1]"
    with pytest.raises(le.ParameterError) as e:
        le.simulate_many([EQ3, EQ3], [1.0])
    assert e.value.key == "p"
    with pytest.raises(le.ParameterError) as e:
        le.simulate_many(EQ3, [1.0], t_guesses=[1.0, 2.0])
    assert e.value.key == "t_guesses"
    with pytest.raises(le.ParameterError) as e:
        le.solve_many(EQ3, [1.0], tol=-1.0)
    assert e.value.key == "tol"
    assert le.simulate_many(EQ3, []) == [] and le.solve_many(EQ3, []) == []


# -- solve_many ---------------------------------------------------------------------------------
def test_solve_many_against_closed_form_from_both_starts():
    ps = [EQ3, BDC, NONSYM, EQ3.replace(x0=0.0), EQ3.replace(f_f=100.0)] * 2
    lam0s = [1.0] * 5 + [2.0] * 5
    n_folded = 0
    for p, lam0, r in zip(ps, lam0s, le.solve_many(ps, lam0s, tol=1e-12)):
        assert isinstance(r, le.SolveResult) and r.converged and r.method == "newton"
        assert abs(r.lam - reference.lam_star(p)) <= 1e-10
        assert abs(reference.x_max(p, r.lam) - p.x_s) <= 1e-12 + 1e-13
        assert r.lam0 == lam0 and r.history[0].lam == lam0 and r.history[-1].lam == r.lam
        assert r.iterations == len(r.history) - 1
        # the decisive stroke at 10x tighter integrator tolerances, as solve's schedule runs
        # it: the last Newton stroke (folded, n_check 0) or a re-check after it
        assert r.info["n_check"] in (0, 1) and r.info["decisive_rtol"] == 1e-13
        assert abs(r.x_max - p.x_s) + (r.info["integrator_error_estimate"] or 0.0) <= 1e-12
        assert r.cause is le.Cause.CONVERGED
        assert r.info["batched"]
        assert r.n_sim == len(r.history) + r.info["n_check"] - (not reference.moves(p, lam0))
        n_folded += r.info["n_check"] == 0
    assert n_folded >= 5                        # the fold saves a stroke on most


def test_solve_many_with_load_matches_solve():
    ps = [LOAD.replace(q_in=q) for q in np.linspace(10, 30, 12)]
    many = le.solve_many(ps, [1.0] * len(ps))
    for p, r in zip(ps, many):
        one = le.solve(p, "newton", lam0=1.0)
        assert r.converged and one.converged
        assert abs(r.residual) <= 1e-12
        # both within tol of x_s: lam within 2 tol / |dx_max/dlam|
        slope = abs(le.simulate(p, r.lam).dx_max_dlam)
        assert abs(r.lam - one.lam) <= 2e-12 / slope + 1e-14
        assert r.energy_out == pytest.approx(one.energy_out, rel=1e-9)
        assert r.t_turn == pytest.approx(one.t_turn, rel=1e-9)


def test_solve_many_falls_back_to_solve_where_the_batch_cannot_finish():
    outside = EQ3.replace(lam_max=0.9)            # the root 1.04 lies above lam_max
    flat = EQ3.replace(x0=0.0)                      # lam0 = 3.5 on the flat branch
    ps = [EQ3, outside, flat, EQ3]
    lam0s = [1.0, 0.8, 3.5, 5.0]                    # 5.0 > lam_max: refused like solve
    out = le.solve_many(ps, lam0s)
    assert out[0].converged and out[0].info["batched"]
    ref = le.solve(outside, "newton", lam0=0.8)
    assert not out[1].converged and out[1].message == ref.message
    assert out[1].info["batched"] is False
    assert out[2].converged and abs(out[2].lam - reference.lam_star(flat)) <= 1e-10
    assert isinstance(out[3], le.ParameterError) and out[3].key == "lam0"


def test_solve_many_max_iter_one_is_solves_answer():
    r = le.solve_many(EQ3, [2.0], max_iter=1)[0]
    ref = le.solve(EQ3, "newton", lam0=2.0, max_iter=1)
    assert not r.converged and r.message == ref.message
