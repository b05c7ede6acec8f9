"""Batched cycles (le.simulate_cycle_many, le.solve_cycle_many) against the cycles and
solves of one point at a time, and against the independent SciPy cycle of test_cycle."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from presets import BDC, EQ3
from test_cycle import ref_cycle

import linear_engine as le
import linear_engine.cycle_batch as cb
from linear_engine.cycle import CycleFailure
from linear_engine.cycle_solvers import DEFAULT_CYCLE_TOL

LOSSY = EQ3.replace(c_e=25.0, f_f=30.0, c_f=5.0)
# (params, lam, x_l): different parameter sets, bore scales and starts in one batch;
# the last three fail alone: a load that overdamps the power stroke, friction that holds
# the piston at x_L, and a start beyond the left head.
POINTS = [(EQ3.replace(c_e=c), 1.0 + 0.02 * i, -0.0205 + 0.0003 * i)
          for i, c in enumerate((10.0, 20.0, 30.0, 40.0))] + [
    (LOSSY, 1.0, -0.0205), (BDC.replace(c_e=15.0), 1.3, -BDC.x_s),
    (EQ3.replace(c_e=1e5), 1.0, -EQ3.x_s),
    (EQ3.replace(f_f=1e4), 1.0, -EQ3.x_s), (EQ3, 1.0, -0.5)]


def _alone(p, lam, x_l, **kw):
    try:
        return le.simulate_cycle(p, lam, x_l, **kw)
    except (CycleFailure, le.ParameterError) as exc:
        return exc


def _assert_same(a, b, x_tol=1e-12):
    if isinstance(b, Exception):
        assert type(a) is type(b) and str(a) == str(b)
        if isinstance(b, CycleFailure):
            assert a.cause == b.cause
        return
    assert abs(a.x_r - b.x_r) <= x_tol and abs(a.x_l_next - b.x_l_next) <= x_tol
    assert a.t_power == pytest.approx(b.t_power, rel=1e-9)
    assert a.t_return == pytest.approx(b.t_return, rel=1e-9)
    assert a.v2_power + a.v2_return == pytest.approx(b.v2_power + b.v2_return, rel=1e-9)
    ok = np.isfinite(b.dx_r)
    assert np.array_equal(ok, np.isfinite(a.dx_r))
    assert a.dx_r[ok] == pytest.approx(b.dx_r[ok], rel=1e-7)
    assert a.dx_l_next[ok] == pytest.approx(b.dx_l_next[ok], rel=1e-7)


@pytest.mark.parametrize("directions", [("lam", "free"), ("x_l",), ()])
def test_simulate_cycle_many_equals_one_at_a_time(directions):
    ps, lams, x_ls = zip(*POINTS)
    many = le.simulate_cycle_many(list(ps), lams, x_ls, directions=directions)
    kinds = [type(r).__name__ for r in many]
    assert kinds == ["CycleRun"] * 6 + ["CycleFailure"] * 2 + ["ParameterError"]
    for (p, lam, x_l), r in zip(POINTS, many):
        _assert_same(r, _alone(p, lam, x_l, directions=directions))
    for (p, lam, x_l), r in zip(POINTS[:6], many):      # and the independent integration
        x_r, x_n, v2, period, _ = ref_cycle(p, lam, x_l)
        assert abs(r.x_r - x_r) <= 1e-11 and abs(r.x_l_next - x_n) <= 1e-11
        assert r.t_power + r.t_return == pytest.approx(period, rel=1e-9)


def test_simulate_cycle_many_time_guesses_and_sizes():
    # 11 copies: stacked as 16 with padding; guesses (any > 0) change the cost only
    p = LOSSY
    lams = list(np.linspace(0.95, 1.05, 11))
    ref = [le.simulate_cycle(p, lam, -0.0205) for lam in lams]
    guesses = [(f * r.t_power, r.t_return / f) for f, r in zip(np.linspace(0.6, 1.8, 11), ref)]
    many = le.simulate_cycle_many(p, lams, [-0.0205] * 11, t_guesses=guesses)
    for a, b in zip(many, ref):
        _assert_same(a, b)


def test_a_failed_stacked_call_serves_each_request_alone(monkeypatch):
    # A stacked CVODES failure, and a non-finite copy, are served again one at a time:
    # exactly what each point gets alone.
    real = cb.cycle_integrators

    class Failing:
        def __init__(self, inner, bad):
            self.inner, self.bad = inner, bad

        def __call__(self, x0, p):
            if self.bad == "raise":
                raise RuntimeError("CVODES: CV_TOO_MUCH_WORK")
            xf, qf = self.inner(x0, p)
            xf[2] = math.nan                        # copy 0's third state
            return xf, qf

    for bad in ("raise", "nan"):
        monkeypatch.setattr(cb, "cycle_integrators", lambda *k, copies, bad=bad: tuple(
            Failing(e, bad) if j < 2 else e for j, e in enumerate(real(*k, copies=copies))))
        ps, lams, x_ls = zip(*POINTS[:5])
        many = le.simulate_cycle_many(list(ps), lams, x_ls)
        for (p, lam, x_l), r in zip(POINTS, many):
            a = le.simulate_cycle(p, lam, x_l)
            if bad == "raise":                      # every request served alone
                assert (r.x_r, r.x_l_next) == (a.x_r, a.x_l_next)
            _assert_same(r, a)


def test_solve_cycle_many_equals_solve_cycle():
    qs = [EQ3.replace(q_in=q, x_m=x) for q in (15.0, 18.0, 21.0) for x in (0.026, 0.03)]
    # failures: lam driven to lam_max, friction that holds the piston at the start, and
    # losses that drive c_e to 0 in the iterations
    qs += [LOSSY, EQ3.replace(lam_max=0.9), EQ3.replace(f_f=1e4), EQ3.replace(f_f=300.0)]
    lam0s = [None] * 6 + [1.1, None, None, None]
    many = le.solve_cycle_many(qs, "c_e", lam0s=lam0s, starts=[None] * 8 + [10.0, None])
    for q, lam0, r in zip(qs, lam0s, many):
        one = le.solve_cycle(q, "c_e", lam0=lam0, start=10.0 if q.f_f == 1e4 else None)
        assert (r.converged, r.cause) == (one.converged, one.cause), (r.message, one.message)
        assert r.info["batched"] and r.method == "newton"
        if one.converged:
            assert r.lam == pytest.approx(one.lam, rel=1e-9)
            assert r.free_value == pytest.approx(one.free_value, rel=1e-7)
            assert max(map(abs, r.residual)) <= r.tol
            assert r.frequency == pytest.approx(one.frequency, rel=1e-9)
            assert r.mu == pytest.approx(one.mu, rel=1e-6)
            assert abs(r.n_sim - one.n_sim) <= 1
        else:                               # the problem has no answer: said alike
            assert r.message.split(":")[0] == one.message.split(":")[0]
    assert [r.cause for r in many[7:]] == ["no_periodic_orbit", "sticks",
                                           "free_key_out_of_bounds"]
    assert sum(r.converged for r in many) == 7
    # and a converged answer against the independent cycle
    x_r, x_n, *_ = ref_cycle(EQ3.replace(q_in=18.0, x_m=0.03, c_e=many[3].free_value),
                             many[3].lam, -EQ3.x_s)
    assert abs(x_r - EQ3.x_s) <= 1e-11 and abs(x_n + EQ3.x_s) <= 1e-11


def test_a_point_the_batch_does_not_converge_is_solved_alone(monkeypatch):
    # (a re-check within the integrator's error of tol can fall either side of it)
    real = cb.run_many

    def spoil_first(steps):
        out = real(steps)
        out[0] = dataclasses.replace(out[0], converged=False, cause="tolerance_not_resolvable")
        return out
    monkeypatch.setattr(cb, "run_many", spoil_first)
    qs = [EQ3.replace(q_in=q) for q in (16.0, 20.0)]
    many = le.solve_cycle_many(qs)
    one = le.solve_cycle(qs[0])
    assert many[0].converged and not many[0].info["batched"] and many[1].info["batched"]
    assert (many[0].lam, many[0].free_value) == (one.lam, one.free_value)


def test_solve_cycle_many_other_free_key_and_targets():
    qs = [EQ3.replace(c_e=c, f_f=10.0) for c in (20.0, 30.0)]
    many = le.solve_cycle_many(qs, "q_in", x_l=-0.0205, x_r=0.0215, tol=1e-12)
    for q, r in zip(qs, many):
        one = le.solve_cycle(q, "q_in", x_l=-0.0205, x_r=0.0215, tol=1e-12)
        assert r.converged and one.converged
        assert r.free_value == pytest.approx(one.free_value, rel=1e-7)
        assert (r.x_l, r.x_r) == pytest.approx((-0.0205, 0.0215), abs=1e-12)


def test_bad_input_names_the_key():
    with pytest.raises(le.ParameterError, match="lam0s"):
        le.solve_cycle_many([EQ3, EQ3], lam0s=[1.0])
    with pytest.raises(le.ParameterError, match="t_guesses"):
        le.solve_cycle_many([EQ3], t_guesses=[(0.01,)])
    with pytest.raises(le.ParameterError, match="max_iter"):
        le.solve_cycle_many([EQ3], max_iter=0)
    with pytest.raises(le.ParameterError, match="lam0s"):
        le.solve_cycle_many(EQ3)
    with pytest.raises(le.ParameterError, match="x_ls"):
        le.simulate_cycle_many(EQ3, [1.0, 1.1], [-0.02])
    for call, key in ((lambda: le.simulate_cycle_many(EQ3, 1.0), "lams"),
                      (lambda: le.solve_cycle_many(EQ3, lam0s=1.0), "lam0s"),
                      (lambda: le.solve_cycle_many(EQ3, lam0s=[1.0], starts=5.0), "starts"),
                      (lambda: le.solve_cycle_many(object()), "ps"),
                      (lambda: le.simulate_many(EQ3, 1.0), "lams"),
                      (lambda: le.solve_many(EQ3, "1.0"), "lam0s")):
        with pytest.raises(le.ParameterError) as e:     # not a TypeError from list()
            call()
        assert e.value.key == key and "sequence" in e.value.rule
    # a point solve_cycle would refuse is that ParameterError, in its slot
    bad = le.solve_cycle_many([EQ3, EQ3], "p_r")
    assert all(isinstance(r, le.ParameterError) and "p_r" in str(r) for r in bad)
    r = le.solve_cycle_many(EQ3, lam0s=[1.0, 9.0])
    assert r[0].converged and isinstance(r[1], le.ParameterError) and "lam0" in str(r[1])


def test_cycle_sweep_is_batched_and_equals_the_per_point_sweep(monkeypatch):
    sizes = []
    real = cb.solve_cycle_many

    def counting(ps, *a, **kw):
        sizes.append(len(ps))
        return real(ps, *a, **kw)
    monkeypatch.setattr(cb, "solve_cycle_many", counting)
    grid = {"q_in": [15.0, 18.0, 21.0, 24.0], "x_m": [0.026, 0.03, 0.034]}
    many = le.sweep(EQ3, grid, problem="cycle", workers=1)
    assert sizes == [4, 4]                # waves x_m = 2nd, 3rd; the first column alone
    one = le.sweep(EQ3, grid, problem="cycle", workers=1, batch=False)
    assert len(sizes) == 2 and many.all_converged and one.all_converged
    for a, b in zip(many, one):
        # Batched and alone are two floating-point computations (stacked and single
        # CVODES calls), and each point starts from its neighbour's answer, so the starts
        # differ in their last digits: what both guarantee is the answer within tol.
        assert a["index"] == b["index"]
        assert a["lam0"] == pytest.approx(b["lam0"], rel=1e-8)    # a neighbour's answer
        q = EQ3.replace(q_in=a["q_in"], x_m=a["x_m"])
        d_lam, d_ce = _resolution(q, a["lam"], a["c_e"], 10 * DEFAULT_CYCLE_TOL)
        assert abs(a["lam"] - b["lam"]) <= d_lam
        assert abs(a["c_e"] - b["c_e"]) <= d_ce
        assert a["n_sim"] <= b["n_sim"] + 1


def _resolution(p, lam, c_e, r):
    """How far ``(lam, c_e)`` may move while the design's residuals stay within ``r`` m:
    ``|J^-1| (r, r)`` with ``J`` the residuals' Jacobian by central differences of
    ``simulate_cycle``."""
    def res(lam, c_e):
        run = le.simulate_cycle(p.replace(c_e=c_e), lam, -p.x_s, directions=())
        return np.array([run.x_r, run.x_l_next])
    h = np.array([1e-6 * lam, 1e-6 * c_e])
    J = np.column_stack([(res(lam + h[0], c_e) - res(lam - h[0], c_e)) / (2 * h[0]),
                         (res(lam, c_e + h[1]) - res(lam, c_e - h[1])) / (2 * h[1])])
    return np.abs(np.linalg.inv(J)) @ np.array([r, r])


def test_random_designs_batched_and_alone_agree():
    # random keys of both presets (friction of both kinds, kickback head and exponent,
    # mass, heat): the same outcome for every point, the same answer where it converges
    rng = np.random.default_rng(11)
    ps = []
    for _ in range(48):
        base = BDC if rng.random() < 0.5 else EQ3
        ps.append(base.replace(c_e=float(rng.uniform(0, 40)), c_f=float(rng.uniform(0, 10)),
                               f_f=float(rng.uniform(0, 60)),
                               x_mr=float(base.x_m * rng.uniform(0.9, 1.4)),
                               n_r=float(rng.uniform(1.1, 1.5)), m_s=float(rng.uniform(0.5, 4)),
                               q_in=float(base.q_in * rng.uniform(0.5, 2.0))))
    many = le.solve_cycle_many(ps, "c_e")
    causes = set()
    for q, r in zip(ps, many):
        one = le.solve_cycle(q, "c_e")
        assert (r.converged, r.cause) == (one.converged, one.cause), (r.message, one.message)
        causes.add(r.cause)
        if r.converged:
            assert r.lam == pytest.approx(one.lam, rel=1e-9)
            assert r.free_value == pytest.approx(one.free_value, rel=1e-6)
    assert causes == {"converged", "free_key_out_of_bounds"}
