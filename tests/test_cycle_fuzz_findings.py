"""What a held-out fuzz of the cycle found, each a regression test that fails on the code
before its fix, judged against the independent SciPy-events cycle of test_cycle."""
from __future__ import annotations

import pytest
from presets import BDC, EQ3
from test_cycle import ref_cycle

import linear_engine as le
from linear_engine.cycle_solvers import march

TOL = 1e-12


def _periodic_by_reference(p, r, tol=TOL):
    """The independent cycle at the reported answer returns to its start within 10 tol."""
    q = p.replace(**{r.free: r.free_value}) if r.free else p
    x_r, x_n, *_ = ref_cycle(q, r.lam, r.x_l)
    assert abs(x_n - r.x_l) <= 10 * tol
    return x_r


def test_newton_operating_point_takes_no_unevaluated_step_after_a_damped_one():
    # Its second step was halved by the line search; the quadratic prediction of the next
    # residual (from the previous full step) does not hold after that, and the step it
    # took without simulating was re-checked at 5.6e-12 m > tol.
    p = EQ3.replace(p_l=123075.75281562982, p_r=159043.52205787084, q_in=17.155549649657612,
                    m_s=1.4469262043245508, b_l=0.050630539725998416, n=1.351374469508821,
                    f_f=11.839169360734232, c_f=5.4945238540288255, c_e=30.569245580699093)
    r = le.operating_point(p, 0.6781324506857286, x_l0=-p.x_s, method="newton", tol=TOL)
    assert r.converged, r.message
    _periodic_by_reference(p, r)


# mu = 0.986: the drift is 1.4% of the distance to the fixed point, and it sank through
# tol at the integrator's noise, so where the old march stopped was chance.
SLOW = BDC.replace(p_l=402874.0117787047, p_r=104205.11949889694, q_in=12.641012600457163,
                   m_s=2.8666573194265466, b_l=0.09411041815759567, n=1.3740185577036184,
                   f_f=8.135292977066879, c_e=6.229286236940978)
SLOW_LAM = 1.8915780172322851


def test_march_stops_with_a_margin_where_mu_is_near_one():
    r = le.operating_point(SLOW, SLOW_LAM, method="march", tol=TOL, progress=False)
    assert r.converged, r.message
    assert 0.98 < r.mu < 0.99
    # the drifts' decay ratio the march estimated is the multiplier
    assert r.info["mu_estimate"] == pytest.approx(r.mu, abs=5e-3)
    _periodic_by_reference(SLOW, r)
    n = le.operating_point(SLOW, SLOW_LAM, method="newton", tol=TOL)
    # both at the fixed point within what the drift's tol resolves there: tol / (1 - mu)
    assert abs(r.x_l - n.x_l) <= 2 * TOL / (1 - r.mu)


def test_march_says_why_where_the_drift_reaches_the_integrators_noise():
    r = le.operating_point(SLOW, SLOW_LAM, method="march", tol=3e-14, progress=False)
    assert not r.converged and r.cause == "tolerance_not_resolvable"
    assert "stopped falling" in r.message and "mu = 0.98" in r.message
    assert r.iterations < 5000                     # it stopped by itself, not at max_cycles


def test_march_on_a_fast_point_stops_at_the_first_small_drift():
    # the smoothing window is 1 / (1 - mu) cycles: a small mu costs no extra cycles
    assert march._smoothed([1e-9, 1e-10, 1e-13], 0.1) == 1e-13
    assert march._smoothed([4e-13, 8e-13, 6e-13], 0.99) == pytest.approx(6e-13)


