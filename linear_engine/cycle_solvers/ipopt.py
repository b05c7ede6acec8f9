"""IPOPT (CasADi ``nlpsol``) on the design problem in feasibility form.

    find (lam, k)   s.t.   x_R(lam, k) = x_R_target,   x_L'(lam, k) = x_L,
                           lam_min <= lam <= lam_max,  k >= 0,   objective 0

through the embeddable cycle Function (:func:`.base.cycle_function`): the
cycle with its turning points, whose Jacobian is the forward sensitivities
through both strokes; a limited-memory Hessian (no second derivatives).
Unknowns scaled by their starts, residuals by ``x_s``. ``nlpsol`` does not
raise when IPOPT fails: the dispatcher's re-check decides. Operating point:
``x_L`` with ``x_L' = x_L`` the same way, through the sensitivity in ``x_L``.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..results import Cause
from ..statuses import IPOPT_SUCCESS, ipopt_status
from .base import NEAR_HEAD, Callback, CycleOutcome, CycleProblem, cycle_function, record, try_run


def _solver(prob: CycleProblem, g, x, max_iter: int):
    rtol = 0.1 * prob.tol / prob.p.x_s
    ip = {"print_level": 0, "sb": "yes", "max_iter": max_iter,
          "hessian_approximation": "limited-memory", "nlp_scaling_method": "none",
          # keep the free key on its rule (k >= 0): no evaluation beyond the bounds
          "bound_relax_factor": 0.0,
          "tol": rtol, "constr_viol_tol": rtol, "acceptable_constr_viol_tol": rtol}
    return ca.nlpsol("cycle_ipopt", "ipopt", {"x": x, "f": ca.MX(0), "g": g},
                     {"ipopt": ip, "print_time": False, "error_on_fail": False,
                      "show_eval_warnings": False})


def _status(solver) -> tuple[int, str | None, Cause | None]:
    """``(iterations, failure, cause)``: failure and cause None when IPOPT solved it."""
    st = solver.stats()
    iters = int(st.get("iter_count", 0))
    status = st.get("return_status", "unknown")
    if status in IPOPT_SUCCESS:
        return iters, None, None
    cause, failure = ipopt_status(status, f" after {iters} iterations")
    return iters, failure, cause


def design(prob: CycleProblem, lam0: float, start: float, max_iter: int = 50) -> CycleOutcome:
    p = prob.p
    f = cycle_function(prob)
    u = ca.MX.sym("u", 2)
    scale = np.array([lam0, start])
    g = (f(u * scale) - np.array([prob.x_r, prob.x_l])) / p.x_s
    solver = _solver(prob, g, u, max_iter)
    sol = solver(x0=[1.0, 1.0], lbx=[p.lam_min / lam0, 0.0], ubx=[p.lam_max / lam0, math.inf],
                 lbg=0.0, ubg=0.0)
    iters, failure, status_cause = _status(solver)
    lam, k = (float(v) for v in np.array(sol["x"]).ravel() * scale)
    lam = min(max(lam, p.lam_min), p.lam_max)      # IPOPT relaxes bounds by ~1e-8
    k = max(k, 0.0)
    cause = None
    if f.ev.errors and failure:
        failure += f"; first failed cycle: {f.ev.errors[0].reason}"
        cause = f.ev.errors[0].cause
    elif failure:
        at_lam_bound = min(abs(lam - p.lam_min), abs(lam - p.lam_max)) <= 1e-6 * lam
        cause = Cause.FREE_KEY_OUT_OF_BOUNDS if k <= 1e-6 * start else \
            Cause.NO_PERIODIC_ORBIT if at_lam_bound else status_cause
    return CycleOutcome(lam, k, prob.x_l, iters, f.ev.history, failure, cause,
                        info={"ipopt_iter_count": iters})


def operating_point(prob: CycleProblem, lam: float, x_l0: float,
                    max_iter: int = 50) -> CycleOutcome:
    p = prob.p
    history, errors, memo = [], [], {}

    def run(x):
        if memo.get("x") != x:
            memo["x"] = x
            memo["run"], err = try_run(prob, lam, None, x, directions=("x_l",))
            record(history, lam, None, memo["run"], x)
            if err:
                errors.append(err)
        return memo["run"]

    def drift(u):
        r = run(float(u[0]) * p.x_m)
        return math.nan if r is None else (r.x_l_next - r.x_l) / p.x_m

    def slope(u):
        r = run(float(u[0]) * p.x_m)
        return math.nan if r is None else r.mu - 1.0

    g_fun = Callback("return_map", drift, 1, 1, jac=slope)
    x = ca.MX.sym("x")
    solver = _solver(prob, g_fun(x), x, max_iter)
    sol = solver(x0=x_l0 / p.x_m, lbx=-1.0 + NEAR_HEAD, ubx=1.0, lbg=0.0, ubg=0.0)
    iters, failure, status_cause = _status(solver)
    x_l = float(sol["x"]) * p.x_m
    cause = None
    if failure:
        cause = errors[0].cause if errors else status_cause
    return CycleOutcome(lam, None, x_l, iters, history, failure, cause,
                        info={"ipopt_iter_count": iters})
