"""The cycle dispatcher's checks and diagnosis (fuzz findings): extreme input is refused
before anything is integrated, with the key that is really at fault; a failed problem
gets one cause from every method (``finish_steps``' diagnosis), with the method's own
words kept in the message; no input lets an exception other than ParameterError out.
"""
from __future__ import annotations

import pytest

import linear_engine as le
import linear_engine.cycle as cycle_module
import linear_engine.cycle_solvers.scipy_baseline as scipy_baseline
import linear_engine.cycle_solvers.shooting as shooting
from linear_engine import cli, model
from linear_engine.cycle_solvers import _finish, check_lam, design_problem, lam_floor
from linear_engine.cycle_solvers.base import CycleOutcome
from linear_engine.limits import HEAD_GAP
from linear_engine.results import Cause
from helpers import assert_one_error_line
from presets import EQ3, BDC

NO_ANSWER = {c.value for c in (Cause.FREE_KEY_OUT_OF_BOUNDS, Cause.NO_PERIODIC_ORBIT,
                               Cause.STICKS, Cause.OVERDAMPED, Cause.INTO_HEAD)}


@pytest.fixture
def no_integration(monkeypatch):
    """Any integration (the library's CVODES cycle, the SciPy baseline's strokes) fails
    the test: what it guards must be refused before."""
    def integrated(*args, **kw):
        raise AssertionError("integrated")
    monkeypatch.setattr(cycle_module, "cycle_integrators", integrated)
    monkeypatch.setattr(shooting, "cycle_integrators", integrated)     # (its own import of it)
    monkeypatch.setattr(scipy_baseline, "solve_ivp", integrated)