@pytest.mark.parametrize("keys", [dict(f_f=10.0, q_in=1.6908891978638405), dict(q_in=1e-6)])
def test_design_newton_walks_down_to_a_small_positive_load(keys):
    # c_e = 2.5e-6 and 1.5e-6 N s/m from a start near 1: each step is cut to a tenth of the
    # key, and four such cuts used to end the search as 'driven to its bound'
    p = EQ3.replace(**keys)
    r = le.solve_cycle(p, "c_e", method="newton", tol=TOL)
    assert r.converged, r.message
    assert 0 < r.free_value < 1e-5
    s = le.solve_cycle(p, "c_e", method="scipy", tol=TOL)
    assert r.lam == pytest.approx(s.lam, abs=1e-10)
    x_r = _periodic_by_reference(p, r)
    assert abs(x_r - p.x_s) <= 10 * TOL


def test_design_newton_still_reports_a_load_that_would_have_to_be_negative():
    # the losses alone exceed the heat's work: steps aim below 0, the bound rule stays
    p = EQ3.replace(f_f=400.0)
    r = le.solve_cycle(p, "c_e", method="newton", tol=TOL)
    assert not r.converged and r.cause == "free_key_out_of_bounds", r.message


# -- what the cycle's fuzz campaign found (tests/test_fuzz_cycle.py, operating points) ------
# A start near the left head where the return map expands (mu > 1): the drift is positive
# from the head to the stable point at +7.7 mm and largest in between, so Newton's step
# points at the head; ipopt and scipy converged to the head's pseudo-root or ran for
# minutes there, shooting's CVODES failed. The dispatcher now settles the start.
EXPANDING = EQ3.replace(q_in=27.828575994549976, m_s=1.632419216323597,
                        p_r_at=0.006643767851188289, f_f=49.16471945673118, c_e=68.4804507899415)
EXPANDING_LAM, EXPANDING_X0 = 0.8843535726704104, -0.01930297767174776


@pytest.mark.parametrize("method", ("newton", "ipopt", "shooting", "scipy"))
def test_operating_point_from_a_start_where_the_map_expands(method):
    assert le.simulate_cycle(EXPANDING, EXPANDING_LAM, EXPANDING_X0).mu > 1
    r = le.operating_point(EXPANDING, EXPANDING_LAM, x_l0=EXPANDING_X0, method=method, tol=TOL)
    assert r.converged and r.stable, r.message
    assert r.info["restart"]["cycles"] >= 1 and "cycles of the engine" in r.message
    _periodic_by_reference(EXPANDING, r)
    m = le.operating_point(EXPANDING, EXPANDING_LAM, x_l0=EXPANDING_X0, method="march",
                           tol=TOL, progress=False)
    assert m.converged and abs(m.x_l - r.x_l) <= 2 * TOL / (1 - r.mu)


def test_settle_stops_near_the_stable_point():
    from linear_engine.cycle_solvers.base import CycleProblem
    from linear_engine.stroke import SimOptions
    prob = CycleProblem(EXPANDING, None, EXPANDING_X0, float("nan"), TOL, SimOptions())
    x, cycles, failed = march.settle(prob, EXPANDING_LAM, EXPANDING_X0, [])
    n = le.operating_point(EXPANDING, EXPANDING_LAM, x_l0=0.007, tol=TOL)
    assert failed is None and 1 < cycles < march.SETTLE_CYCLES
    # its drift fell to a hundredth of the largest: about that of the distance it covered
    assert abs(x - n.x_l) <= 0.05 * abs(EXPANDING_X0 - n.x_l)


def test_march_crosses_a_stretch_where_the_drift_grows_with_one_sign():
    # From -29.6 mm the drift grows for 13 cycles (mu > 1 there) on the way to the stable
    # point at -21.0 mm (mu = 0.959); the old march declared it unstable after 12.
    p = BDC.replace(q_in=16.52019365390015, m_s=5.7128970356657085, f_f=40.12879308842157,
                    c_e=8.046455565026925, c_f=4.749171485083527, x_mr=0.034785532942474)
    r = le.operating_point(p, 1.24149636357712, x_l0=-0.029556716427303772, method="march",
                           tol=TOL, progress=False)
    assert r.converged and 0.95 < r.mu < 0.97, r.message
    assert max(abs(d) for d in r.info["drifts"][:20]) > abs(r.info["drifts"][0])
    _periodic_by_reference(p, r)


