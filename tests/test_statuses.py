"""Solver return codes in words (linear_engine.statuses): every code of the tables gives
a cause and a sentence that names it, says what happened and what to try; the codes
the solvers can reach are provoked through the public API (where a case reaches them
quickly) and their results' messages name them, never with an empty reason.
"""
from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import linear_engine as le
from linear_engine import cvodes, optimization, statuses, stroke
from linear_engine.results import Cause
from linear_engine.statuses import (CVODES, IPOPT, KINSOL, NEWTON, collocation_status,
                                    cvodes_flag, ipopt_status, rootfinder_status)
from presets import EQ3

DOCS = Path(__file__).resolve().parents[1] / "docs" / "numerics.md"

#: IPOPT's ApplicationReturnStatus, every value CasADi names.
IPOPT_NAMES = {
    "Solve_Succeeded", "Solved_To_Acceptable_Level", "Infeasible_Problem_Detected",
    "Search_Direction_Becomes_Too_Small", "Diverging_Iterates", "User_Requested_Stop",
    "Feasible_Point_Found", "Maximum_Iterations_Exceeded", "Restoration_Failed",
    "Error_In_Step_Computation", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded",
    "Not_Enough_Degrees_Of_Freedom", "Invalid_Problem_Definition", "Invalid_Option",
    "Invalid_Number_Detected", "Unrecoverable_Exception", "NonIpopt_Exception_Thrown",
    "Insufficient_Memory", "Internal_Error"}
#: The causes a stroke's solve can end on (docs/tutorial.md): the tables use only these.
SHARED = {Cause.CONVERGED, Cause.MAX_ITERATIONS, Cause.SOLVER_FAILURE, Cause.INTEGRATOR_FAILURE}


def reason_of(message: str) -> str:
    """What follows the message's first colon (``not converged (...): <reason>``)."""
    return message.split(":", 1)[1].strip()


def assert_names(message: str, code: str, *words: str):
    """``message`` has a non-empty reason that names ``code`` and holds ``words``."""
    assert reason_of(message), message
    assert code in message, (code, message)
    for w in words:
        assert w in message, (w, message)
    assert ": ;" not in message and "returned ;" not in message and "'' " not in message


# -- the tables ------------------------------------------------------------------------------------
def test_the_ipopt_table_has_every_status():
    assert set(IPOPT) == IPOPT_NAMES
    assert statuses.IPOPT_SUCCESS == {"Solve_Succeeded", "Solved_To_Acceptable_Level"}


@pytest.mark.parametrize("table", [IPOPT, NEWTON, KINSOL, CVODES], ids=["ipopt", "newton",
                                                                      "kinsol", "cvodes"])
def test_every_entry_says_what_and_what_to_try(table):
    for name, code in table.items():
        assert code.name == name and code.cause in SHARED, code
        assert len(code.what) > 20 and len(code.fix) > 10, code
        assert not code.what.endswith((".", ";")) and not code.fix.endswith((".", ";")), code
    if table is CVODES:
        assert {c.cause for c in table.values()} == {Cause.INTEGRATOR_FAILURE}


@pytest.mark.parametrize("name", sorted(IPOPT))
def test_ipopt_status_names_the_code(name):
    cause, sentence = ipopt_status(name, " after 7 iterations")
    code = IPOPT[name]
    assert cause is code.cause
    assert sentence == f"IPOPT returned {name} after 7 iterations: {code.what}; {code.fix}"


@pytest.mark.parametrize("status", ["", None, "Unset", "Unknown", "unknown", "Brand_New_Status"])
def test_an_unknown_ipopt_status_is_still_named_in_words(status):
    cause, sentence = ipopt_status(status)
    assert cause is Cause.SOLVER_FAILURE
    assert_names("x: " + sentence, (status or "").strip() or "no status",
                 "does not know", "start from another point")


def test_collocation_status_wants_the_residual_too():
    assert collocation_status("Solve_Succeeded", 1e-12, 1e-8)[0] is Cause.CONVERGED
    cause, sentence = collocation_status("Solve_Succeeded", 3e-6, 1e-8, " after 4 iterations")
    assert cause is Cause.SOLVER_FAILURE
    assert_names("x: " + sentence, "Solve_Succeeded", "collocation residual 3e-06",
                 "after 4 iterations", "hold only to 3e-06 > 1e-08")
    cause, sentence = collocation_status("Maximum_Iterations_Exceeded", 0.5, 1e-8)
    assert cause is Cause.MAX_ITERATIONS
    assert sentence.startswith("IPOPT returned Maximum_Iterations_Exceeded (collocation "
                               "residual 0.5): ")


