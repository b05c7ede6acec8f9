"""The cycle's collocation method (cycle_solvers/collocation.py) against newton and the
independent SciPy cycle of test_cycle, the exact energy invariant on its own collocated
orbit, the honesty of its refined-mesh error estimate and its mesh cap."""
from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import linear_engine as le
from linear_engine import ParameterError
from linear_engine.cycle import simulate_cycle
from test_cycle import CASES, STARTS, check_invariant, ref_cycle

TOL = 1e-10     # m: the collocation meets it within its default mesh cap


@functools.lru_cache(maxsize=None)
def newton(name):
    p, x_l, x_r = CASES[name]
    r = le.solve_cycle(p, x_l=x_l, x_r=x_r, tol=1e-12)
    assert r.converged, r.message
    return r


def colloc(name, start=0, **kw):
    p, x_l, x_r = CASES[name]
    return le.solve_cycle(p, x_l=x_l, x_r=x_r, method="collocation", **{"tol": TOL, **kw},
                          **STARTS[start])


@pytest.mark.parametrize("start", range(len(STARTS)))
@pytest.mark.parametrize("name", list(CASES))
def test_agrees_with_newton(name, start):
    r, n = colloc(name, start), newton(name)
    assert r.converged, r.message
    assert r.cause == "converged" and r.method == "collocation" and r.free == "c_e"
    assert abs(r.lam - n.lam) <= 1e-6 * n.lam
    assert abs(r.free_value - n.free_value) <= 1e-6 * n.free_value
    # the dispatcher's re-check (a simulated cycle) and the method's own estimate
    assert max(map(abs, r.residual)) <= TOL
    assert r.info["discretization_error"] <= TOL
    assert r.info["meshes"][-1] <= r.info["max_mesh"]
    assert r.n_sim >= 3 and r.iterations >= 1 and len(r.history) >= 2
    # and against the SciPy cycle that shares no code with the library
    check_invariant(CASES[name][0], r)


@pytest.mark.parametrize("name", ["eq3-asym", "bdc-kick"])
def test_invariant_on_collocated_orbit(name):
    """E_e + E_cf + 2 f_f (x_R - x_L) = q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)) on the
    collocation's own orbit, integral v^2 dt by a cubic spline through its points."""
    p, x_l, x_r = CASES[name]
    r = colloc(name)
    q = p.replace(c_e=r.free_value)
    o = r.info["orbit"]
    t, x, v = (np.asarray(o[k]) for k in ("t", "x", "v"))
    split = int(np.argmin(np.abs(t - r.info["T_1"])))
    assert x[0] == x_l and x[-1] == x_l and x[split] == pytest.approx(x_r, abs=1e-15)
    assert v[0] == v[split] == v[-1] == 0.0
    assert np.all(v[:split + 1] >= -1e-12) and np.all(v[split:] <= 1e-12)
    v2 = sum(CubicSpline(t[s], v[s] ** 2).integrate(t[s][0], t[s][-1])
             for s in (slice(0, split + 1), slice(split, None)))
    lhs = (q.c_e + q.c_f) * v2 + 2 * q.f_f * (x_r - x_l)
    rhs = q.q_in * (1 - ((q.x_m + x_l) / (q.x_m + x_r)) ** (q.n - 1))
    assert abs(lhs - rhs) <= 1e-8 * rhs
    # the durations are the simulated strokes' (SciPy events at the answer)
    *_, period, _ = ref_cycle(q, r.lam, x_l)
    assert r.info["T_1"] + r.info["T_2"] == pytest.approx(period, rel=1e-8)


def test_error_estimate_is_honest():
    """The estimate (m) bounds the actual error of the answer (its residual, and against
    newton through the Jacobian), and is the size of the coarse mesh's actual error."""
    name = "eq3-asym"
    p, x_l, x_r = CASES[name]
    n = newton(name)
    jr = simulate_cycle(p.replace(c_e=n.free_value), n.lam, x_l, directions=("lam", "free"))
    J = np.array([jr.dx_r[:2], jr.dx_l_next[:2]])
    err = lambda r: float(np.max(np.abs(J @ [r.lam - n.lam, r.free_value - n.free_value])))
    r = colloc(name, tol=1e-8)                 # stops early: 10 -> 20 intervals
    est = r.info["discretization_error"]
    assert r.converged and r.info["meshes"] == [10, 20]
    assert err(r) <= est and max(map(abs, r.residual)) <= est
    assert abs(r.lam - n.lam) <= r.info["lam_change"]
    assert abs(r.free_value - n.free_value) <= r.info["key_change"]
    # the coarse answer alone (no room to refine): its actual error is what was estimated
    c = colloc(name, tol=1e-8, n_mesh=10, max_mesh=10)
    assert not c.converged and c.cause == "discretization_error"
    assert 0.5 <= est / err(c) <= 2.0


def test_cap_reports_discretization_error():
    r = colloc("eq3", max_mesh=20)
    assert not r.converged and r.cause == "discretization_error"
    assert "error estimate" in r.message and "max_mesh = 20" in r.message
    assert "80 intervals per phase" in r.message          # measured: 80 meets 1e-10
    assert r.info["discretization_error"] > TOL
    # the mesh it named is enough
    assert colloc("eq3", max_mesh=80).converged


def test_limited_memory_hessian_agrees():
    r, n = colloc("bdc-kick", hessian="limited-memory"), newton("bdc-kick")
    assert r.converged, r.message
    assert abs(r.lam - n.lam) <= 1e-6 * n.lam
    assert abs(r.free_value - n.free_value) <= 1e-6 * n.free_value


def test_failures_say_so():
    bdc = CASES["bdc"][0]
    r = le.solve_cycle(bdc.replace(lam_max=1.3), method="collocation", tol=TOL, lam0=1.2)
    assert not r.converged and r.cause == "no_periodic_orbit" and "lam_max" in r.message
    r = le.solve_cycle(bdc, method="collocation", tol=TOL, max_iter=1)
    assert not r.converged and r.cause == "max_iterations" and "IPOPT" in r.message
    with pytest.raises(ParameterError):             # design only
        le.operating_point(bdc, 1.4, method="collocation")


@pytest.mark.parametrize("opt", [dict(degree=0), dict(degree=10), dict(n_mesh=1),
                                 dict(max_mesh=5), dict(hessian="bfgs"), dict(foo=1),
                                 dict(max_iter=0)])
def test_bad_options(opt):
    with pytest.raises(ParameterError):
        colloc("bdc", **opt)