@pytest.mark.parametrize("method", le.OPERATING_METHODS)
def test_operating_point_of_an_engine_that_creeps_into_the_heads(method):
    # The engine started at -16.0 mm creeps towards both heads (x_L -> -x_m, x_R -> x_mr)
    # and strikes the kickback head at cycle 27; Newton, ipopt and scipy crept along the
    # edge with halved steps for minutes, shooting said solver_failure.
    p = EQ3.replace(q_in=33.37040494484782, m_s=5.693136516763321,
                    p_r_at=0.0018989339518202426, c_e=21.492585575407375,
                    n_r=1.1103136220048322)
    kw = {"progress": False} if method == "march" else {}
    r = le.operating_point(p, 1.0464218842613602, x_l0=-0.01601687889954244, method=method,
                           tol=TOL, **kw)
    assert not r.converged and r.cause == "stroke_into_head", r.message
    assert "kickback head" in r.message and "cycle 27" in r.message


def test_shooting_operating_point_refuses_a_root_of_segments_past_a_turning_point():
    # From -19.5 mm the rootfinder converged to segments whose return stroke runs through
    # its turning point and ends at rest at the next one (T_2 = 0.030 s, the cycle's
    # return stroke 0.015 s); it was reported as a residual of 1.1 mm. Now the root is
    # checked against the cycle from its x_L, and the search starts again where the
    # engine settles.
    p = EQ3.replace(q_in=9.57101481713799, m_s=0.8851220263644252, f_f=35.34745241812878,
                    c_e=72.21596661486998, n_r=1.12509421522806)
    r = le.operating_point(p, 1.0164586163671552, x_l0=-0.019477652996804238,
                           method="shooting", tol=TOL)
    assert r.converged, r.message
    assert "is not the cycle from its x_L" in r.info["restart"]["first"]
    _periodic_by_reference(p, r)


def test_march_measures_the_drift_as_the_recheck_does():
    # mu = 0.948, 1.2 mm from the left head: cycles integrated without sensitivities
    # measured the drift 6e-13 m off the re-check's, so the march stopped 1.9e-11 m from
    # the fixed point and the re-check found 1.0e-12 m > tol.
    p = BDC.replace(q_in=34.41719227861764, m_s=4.600582809878375,
                    p_r_at=-0.0030776691356136296, c_e=25.07693649735296,
                    n_r=1.1123214809206647)
    lam = 1.5166036257987088
    r = le.operating_point(p, lam, x_l0=-0.02988296428297093, method="march", tol=TOL,
                           progress=False)
    assert r.converged, r.message
    assert r.info["mu_estimate"] == pytest.approx(r.mu, abs=1e-6)
    n = le.operating_point(p, lam, x_l0=-0.02988296428297093, tol=TOL)
    assert abs(r.x_l - n.x_l) <= 2 * TOL / (1 - r.mu)
    _periodic_by_reference(p, r)


def test_shooting_operating_point_is_polished_on_the_cycles_drift():
    # The rootfinder stalled 8.5e-12 m from its targets (its whole-stroke segments' error),
    # 7e-11 m from the cycle's fixed point (drift 5e-12 m): now polished by Newton steps
    # on the cycle's drift.
    p = EQ3.replace(q_in=19.7851288530519, m_s=7.680136054454005,
                    p_r_at=-0.0018408413237179166, c_e=31.739229686348533,
                    x_mr=0.02988572411076696, n_r=1.3066122888222964)
    r = le.operating_point(p, 1.034667138649403, x_l0=-0.007137421173243599,
                           method="shooting", tol=TOL)
    assert r.converged and r.info["polish_steps"] >= 1, r.message
    _periodic_by_reference(p, r)