@pytest.mark.parametrize("name", sorted(NEWTON))
def test_newton_statuses_name_the_code(name):
    code = NEWTON[name]
    stats = {"return_status": name, "success": code.cause is Cause.CONVERGED,
             "iter_count": 50 if code.cause is Cause.MAX_ITERATIONS else 6,
             "unified_return_status": "SOLVER_RET_UNKNOWN"}
    cause, sentence = rootfinder_status(stats, 50)
    assert cause is code.cause
    shown = f"'{name}'" if name else "an empty return_status"
    assert sentence.startswith(f"the newton rootfinder returned {shown} after ")
    assert sentence.endswith(f": {code.what}; {code.fix}")


def test_newtons_empty_status_is_a_failed_line_search_below_max_iter():
    # the stats of the cycle's shooting that printed "rootfinder: ; start from ..."
    stats = {"iter_count": 3, "return_status": "", "success": False,
             "unified_return_status": "SOLVER_RET_UNKNOWN"}
    cause, sentence = rootfinder_status(stats, 50)
    assert cause is Cause.SOLVER_FAILURE
    assert_names("rootfinder: " + sentence, "an empty return_status", "after 3 of 50 iterations",
                 "line search", "abstolStep", "loosen tol")
    # at the iteration limit it is that limit
    cause, sentence = rootfinder_status(dict(stats, iter_count=50), 50)
    assert cause is Cause.MAX_ITERATIONS and "iteration limit (max_iter)" in sentence
    # a status left from an earlier call of the same rootfinder does not count
    cause, sentence = rootfinder_status(dict(stats, return_status="success"), 50)
    assert cause is Cause.SOLVER_FAILURE and "left from an earlier call" in sentence
    assert rootfinder_status({"success": True, "iter_count": 4,
                              "return_status": "success"}, 50)[0] is Cause.CONVERGED


@pytest.mark.parametrize("name", sorted(KINSOL))
def test_kinsol_flags_name_the_code(name):
    code = KINSOL[name]
    stats = {"return_status": name, "success": code.cause is Cause.CONVERGED,
             "unified_return_status": "SOLVER_RET_LIMITED" if code.cause is Cause.MAX_ITERATIONS
             else "SOLVER_RET_UNKNOWN"}
    for plugin in ("kinsol", None):          # told from the stats too
        cause, sentence = rootfinder_status(stats, 50, plugin)
        assert cause is code.cause
        assert sentence == f"the kinsol rootfinder returned {name}: {code.what}; {code.fix}"


def test_an_unknown_kinsol_flag_is_still_named():
    cause, sentence = rootfinder_status({"return_status": "KIN_NEW_FLAG", "success": False}, 9)
    assert cause is Cause.SOLVER_FAILURE
    assert_names("x: " + sentence, "KIN_NEW_FLAG", "does not know", "plugin='newton'")


@pytest.mark.parametrize("name", sorted(CVODES))
def test_cvodes_flags_name_the_code(name):
    code = CVODES[name]
    error = RuntimeError(f'.../cvodes_interface.cpp:403: CVode returned "{name}". '
                         "Consult CVODES documentation.")
    for text in (name, str(error), f"{name} (CVODES used its max_num_steps = 5 steps)"):
        cause, sentence = cvodes_flag(text)
        assert cause is Cause.INTEGRATOR_FAILURE
        assert sentence == f"CVODES returned {name}: {code.what}; {code.fix}"
    # the integrators' wrapper: the flag with its words
    assert cvodes.reason(error) == f"{name} ({code.what}; {code.fix})"


def test_cvodes_reason_names_the_step_limit():
    error = RuntimeError('CVode returned "CV_TOO_MUCH_WORK". Consult CVODES documentation.')
    assert cvodes.flag(error) == "CV_TOO_MUCH_WORK"           # unchanged: callers compare it
    text = cvodes.reason(error, max_num_steps=3)
    assert text.startswith("CV_TOO_MUCH_WORK (CVODES took its max_num_steps = 3 steps ")
    assert "raise max_num_steps" in text
    cause, sentence = cvodes_flag("something else broke")
    assert cause is Cause.INTEGRATOR_FAILURE and "something else broke" in sentence


