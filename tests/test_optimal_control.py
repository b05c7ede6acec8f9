"""Optimal control of the generator force: beats the passive design by more than its
error estimate; re-simulated with SciPy (an integrator and model written here,
independent of the collocation) it holds the stroke targets; a finer mesh stays within
the estimate; the energy per cycle is the heat's work (the exact invariant)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import linear_engine as le

P = le.EngineParams.from_preset("paper-eq3")


@pytest.fixture(scope="module")
def opt():
    return le.optimal_load(P, u_max=2000.0)


def _resimulate(p, r):
    """Both strokes with the optimal force held constant on each collocation interval
    (``t_grid``: their starts), DOP853 interval by interval; the model written out here."""
    A = math.pi * p.b_l ** 2 / 4
    x_mr, n_r = p.x_m, p.n

    def gas(x, lam):
        pc = p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** p.n
        pr = p.p_r * ((x_mr - p.p_r_at) / (x_mr - x)) ** n_r
        return A * pc - lam ** 2 * A * pr

    def heat(x):
        return p.q_in * (p.n - 1) * (p.x_m + r.x_l) ** (p.n - 1) / (p.x_m + x) ** p.n

    n = r.n_intervals
    y = np.array([r.x_l, 0.0])
    ends, energy = [], 0.0
    edges = np.append(r.t_grid, r.t_power + r.t_return)
    for k in (0, 1):
        for i in range(n):
            u = r.u_grid[k * n + i]
            width = edges[k * n + i + 1] - edges[k * n + i]
            rhs = (lambda u, k: lambda t, z: [z[1], (gas(z[0], r.lam) + (heat(z[0]) if k == 0
                                                    else 0.0) - u) / p.m_s])(u, k)
            s = solve_ivp(rhs, (0.0, width), y, method="DOP853", rtol=1e-12, atol=1e-14,
                          dense_output=True)
            tt = np.linspace(0, width, 41)
            vv = s.sol(tt)[1]
            energy += u * np.sum(0.5 * (vv[1:] + vv[:-1]) * np.diff(tt))
            y = s.y[:, -1]
        ends.append(y.copy())
    return ends, energy


def test_beats_the_passive_design_by_more_than_its_error(opt):
    assert opt.converged, opt.message
    c = le.solve_cycle(P)
    assert opt.passive_power == pytest.approx(c.power, rel=1e-12)
    assert opt.power - c.power > 10 * opt.error_estimate
    assert opt.gain == pytest.approx(opt.power / c.power - 1, rel=1e-12)
    # the force only takes energy and respects its bound
    n = opt.n_intervals
    assert np.all(opt.u_grid[:n] >= -1e-9) and np.all(opt.u_grid[n:] <= 1e-9)
    assert np.max(np.abs(opt.u_grid)) <= 2000.0 * (1 + 1e-9)


def test_resimulated_by_scipy_holds_the_stroke(opt):
    (x1, v1), (x2, v2) = _resimulate(P, opt)[0]
    tol = 1e-4 * P.x_s
    assert abs(x1 - opt.x_r) <= tol and abs(x2 - opt.x_l) <= tol
    assert abs(v1) * opt.t_power <= tol and abs(v2) * opt.t_return <= tol


def test_energy_is_the_heats_work(opt):
    """With f_f = c_f = 0 the energy per cycle is q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)),
    whatever the load: the optimum can only shorten the period."""
    w = P.q_in * (1 - ((P.x_m + opt.x_l) / (P.x_m + opt.x_r)) ** (P.n - 1))
    # the collocation's energy is off the exact one by less than its stated power error
    assert abs(opt.energy_out - w) * opt.frequency <= opt.error_estimate
    assert opt.energy_out == pytest.approx(w, rel=1e-5)
    _, e = _resimulate(P, opt)
    assert e == pytest.approx(w, rel=1e-3)
    c = le.solve_cycle(P)
    assert 1 / opt.frequency < c.t_power + c.t_return


@pytest.mark.slow
def test_finer_mesh_within_the_estimate(opt):
    fine = le.optimal_load(P, u_max=2000.0, n_intervals=2 * opt.n_intervals)
    assert fine.converged
    assert abs(fine.power - opt.power) <= opt.error_estimate


@pytest.mark.slow
def test_gain_grows_with_u_max_and_stays_bounded():
    rs = le.load_gain_curve(P, [300.0, 1000.0, 4000.0], n_intervals=20)
    gains = [r.gain for r in rs]
    assert all(r.converged for r in rs)
    assert gains[0] < gains[1] < gains[2] < 0.5


def test_a_u_max_below_the_cycles_energy_is_reported_without_iterating():
    # No viscous friction: every cycle between the targets hands the generator the
    # passive design's energy, and |u| <= u_max takes at most 2 u_max (x_r - x_l).
    c = le.solve_cycle(P, free="c_e")
    u_least = c.energy_out / (4 * P.x_s)
    r = le.optimal_load(P, u_max=0.95 * u_least, passive=c)
    assert not r.converged and r.cause == "no_periodic_orbit" and r.iterations == 0
    assert f"u_max >= {u_least:.6g} N" in r.message and "raise u_max" in r.message
    # Just above the bound a cycle exists, and it gives more than the passive power.
    r = le.optimal_load(P, u_max=1.1 * u_least, passive=c, n_intervals=20)
    assert r.converged and r.power > c.power


def test_bad_input():
    for bad in (0.0, -5.0, math.nan, True):
        with pytest.raises(le.ParameterError, match="u_max"):
            le.optimal_load(P, u_max=bad)
    with pytest.raises(le.ParameterError, match="n_intervals"):
        le.optimal_load(P, u_max=100.0, n_intervals=7)


def test_cli(tmp_path, capsys):
    import json

    from linear_engine.cli import main
    assert main(["optimal-load", "--u-max", "2000", "--n-intervals", "16", "--gains", "1000",
                 "--json", "--plot", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["converged"] and doc["gain"] > 0 and doc["gains"][0]["u_max"] == 1000
    assert doc["gains"][0]["gain"] < doc["gain"]
    assert (tmp_path / "optimal_load.png").exists()
    for bad in (["--u-max", "0"], ["--u-max", "-3"], ["--u-max", "x"],
                ["--u-max", "100", "--n-intervals", "6"]):
        assert main(["optimal-load"] + bad) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error" in err
