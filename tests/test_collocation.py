"""Direct collocation (method "collocation") against the closed-form lam*.

Discretizations are judged on non-symmetric cases: with x0 = -x_s and
f_f = c_e = 0 the force is odd in x at lam*, and any time-symmetric scheme
(Gauss-Legendre) is then exact at every mesh (docs/numerics.md). Radau,
the default, is not time-symmetric, so paper-bdc and paper-eq3 test it too.
"""
import math

import numpy as np
import pytest

import linear_engine as le
from linear_engine.results import Cause
from linear_engine import reference
from linear_engine.results import Cause
from linear_engine.solvers.collocation import Options

EQ3 = le.EngineParams.from_preset("paper-eq3")
BDC = le.EngineParams.from_preset("paper-bdc")
ASYM = EQ3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0)
X0_0 = EQ3.replace(x0=0.0)
CASES = {
    "paper-bdc": (BDC, 1.0),
    "paper-bdc lam0=2": (BDC, 2.0),
    "x0=0": (X0_0, 1.0),
    "x0=0 lam0=2 (flat at lam0)": (X0_0, 2.0),
    "x_s!=-x0": (ASYM, 1.0),
    "paper-eq3 lam0=1": (EQ3, 1.0),
    "paper-eq3 lam0=2": (EQ3, 2.0),
}


def _lam(p, **options):
    """lam on one mesh, uniform unless asked (orders and symmetry are uniform-mesh facts)."""
    options.setdefault("mesh", "uniform")
    return le.solve(p, "collocation", 1.0, tol=1.0, estimate_error=False, **options).lam


@pytest.mark.parametrize("name", CASES)
def test_default_mesh_finds_lam_star(name):
    p, lam0 = CASES[name]
    r = le.solve(p, "collocation", lam0, tol=1e-6)
    assert r.converged, r.message
    assert abs(r.lam - reference.lam_star(p)) <= 1e-7
    assert abs(r.residual) <= 1e-6
    info = r.info
    assert info["ipopt_status"] == "Solve_Succeeded"
    assert r.iterations == info["ipopt_iter_count"] > 0
    assert (info["n_mesh"], info["degree"]) == (Options().n_mesh, Options().degree)
    assert abs(info["lam_refined"] - reference.lam_star(p)) <= 1e-7
    assert info["discretization_error"] == pytest.approx(abs(r.lam - info["lam_refined"]))
    # History: lam0 with its simulated x_max first, the answer with x(T) = x_s last.
    assert r.history[0].lam == lam0
    assert r.history[0].x_max == pytest.approx(le.simulate(p, lam0).x_max, abs=1e-12)
    assert r.history[-1].lam == r.lam and r.history[-1].x_max == pytest.approx(p.x_s)
    assert len(r.history) >= r.iterations


def test_flat_start_uses_free_flight_guess():
    assert not reference.moves(X0_0, 2.0)
    r = le.solve(X0_0, "collocation", 2.0, tol=1e-6)
    assert r.converged and "sine" in r.info["guess"]
    assert r.history[0].x_max == X0_0.x0


@pytest.mark.parametrize("p", [ASYM, X0_0, BDC], ids=["x_s!=-x0", "x0=0", "paper-bdc"])
def test_observed_order_of_default_scheme(p):
    """Radau IIA, degree 4: order 2*4 - 1 = 7 in 1/n_mesh (measured 7.0-7.4)."""
    meshes = (5, 10, 20)
    lam_star = reference.lam_star(p)
    errs = [abs(_lam(p, n_mesh=n) - lam_star) for n in meshes]
    assert errs[0] > errs[1] > errs[2] > 1e-11       # above round-off: the fit means something
    order = -np.polyfit(np.log(meshes), np.log(errs), 1)[0]
    assert 6.3 < order < 8.0, (errs, order)


@pytest.mark.slow
@pytest.mark.parametrize("scheme, degree, meshes, expected", [
    ("radau", 2, (8, 16, 32), 3),
    ("radau", 3, (5, 10, 20), 5),
    ("legendre", 2, (8, 16, 32), 4),
    ("legendre", 3, (5, 10, 20), 6),
])
def test_observed_order_other_schemes(scheme, degree, meshes, expected):
    lam_star = reference.lam_star(ASYM)
    errs = [abs(_lam(ASYM, n_mesh=n, degree=degree, scheme=scheme) - lam_star) for n in meshes]
    order = -np.polyfit(np.log(meshes), np.log(errs), 1)[0]
    assert abs(order - expected) < 0.8, (errs, order)


def test_legendre_symmetry_accident_and_radau_without_it():
    """x0 = -x_s, f_f = 0: Legendre exact on a coarse mesh, Radau not; off symmetry neither."""
    coarse = {"n_mesh": 4, "degree": 2}
    for p in (EQ3, BDC):
        assert abs(_lam(p, scheme="legendre", **coarse) - reference.lam_star(p)) <= 1e-12
        assert abs(_lam(p, scheme="radau", **coarse) - reference.lam_star(p)) > 1e-4
    assert abs(_lam(ASYM, scheme="legendre", **coarse) - reference.lam_star(ASYM)) > 1e-5