def test_the_docs_list_every_code_with_its_words():
    text = DOCS.read_text(encoding="utf-8").split("## Solver return codes", 1)[1]
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `([^`]*)`(?: \(empty\))? \| (.+) \| `(\w+)` \| (.+) \|$", line)
        if m:
            rows.setdefault(m.group(1), []).append(m.groups()[1:])
    rows[""] = rows.pop("''")

    def cap(s):
        return s[0].upper() + s[1:]
    for table in (IPOPT, NEWTON, KINSOL, CVODES):
        for name, code in table.items():
            assert (cap(code.what), code.cause.value, cap(code.fix)) in rows.get(name, []), name
    assert sum(len(v) for v in rows.values()) == sum(map(len, (IPOPT, NEWTON, KINSOL, CVODES)))


# -- real CasADi rootfinders: the stats as they come ----------------------------------------------
def _rootfinder(plugin, expr, x0, **opts):
    x = ca.SX.sym("x")
    rf = ca.rootfinder("rf", plugin, ca.Function("f", [x], [expr(x)]),
                       {"error_on_fail": False, **opts})
    rf(x0)
    return rf.stats()


def test_real_newton_and_kinsol_stats():
    st = _rootfinder("newton", lambda x: x ** 2 - 2, 1.0, max_iter=1)
    assert st["return_status"] == "max_iteration_reached"
    cause, sentence = rootfinder_status(st, 1)
    assert cause is Cause.MAX_ITERATIONS and "'max_iteration_reached' after 1 of 1" in sentence
    st = _rootfinder("newton", lambda x: x ** 2 - 2, 1.0)
    assert rootfinder_status(st, 1000)[0] is Cause.CONVERGED
    # no root (a minimum of 0.5): KINSOL runs into its own iteration limit
    st = _rootfinder("kinsol", lambda x: (x - 1) ** 2 + 0.5, 3.0, strategy="linesearch")
    cause, sentence = rootfinder_status(st, 50)
    assert st["return_status"] == "KIN_MAXITER_REACHED" and cause is Cause.MAX_ITERATIONS
    assert "KIN_MAXITER_REACHED: KINSOL reached its own iteration limit" in sentence


# -- provoked through the public API: IPOPT --------------------------------------------------------
@pytest.mark.parametrize("method", ["ipopt", "collocation"])
def test_stroke_ipopt_maximum_iterations(method):
    r = le.solve(EQ3, method, lam0=2.0, max_iter=2)
    assert not r.converged and r.cause is Cause.MAX_ITERATIONS
    assert_names(r.message, "IPOPT returned Maximum_Iterations_Exceeded",
                 IPOPT["Maximum_Iterations_Exceeded"].what, "raise max_iter")


def test_stroke_ipopt_infeasible():
    r = le.solve(EQ3.replace(lam_max=1.0), "ipopt")
    assert not r.converged and r.cause is Cause.ROOT_OUTSIDE_BOUNDS    # the diagnosis knows more
    assert_names(r.message, "IPOPT returned Infeasible_Problem_Detected",
                 IPOPT["Infeasible_Problem_Detected"].what, "raise lam_max")


def test_stroke_ipopt_invalid_number():
    # enough steps for strokes near lam = 1, not for the stiff ones at lam_min
    r = le.solve(EQ3, "ipopt", lam0=EQ3.lam_min, sim_options=le.SimOptions(max_num_steps=60))
    assert not r.converged and r.info["ipopt_status"] == "Invalid_Number_Detected"
    assert_names(r.message, "IPOPT returned Invalid_Number_Detected",
                 IPOPT["Invalid_Number_Detected"].what, "CV_TOO_MUCH_WORK")


@pytest.mark.parametrize("method", ["ipopt", "collocation"])
def test_cycle_ipopt_maximum_iterations(method):
    r = le.solve_cycle(le.EngineParams.from_preset("paper-eq3"), method=method, max_iter=1)
    assert not r.converged and r.cause == "max_iterations"
    assert_names(r.message, "IPOPT returned Maximum_Iterations_Exceeded",
                 IPOPT["Maximum_Iterations_Exceeded"].what)


OPT = dict(maximize="power", problem="stroke", vary={"m_s": (1.0, 3.0), "b_l": (0.04, 0.06)},
           constraints={"t_turn": (">=", 0.009)})


@pytest.mark.parametrize("extra, status", [
    ({}, "Maximum_Iterations_Exceeded"),
    ({"max_cpu_time": 1e-9}, "Maximum_CpuTime_Exceeded"),
    ({"max_wall_time": 1e-9}, "Maximum_WallTime_Exceeded"),
])
def test_optimize_limits(monkeypatch, extra, status):
    for key, value in extra.items():
        monkeypatch.setitem(optimization.IPOPT_OPTIONS, key, value)
    r = le.optimize(EQ3.replace(c_e=20.0), max_iter=1 if not extra else 200, **OPT)
    assert not r.converged and r.cause == "max_iterations"
    assert_names(r.message, f"IPOPT returned {status}", IPOPT[status].what, IPOPT[status].fix)


def test_optimize_infeasible():
    r = le.optimize(EQ3, maximize="power", vary={"x_m": (0.024, 0.05)},
                    constraints={"p_peak_l": ("<=", 1e5)})
    assert not r.converged and r.cause == "no_periodic_orbit"
    assert_names(r.message, "IPOPT returned Infeasible_Problem_Detected",
                 IPOPT["Infeasible_Problem_Detected"].what, "meets the constraints")


def test_optimal_load_maximum_iterations(monkeypatch):
    real = ca.Opti.solver

    def one_iteration(self, name, p_opts=None, s_opts=None):
        return real(self, name, p_opts or {}, {**(s_opts or {}), "max_iter": 1})
    monkeypatch.setattr(ca.Opti, "solver", one_iteration)
    r = le.optimal_load(le.EngineParams.from_preset("paper-eq3"), u_max=2000.0)
    assert not r.converged and r.cause == "max_iterations"
    assert_names(r.message, "IPOPT returned Maximum_Iterations_Exceeded",
                 IPOPT["Maximum_Iterations_Exceeded"].what, "raise u_max")


# -- provoked through the public API: the rootfinders ----------------------------------------------
def test_shooting_newton_line_search_fails():
    # at the finest tol the residual's round-off leaves the line search no descent
    r = le.solve(EQ3, "shooting", tol=le.solvers.tol_floor(EQ3), backend="casadi")
    assert not r.converged and r.cause is Cause.SOLVER_FAILURE
    assert r.info["rootfinder_status"] == ""
    assert_names(r.message, "the newton rootfinder returned an empty return_status",
                 NEWTON[""].what, NEWTON[""].fix)


def test_shooting_newton_max_iterations():
    r = le.solve(EQ3, "shooting", backend="casadi", max_iter=1)
    assert not r.converged and r.cause is Cause.MAX_ITERATIONS
    assert_names(r.message, "'max_iteration_reached' after 1 of 1 iterations",
                 NEWTON["max_iteration_reached"].what)


def test_shooting_kinsol_failed_residual():
    # from lam_max kinsol steps to lam < 0, where the shooting integration fails
    r = le.solve(EQ3, "shooting", lam0=EQ3.lam_max, backend="casadi", plugin="kinsol")
    assert not r.converged and r.info["rootfinder_status"] == "NONE"
    assert_names(r.message, "the kinsol rootfinder returned NONE", KINSOL["NONE"].what,
                 # and shooting's own failed integration, in words
                 "CV_TOO_MUCH_WORK (CVODES took its max_num_steps = 100000 steps")


# -- provoked: CVODES --------------------------------------------------------------------------------
@pytest.mark.parametrize("opts, flag", [
    (le.SimOptions(max_num_steps=3), "CV_TOO_MUCH_WORK"),
    (le.SimOptions(rtol=1e-30, atol=1e-30), "CV_TOO_MUCH_ACC"),
])
def test_cvodes_flags_of_a_stroke(opts, flag):
    with pytest.raises(le.IntegrationError) as e:
        le.simulate(EQ3, 1.0, options=opts)
    assert e.value.reason.startswith(flag)
    cause, sentence = cvodes_flag(e.value.reason)
    assert cause is Cause.INTEGRATOR_FAILURE and CVODES[flag].what in sentence
    r = le.solve(EQ3, sim_options=opts)
    assert not r.converged and r.cause is Cause.INTEGRATOR_FAILURE
    assert_names(r.message, flag)


def test_cvodes_first_rhs_error_beyond_the_head():
    st = stroke._Stroke(EQ3, 1.0, le.SimOptions())
    with pytest.raises(le.IntegrationError) as e:       # x beyond the kickback head: NaN forces
        st.run(np.array([1.5 * EQ3.x_m, 0.0, 0.0, 0.0]), 1e-3, end_only=True)
    assert e.value.reason.startswith("CV_FIRST_RHSFUNC_ERR")     # the flag, then in words
    assert CVODES["CV_FIRST_RHSFUNC_ERR"].what in e.value.reason
