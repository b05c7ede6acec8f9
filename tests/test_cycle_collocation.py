"""The cycle's direct collocation (``solve_cycle(method="collocation")``).

Against newton (itself checked against an independent SciPy cycle in
tests/test_cycle.py and tests/test_compare_cycle.py) on both presets and two
non-symmetric cases from two starts; the answer periodic when integrated
here with SciPy; the energy invariant; the refined-mesh error estimate
against the true error of the coarse mesh; failures.
"""
from __future__ import annotations

import math

import pytest
from test_compare_cycle import check_against_scipy

import linear_engine as le
from linear_engine.cycle_comparison import invariant_error
from linear_engine.cycle_solvers import collocation, estimate_start
from linear_engine.cycle_solvers.base import CycleProblem
from linear_engine.stroke import SimOptions

BDC = le.EngineParams.from_preset("paper-bdc")
EQ3 = le.EngineParams.from_preset("paper-eq3")
CASES = {
    "paper-bdc": (BDC, {}),
    "paper-eq3": (EQ3, {}),
    "x_L != -x_R, f_f, c_f": (EQ3.replace(f_f=20.0, c_f=2.0), {"x_l": -0.02, "x_r": 0.021}),
    "x_L != -x_s, c_f": (BDC.replace(c_f=1.0), {"x_l": -0.021}),
}
REL = 1e-6


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("starts", [{}, {"lam0": 1.2, "start": 30.0}], ids=["estimate", "far"])
def test_agrees_with_newton(name, starts):
    p, targets = CASES[name]
    ref = le.solve_cycle(p, **targets)
    r = le.solve_cycle(p, method="collocation", **targets, **starts)
    assert ref.converged and r.converged, r.message
    assert abs(r.lam / ref.lam - 1) <= REL and abs(r.free_value / ref.free_value - 1) <= REL
    assert abs(invariant_error(p, r)) <= 1e-9
    assert r.info["scheme"] == "radau" and r.info["T_1"] == pytest.approx(r.t_power, rel=1e-6)
    assert r.info["T_2"] == pytest.approx(r.t_return, rel=1e-6)
    est = r.info["discretization_error"]
    assert 0 <= est <= REL
    # the coarse mesh's error (against newton) is what the estimate says, within a factor
    coarse = abs(r.info["lam_coarse"] / ref.lam - 1)
    assert coarse <= 10 * est + 1e-11


def test_answer_is_periodic_by_scipy():
    p, targets = CASES["x_L != -x_R, f_f, c_f"]
    r = le.solve_cycle(p, method="collocation", **targets)
    check_against_scipy(p, r, targets["x_l"], targets["x_r"])


def test_error_estimate_tracks_the_coarse_error():
    # On a coarse mesh the error is measurable: the estimate |coarse - refined| follows it,
    # and it falls as the mesh is refined.
    p = EQ3
    ref = le.solve_cycle(p)
    lam0, k0 = estimate_start(p, "c_e", -p.x_s, p.x_s, None)
    errs, ests = [], []
    for n in (5, 10):
        prob = CycleProblem(p, "c_e", -p.x_s, p.x_s, 1e-12, SimOptions())
        out = collocation.design(prob, lam0, k0, n_mesh=n)
        assert out.failure is None
        coarse = abs(out.info["value_coarse"] / ref.free_value - 1)
        errs.append(coarse)
        ests.append(out.info["discretization_error"])
        assert 0.3 * coarse <= ests[-1] <= 3 * coarse + 1e-10, (n, coarse, ests[-1])
    assert errs[1] < errs[0] / 10 and ests[1] < ests[0] / 10


def test_other_free_key():
    p = BDC.replace(c_e=19.0, f_f=10.0)
    ref = le.solve_cycle(p, free="q_in")
    r = le.solve_cycle(p, free="q_in", method="collocation")
    assert r.converged and abs(r.free_value / ref.free_value - 1) <= REL


def test_no_periodic_orbit_in_the_bounds():
    r = le.solve_cycle(BDC.replace(lam_max=1.2), method="collocation")
    assert not r.converged and r.cause != "converged"
    assert "not converged" in r.message and not math.isnan(r.lam)


def test_is_a_registered_method_everywhere():
    assert "collocation" in le.CYCLE_METHODS and "collocation" not in le.OPERATING_METHODS
    with pytest.raises(le.ParameterError, match="method"):
        le.operating_point(BDC, 1.4, method="collocation")
