"""A real linear generator: electrical load ``c_e v`` and friction ``f_f``.

Every method except ``analytic`` (which needs ``c_e = 0`` and says so) is
checked against a SciPy reference written here, independent of
``linear_engine.solvers.scipy_baseline``: DOP853 at rtol 1e-12 with a
terminal ``v = 0`` event for ``x_max``, brentq for ``lam*``, and the
electrical energy ``int c_e v^2 dt`` by adaptive quadrature (``scipy.integrate.quad``)
of DOP853's dense output of that trajectory.
"""
from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

import linear_engine as le
from linear_engine.results import Cause
from linear_engine import cli
from linear_engine.comparison import compare
from presets import EQ3, BDC

METHODS = [m for m in le.METHODS if m != "analytic"]

CASES = {
    "c_e=10": EQ3.replace(c_e=10.0),
    "c_e=40": EQ3.replace(c_e=40.0),
    "c_e=100": EQ3.replace(c_e=100.0),
    "c_e=10,f_f=100": EQ3.replace(c_e=10.0, f_f=100.0),
    "c_e=40,f_f=100": EQ3.replace(c_e=40.0, f_f=100.0),
    "c_e=100,f_f=100": EQ3.replace(c_e=100.0, f_f=100.0),
    "bdc,c_e=40,f_f=50": BDC.replace(c_e=40.0, f_f=50.0),     # off the symmetric preset
}
# Collocation's default mesh (40 Radau intervals) leaves |x_max - x_s| ~ 1.1e-12 m at
# c_e = 100 (its lam is still within 1e-10): it gets a tenfold looser tol here.
TOL = {"collocation": 1e-11}


# -- the reference ----------------------------------------------------------------------
def _rhs(p: le.EngineParams, lam: float):
    A, n, xm = math.pi * p.b_l ** 2 / 4, p.n, p.x_m

    def f(t, z):
        x, v = z
        force = (A * p.p_l * ((xm + p.p_l_at) / (xm + x)) ** n
                 - lam ** 2 * A * p.p_r * ((xm - p.p_r_at) / (xm - x)) ** n
                 + p.q_in * (n - 1) * (xm - p.x_s) ** (n - 1) / (xm + x) ** n
                 - p.f_f - p.c_e * v)
        return [v, force / p.m_s]
    return f


@functools.lru_cache(maxsize=None)
def ref_stroke(p: le.EngineParams, lam: float):
    """(x_max, t_turn, dense solution) of one stroke by DOP853 with a v = 0 event."""
    def turn(t, z):
        return z[1]
    turn.terminal, turn.direction = True, -1
    sol = solve_ivp(_rhs(p, lam), (0.0, 1.0), [p.x0, 0.0], method="DOP853", rtol=1e-12,
                    atol=[1e-15, 1e-13], events=turn, dense_output=True)
    assert sol.status == 1 and sol.t_events[0].size == 1, sol.message
    return float(sol.y_events[0][0][0]), float(sol.t_events[0][0]), sol


@functools.lru_cache(maxsize=None)
def ref_lam(p: le.EngineParams) -> float:
    return brentq(lambda lam: ref_stroke(p, lam)[0] - p.x_s, 0.5, 1.6, xtol=1e-15,
                  rtol=4 * np.finfo(float).eps)


@functools.lru_cache(maxsize=None)
def ref_energy(p: le.EngineParams, lam: float) -> float:
    """int_0^t_turn c_e v(t)^2 dt over the reference trajectory, by adaptive quadrature."""
    _, t_turn, sol = ref_stroke(p, lam)
    e, err = quad(lambda t: p.c_e * sol.sol(t)[1] ** 2, 0.0, t_turn, epsabs=0.0,
                  epsrel=1e-13, limit=500)
    assert err <= 1e-11 * e
    return e


def test_reference_is_sound():
    # With c_e = 0 the reference meets the closed form, and the load lowers lam*.
    assert ref_lam(EQ3) == pytest.approx(le.reference.lam_star(EQ3), abs=1e-10)
    lams = [ref_lam(CASES[k]) for k in ("c_e=10", "c_e=40", "c_e=100")]
    assert ref_lam(EQ3) > lams[0] > lams[1] > lams[2]
    # Energy balance at the turn (v = 0): the electrical energy is the work of every other
    # force, which does not depend on v: the closed form of W with c_e = 0 (friction included).
    for key in ("c_e=40,f_f=100", "bdc,c_e=40,f_f=50"):
        p = CASES[key]
        lam = ref_lam(p)
        x_max, _, _ = ref_stroke(p, lam)
        assert x_max == pytest.approx(p.x_s, abs=1e-13)
        w = le.reference.work(p.replace(c_e=0.0), x_max, lam)
        assert ref_energy(p, lam) == pytest.approx(w, rel=1e-9)


# -- every method ------------------------------------------------------------------------
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("method", METHODS)
def test_lam_and_energy_against_scipy(method, case):
    p = CASES[case]
    lam_ref = ref_lam(p)
    r = le.solve(p, method, lam0=1.0, tol=TOL.get(method, le.solvers.DEFAULT_TOL))
    assert r.converged, r.message
    assert abs(r.lam - lam_ref) <= 1e-9, (r.lam, lam_ref)
    _, t_ref, _ = ref_stroke(p, lam_ref)
    e_ref = ref_energy(p, lam_ref)
    assert e_ref > 0
    # The result's stroke is at r.lam (within 1e-9 of lam_ref): energy and time to ~1e-8.
    assert r.energy_out == pytest.approx(e_ref, rel=1e-8)
    assert r.t_turn == pytest.approx(t_ref, rel=1e-8)
    assert r.power == r.energy_out / r.t_turn
    assert r.power == pytest.approx(e_ref / t_ref, rel=1e-8)
    assert r.frequency == 1.0 / (2.0 * r.t_turn)
    d = r.to_dict()
    assert (d["energy_out"], d["power"], d["t_turn"], d["frequency"]) == \
        (r.energy_out, r.power, r.t_turn, r.frequency)