@pytest.mark.parametrize("p", [ASYM, X0_0, BDC], ids=["x_s!=-x0", "x0=0", "paper-bdc"])
@pytest.mark.parametrize("n_mesh", [5, 10, 20])
def test_discretization_error_estimate_within_factor_10(p, n_mesh):
    r = le.solve(p, "collocation", 1.0, tol=1.0, n_mesh=n_mesh)
    true = abs(r.lam - reference.lam_star(p))
    est = r.info["discretization_error"]
    assert true > 1e-11
    assert true / 10 <= est <= 10 * true, (true, est)


def test_coarse_mesh_is_refined_until_tol_is_met():
    r = le.solve(X0_0, "collocation", 1.0, tol=1e-6, n_mesh=3, degree=2)
    assert r.converged, r.message
    assert r.info["meshes"][:2] == [3, 6] and r.info["n_mesh"] > 3
    assert r.info["x_max_error_estimate"] <= 0.5e-6


@pytest.mark.parametrize("p", [ASYM, X0_0], ids=["x_s!=-x0", "x0=0"])
def test_past_max_mesh_the_cause_is_discretization_with_the_mesh_needed(p):
    r = le.solve(p, "collocation", 1.0, n_mesh=5, max_mesh=10, mesh="uniform")
    assert not r.converged
    assert r.cause is Cause.DISCRETIZATION
    need = r.info["n_mesh_needed"]
    assert need > 10 and f"n_mesh = {need}" in r.message and "raise max_mesh" in r.message
    assert r.info["x_max_error_estimate"] > 0.5 * r.tol
    # The order-7 extrapolation is right: that mesh meets tol (by the closed form).
    lam_star = reference.lam_star(p)
    err = abs(_lam(p, n_mesh=need) - lam_star) * abs(reference.dx_max_dlam(p, lam_star))
    assert err <= 2 * r.tol, err


# Issue 11 item 3: at the default tol (1e-12 m) the single 40-interval mesh
# failed on most non-symmetric random sets (estimates 1e-8 and 2e-6 m here:
# a stroke whose turn, or start, lies near a head).
RANDOM = {
    "turn near the head": EQ3.replace(
        b_l=0.016740, p_l=842225.48752, p_r=8679646.09464, q_in=0.0, x_s=0.13736,
        n=1.62319, x_m=0.13951, m_s=0.07097, x0=-0.07039, p_l_at=-0.09549,
        p_r_at=-0.06385, lam_min=0.01725, lam_max=0.08171),
    "friction": EQ3.replace(
        b_l=0.01118, p_l=1740069.30862, p_r=3099985.03446, q_in=0.06156, x_s=0.03946,
        n=1.08943, x_m=0.04012, m_s=4.23588, x0=-0.00498, p_l_at=0.02523, p_r_at=0.03563,
        f_f=101.8377, lam_min=0.24084, lam_max=2.84933),
}


@pytest.mark.parametrize("name", RANDOM)
def test_default_tol_met_by_refinement(name):
    p = RANDOM[name]
    lam_star = reference.lam_star(p)
    r = le.solve(p, "collocation", lam_star * 0.9)
    assert r.converged, r.message
    assert abs(reference.x_max(p, r.lam) - p.x_s) <= r.tol
    assert r.info["x_max_error_estimate"] <= 0.5 * r.tol


def test_no_refinement_when_not_asked():
    r = le.solve(ASYM, "collocation", 1.0, tol=1e-6, estimate_error=False)
    assert r.converged
    assert math.isnan(r.info["discretization_error"]) and math.isnan(r.info["lam_refined"])


def test_generator_load_matches_newton():
    """c_e > 0 (force depends on v = x_m vs / T): no closed form, compare with Newton."""
    p = EQ3.replace(c_e=20.0, x0=-0.01)
    r = le.solve(p, "collocation", 1.0, tol=1e-6)
    ref = le.solve(p, "newton", 1.0, tol=1e-12)
    assert r.converged and ref.converged
    assert abs(r.lam - ref.lam) <= 1e-7


@pytest.mark.parametrize("p, lam0, bound", [(EQ3.replace(lam_max=1.0), 0.9, "raise lam_max"),
                                            (EQ3.replace(lam_min=1.1), 2.0, "lower lam_min")])
def test_root_outside_bounds_is_not_converged(p, lam0, bound):
    r = le.solve(p, "collocation", lam0, tol=1e-6)
    assert not r.converged and r.cause is Cause.ROOT_OUTSIDE_BOUNDS
    assert bound in r.message
    assert p.lam_min <= r.lam <= p.lam_max


@pytest.mark.parametrize("key, value", [("n_mesh", 1), ("n_mesh", 2.5), ("degree", 0),
                                        ("degree", 10), ("scheme", "gauss"), ("max_iter", 0),
                                        ("estimate_error", 1), ("max_mesh", 1),
                                        ("mesh", "adaptive")])
def test_bad_options_raise_parameter_error(key, value):
    with pytest.raises(le.ParameterError) as exc:
        le.solve(EQ3, "collocation", 1.0, **{key: value})
    assert exc.value.key == key