# -- extreme input: refused up front, naming the key at fault ------------------------------
def test_a_mass_whose_design_load_cannot_be_represented_is_refused(capsys, no_integration):
    # The start of c_e comes from the energy balance (the preset's c_e is 0); with
    # m_s = 1e300 it exceeds what the model can represent: the mass is at fault.
    for method in le.CYCLE_METHODS:
        with pytest.raises(le.ParameterError) as e:
            le.solve_cycle(EQ3.replace(m_s=1e300), method=method)
        assert e.value.key == "m_s" and e.value.value == 1e300
        assert "energy balance" in e.value.rule and "c_e" in e.value.rule
    assert cli.main(["cycle", "--set", "m_s=1e300"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert_one_error_line(err, "m_s = 1e+300", "the start solve_cycle estimates for c_e = 0")
    assert "came from" not in err


def test_a_start_that_breaks_the_free_keys_rule_names_start(capsys, no_integration):
    with pytest.raises(le.ParameterError) as e:
        le.solve_cycle(EQ3, start=1e300)
    assert e.value.key == "start" and e.value.value == 1e300 and "c_e" in e.value.rule
    assert cli.main(["cycle", "--start", "1e300"]) == 2
    err = capsys.readouterr().err
    assert_one_error_line(err, "start = 1e+300", "double precision")
    assert "came from" not in err


@pytest.mark.parametrize("method", le.OPERATING_METHODS)
def test_the_operating_points_lam_is_checked_before_integrating(method, no_integration):
    kw = {"progress": False} if method == "march" else {}
    with pytest.raises(le.ParameterError) as e:        # was an OverflowError
        le.operating_point(EQ3, 1e300, method=method, **kw)
    assert e.value.key == "lam" and e.value.value == 1e300 and "double precision" in e.value.rule
    with pytest.raises(le.ParameterError) as e:        # was integrator_failure, after seconds
        le.operating_point(EQ3, 1e-300, method=method, **kw)
    assert e.value.key == "lam" and e.value.value == 1e-300
    assert "runs into the head" in e.value.rule and f"{lam_floor(EQ3):.4g}" in e.value.rule


def test_tiny_lam_on_the_command_line_is_bad_input(capsys, no_integration):
    assert cli.main(["cycle", "--operating-point", "--lam", "1e-300"]) == 2
    assert_one_error_line(capsys.readouterr().err, "lam = 1e-300", "kickback head")
    assert cli.main(["cycle", "--operating-point", "--lam", "1e300"]) == 2
    assert_one_error_line(capsys.readouterr().err, "lam = 1e+300", "double precision")


def test_the_designs_lam0_and_bounds_are_checked_before_integrating(no_integration):
    # inside [lam_min, lam_max], but no stroke can turn short of the head
    with pytest.raises(le.ParameterError) as e:
        le.solve_cycle(EQ3.replace(lam_min=1e-300), lam0=1e-300)
    assert e.value.key == "lam0" and e.value.value == 1e-300 and "into the head" in e.value.rule
    # every lam of the bounds so: the bound is named (not a start the user never gave)
    with pytest.raises(le.ParameterError) as e:
        le.solve_cycle(EQ3.replace(p_r=1e-300))
    assert e.value.key == "lam_max" and "p_r" in e.value.rule


@pytest.mark.parametrize("p", [EQ3, EQ3.replace(f_f=50.0), BDC.replace(x_mr=0.034, n_r=1.4,
                                                                        p_r_at=0.01)])
def test_lam_floor_is_where_the_kickback_force_stops_the_piston_at_the_head(p):
    # the power stroke's force at rest HEAD_GAP x_mr short of the head, heat left out
    # (it only pushes more): positive just below the floor, negative just above it
    floor = lam_floor(p)
    x_h = (p.x_m if p.x_mr is None else p.x_mr) * (1 - HEAD_GAP)
    q = p.replace(q_in=0.0)
    force = lambda lam: float(model.force_power(q, x_h, 0.0, lam, -p.x_s))
    assert force(floor * (1 - 1e-9)) > 0 > force(floor * (1 + 1e-6))
    assert check_lam("lam", 2 * floor, p) == 2 * floor
    with pytest.raises(le.ParameterError):
        check_lam("lam", floor, p)
    # far below the presets' bounds: no sensible design is refused
    assert floor < 1e-3 * p.lam_min


@pytest.mark.parametrize("items", [{"b_l": 1e-300}, {"x_s": 1e-300}])
def test_extreme_keys_give_a_result(items):
    # an area that underflows to 0, a stroke of 2e-300 m: the starts' energy balances
    # divided by zero (ZeroDivisionError out of solve_cycle); now the start goes to a
    # bound (lam) and to the floor (c_e), and the methods say what they find
    p = EQ3.replace(**items)
    lam_s, value = design_problem(p, "c_e", None, None, None, None, "newton", 1e-12, None,
                                  {})[2:]
    assert EQ3.lam_min <= lam_s <= EQ3.lam_max and value > 0
    r = le.solve_cycle(p)
    assert isinstance(r, le.CycleResult) and r.converged == (r.cause == "converged")


def test_a_methods_answer_that_breaks_a_rule_is_a_result():
    # an answer beyond the double range (lam) or the free key's rule: the re-check
    # raised OverflowError / ParameterError out of solve_cycle, or (a negative value)
    # re-checked the parameters without it; now a failed result that says so
    _, prob, lam_s, start = design_problem(EQ3, "c_e", None, None, None, None, "newton", 1e-12,
                                           None, {})
    for lam, value, cause in ((1e200, 20.0, Cause.SOLVER_FAILURE),
                              (1.0, 1e200, Cause.FREE_KEY_OUT_OF_BOUNDS),
                              (1.0, -3.0, Cause.FREE_KEY_OUT_OF_BOUNDS)):
        out = CycleOutcome(lam, value, prob.x_l, 3, [])
        r = _finish(prob, "newton", "design", out, 0.0, lam_s, start, prob.x_r)
        assert not r.converged and r.cause == cause.value, r.message
        assert "the method ended at" in r.message


# -- one cause for one problem, whatever the method ---------------------------------------
@pytest.mark.parametrize("p, cause", [
    # lam_min's kickback outweighs the push at x_L: no power stroke in the bounds (scipy,
    # unbounded, found an orbit at lam = 0.034 and said no_periodic_orbit)
    (EQ3.replace(p_r=1e8), "sticks"),
    # the friction alone takes more than the heat's work (scipy said solver_failure)
    (EQ3.replace(f_f=300.0), "free_key_out_of_bounds"),
    # the viscous friction takes it: c_e would have to be < 0
    (EQ3.replace(c_f=200.0), "free_key_out_of_bounds"),
    (EQ3.replace(lam_max=0.9), "no_periodic_orbit"),
])
def test_every_method_gives_the_same_cause(p, cause):
    for method in le.CYCLE_METHODS:
        r = le.solve_cycle(p, method=method, tol=1e-10)
        assert not r.converged and r.cause == cause, (method, r.message)
        assert r.message.startswith(f"not converged ({cause}): ")


def test_the_diagnosis_keeps_the_methods_words():
    r = le.solve_cycle(EQ3.replace(p_r=1e8), method="scipy", tol=1e-10)
    assert r.info["method_cause"] == "no_periodic_orbit"
    assert "no power stroke" in r.message                     # the diagnosis
    assert "the method scipy reported no_periodic_orbit" in r.message
    assert "lam = 0.0339" in r.message                       # the method's own finding


def test_the_dispatcher_decides_over_a_methods_cause():
    # whatever a method says, the problem's own physics decides: the invariant
    p = EQ3.replace(f_f=300.0)
    _, prob, lam_s, start = design_problem(p, "c_e", None, None, None, None, "ipopt", 1e-10,
                                           None, {})
    out = CycleOutcome(lam_s, start, prob.x_l, 7, [], "gave up for reasons of its own",
                       Cause.MAX_ITERATIONS)
    r = _finish(prob, "ipopt", "design", out, 0.0, lam_s, start, prob.x_r)
    assert r.cause == "free_key_out_of_bounds" and r.info["method_cause"] == "max_iterations"
    assert "2 f_f (x_R - x_L) = 27 J" in r.message and "gave up for reasons of its own" in r.message
    # and a method that calls a solvable problem unsolvable failed (Newton converges)
    _, prob, lam_s, start = design_problem(EQ3, "c_e", None, None, None, None, "ipopt", 1e-10,
                                           None, {})
    out = CycleOutcome(lam_s, start, prob.x_l, 7, [], "claimed no orbit", Cause.NO_PERIODIC_ORBIT)
    r = _finish(prob, "ipopt", "design", out, 0.0, lam_s, start, prob.x_r)
    assert r.cause == "solver_failure" and "the problem has an answer" in r.message


@pytest.mark.parametrize("method", ["ipopt", "shooting", "collocation", "scipy"])
def test_a_load_that_takes_the_heat_with_free_f_f(method):
    # f_f would have to be < 0 (shooting's rootfinder said solver_failure): the reference
    # path, Newton from the same start, finds the free key driven to its bound
    r = le.solve_cycle(EQ3.replace(c_e=500.0), free="f_f", method=method, tol=1e-10)
    assert not r.converged and r.cause == "free_key_out_of_bounds", r.message


@pytest.mark.parametrize("method", [*[m for m in le.CYCLE_METHODS if m != "scipy"],
                                    pytest.param("scipy", marks=pytest.mark.slow)])
def test_targets_at_the_head_give_one_cause(method):
    # x_R 3e-7 x_m from the kickback head: only lam < lam_min reaches it (shooting's
    # rootfinder said solver_failure)
    r = le.solve_cycle(EQ3, x_r=EQ3.x_m * (1 - 3e-7), method=method, tol=1e-10)
    assert not r.converged and r.cause == "no_periodic_orbit", r.message


def test_a_tiny_heat_is_never_called_unsolvable():
    # q_in = 1e-6 J: every method converges, or, where one does not, its cause does not
    # say the problem has no answer (collocation said free_key_out_of_bounds)
    for method in le.CYCLE_METHODS:
        r = le.solve_cycle(EQ3.replace(q_in=1e-6), method=method, tol=1e-10)
        assert r.converged or r.cause not in NO_ANSWER, (method, r.message)


def test_the_operating_point_at_a_lam_that_runs_into_the_head():
    # lam = 1e-3, above the floor: CVODES ran out of steps (integrator_failure); without a
    # load the closed-form work decides: the power stroke runs into the head
    r = le.operating_point(EQ3.replace(f_f=5.0), 1e-3)
    assert not r.converged and r.cause == "stroke_into_head", r.message
    assert "the method newton reported integrator_failure" in r.message


@pytest.mark.parametrize("method", le.OPERATING_METHODS)
def test_a_lossless_operating_point_is_refused(method, capsys, no_integration):
    # no losses, q_in > 0: the invariant cannot hold, no x_L repeats (Newton said it ran
    # into the left head, march took hundreds of cycles to run into it)
    kw = {"progress": False} if method == "march" else {}
    with pytest.raises(le.ParameterError) as e:
        le.operating_point(EQ3, 1.0, method=method, **kw)
    assert e.value.key == "c_e" and "energy invariant" in e.value.rule
    assert cli.main(["cycle", "--operating-point", "--lam", "1.0", "--method", method]) == 2
    assert_one_error_line(capsys.readouterr().err, "c_e = 0.0", "came from the preset paper-eq3")