@pytest.mark.parametrize("case", ["c_e=40", "c_e=100,f_f=100", "bdc,c_e=40,f_f=50"])
def test_simulate_energy_is_the_quadrature(case):
    # Same lam for both: CVODES's quadrature state against quad() of DOP853's dense output.
    p = CASES[case]
    lam = ref_lam(p)
    s = le.simulate(p, lam)
    x_ref, t_ref, _ = ref_stroke(p, lam)
    assert s.x_max == pytest.approx(x_ref, abs=1e-12)
    assert s.t_turn == pytest.approx(t_ref, rel=1e-10)
    assert s.energy_out == pytest.approx(ref_energy(p, lam), rel=1e-9)


def test_friction_alone_has_no_energy_out():
    p = EQ3.replace(f_f=100.0)
    r = le.solve(p, "newton")
    assert r.converged and r.energy_out == 0.0 and r.power == 0.0
    assert r.lam == pytest.approx(0.98573580422, abs=1e-10)          # docs/reference.md
    assert r.lam == pytest.approx(ref_lam(p), abs=1e-9)


# -- analytic does not apply with a load -------------------------------------------------------
def test_analytic_with_load_is_not_applicable():
    # A result like every other failure (it used to raise ParameterError).
    r = le.solve(CASES["c_e=40"], "analytic")
    assert not r.converged and r.cause is Cause.NOT_APPLICABLE and math.isnan(r.lam)
    assert "c_e = 0" in r.message and "another method" in r.message
    # compare needs no special case: analytic is in its table, not applicable.
    c = compare(CASES["c_e=40"], methods=("newton", "analytic"))
    assert [r.cause for r in c.results] == [Cause.CONVERGED, Cause.NOT_APPLICABLE]
    assert c.all_converged        # every method that applies converged
    # Friction alone is fine for the closed form.
    r = le.solve(EQ3.replace(f_f=100.0), "analytic")
    assert r.converged and r.lam == pytest.approx(0.98573580422, abs=1e-10)


def test_cli_analytic_with_load_exits_1_with_its_cause(capsys):
    code = cli.main(["solve", "--method", "analytic", "--set", "c_e=40", "--json"])
    out, err = capsys.readouterr()
    assert code == 1 and err == ""
    doc = json.loads(out)
    assert doc["cause"] == "not_applicable" and doc["converged"] is False
    assert "c_e = 40.0" in doc["message"] and "c_e = 0" in doc["message"]


# -- the command line reports the generator's output ---------------------------------------------
@pytest.mark.parametrize("c_e", [0.0, 40.0])
def test_cli_solve_prints_output_lines(capsys, c_e):
    code = cli.main(["solve", "--set", f"c_e={c_e}"])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    lines = dict(line.split(" : ", 1) for line in out.splitlines())
    lines = {k.strip(): v for k, v in lines.items()}
    r = le.solve(EQ3.replace(c_e=c_e), "newton")
    for name in ("t_turn", "frequency", "energy_out", "power"):
        assert name in lines, out
    assert lines["t_turn"].startswith(f"{r.t_turn * 1e3:.6g} ms")
    assert lines["frequency"].startswith(f"{r.frequency:.6g} Hz")
    assert lines["energy_out"].startswith(f"{r.energy_out:.6g} J")
    assert lines["power"].startswith(f"{r.power:.6g} W")
    code = cli.main(["solve", "--set", f"c_e={c_e}", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0
    assert doc["energy_out"] == r.energy_out and doc["t_turn"] == r.t_turn
    assert doc["power"] == r.power and doc["frequency"] == r.frequency


# -- issue 11, item 1: a close iterate is not a failure ------------------------------------------
#: A sweep point (paper-eq3 with a load) where Newton and the heuristic stopped just
#: under tol and the confirmation stroke at 10x tighter tolerances then failed.
SWEEP_POINT = EQ3.replace(c_e=40.0, q_in=26.842105263157894, x_m=0.027555555555555555)


@pytest.mark.parametrize("method", ["newton", "heuristic"])
def test_sweep_point_that_failed_its_confirmation_converges(method):
    r = le.solve(SWEEP_POINT, method, lam0=1.0129249945906817)
    assert r.converged and r.cause is Cause.CONVERGED, r.message
    # Right by the independent reference: DOP853 with a v = 0 event.
    assert abs(ref_stroke(SWEEP_POINT, r.lam)[0] - SWEEP_POINT.x_s) <= 1e-11
    assert r.n_sim == sum(r.info["strokes_per_level"]) and r.info["n_check"] == 0


def test_sweep_point_cli_exit_0(capsys):
    argv = ["solve", "--set", "c_e=40", "--set", "q_in=26.842105263157894",
            "--set", "x_m=0.027555555555555555", "--lam0", "1.0129249945906817", "--json"]
    assert cli.main(argv) == 0
    assert json.loads(capsys.readouterr().out)["cause"] == "converged"
