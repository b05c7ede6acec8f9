"""Multiple shooting over the two strokes with free durations, CasADi ``rootfinder``.

Two shooting segments, the power stroke from rest at ``x_L`` over ``T_1`` and
the return stroke from rest at ``x_R`` over ``T_2``; each ends where a
turning point at the other's start must be:

    design:            unknowns (lam, k, T_1, T_2), x_R = its target
    operating point:   unknowns (x_L, x_R, T_1, T_2)
    residual:          x_1(T_1) - x_R,  v_1(T_1),  x_2(T_2) - x_L,  v_2(T_2)

No turning point is searched inside an evaluation: the durations are unknowns
and ``v = 0`` at their ends is an equation. The segments are the cycle's
CVODES integrators (time scaled by ``T``) inside one CasADi MX graph, so the
Jacobian is CasADi's own forward sensitivity of the integrators. Start: one
simulated cycle at the starting point gives ``T_1``, ``T_2`` (and ``x_R``).
A root can be a later turn (v = 0 again after a bounce): the dispatcher's
re-check, which finds the *first* turns by simulating, catches that.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..cycle import CycleIterate, _integrators
from ..results import Cause
from .base import CycleOutcome, CycleProblem, start_cycle, try_run

_NOM = [1.0, 1.0, 1.0]         # the integrators' sensitivity scales (unused: no directions)


def _segment(prob: CycleProblem, phase: str, x0, lam, T, x_l, pv):
    """Scaled end state ``(x/x_m, v T/x_m)`` of one stroke from rest at ``x0`` over ``T``."""
    p = prob.p
    I_end = _integrators(phase, prob.free or "c_e", (), prob.options)[1].integrator
    y = I_end(x0=ca.vertcat(x0 / p.x_m, 0), p=ca.vertcat(lam, T, x_l, *_NOM, pv))["xf"]
    return y[0], y[1]


def residual_function(prob: CycleProblem, design: bool, scale: np.ndarray) -> ca.Function:
    """The shooting residual ``G(u)`` (MX Function) of unknowns scaled by ``scale``."""
    p = prob.p
    u = ca.MX.sym("u", 4)
    w = u * scale
    values = p.resolved()
    if design:
        lam, k, T1, T2 = w[0], w[1], w[2], w[3]
        x_l, x_r = prob.x_l, prob.x_r
        pv = ca.vertcat(*[k if key == prob.free else val for key, val in values.items()])
    else:
        x_l, x_r, T1, T2 = w[0], w[1], w[2], w[3]
        lam = prob.lam
        pv = ca.vertcat(*values.values())
    x1, s1 = _segment(prob, "power", x_l, lam, T1, x_l, pv)
    x2, s2 = _segment(prob, "return", x_r, lam, T2, x_l, pv)
    res = ca.vertcat(x1 - x_r / p.x_m, s1, x2 - x_l / p.x_m, s2)
    return ca.Function("cycle_shooting", [u], [res])


def _solve(prob, G, u0, scale, history, lam, value, design, max_iter):
    rf = ca.rootfinder("cycle_rf", "newton", G, {
        "abstol": 0.1 * prob.tol / prob.p.x_m, "abstolStep": 1e-16, "max_iter": max_iter,
        "error_on_fail": False})
    try:
        u = np.array(rf(u0)).ravel()
    except RuntimeError as exc:
        return None, f"rootfinder failed: {str(exc).splitlines()[-1]}", 0
    st = rf.stats()
    iters = int(st.get("iter_count", 0))
    prob.n_sim += iters + 1            # each iteration: one integration of both segments
    ok = st.get("success", False) and np.all(np.isfinite(u))
    return u * scale, None if ok else f"rootfinder: {st.get('return_status', 'failed')}", iters


def design(prob: CycleProblem, lam0: float, start: float, max_iter: int = 50) -> CycleOutcome:
    history: list = []
    run, failed = start_cycle(prob, lam0, start, history)
    if failed:
        return failed
    scale = np.array([lam0, start, run.t_power, run.t_return])
    G = residual_function(prob, True, scale)
    u, failure, iters = _solve(prob, G, np.ones(4), scale, history, lam0, start, True, max_iter)
    if u is None:
        return CycleOutcome(lam0, start, prob.x_l, iters, history, failure, Cause.SOLVER_FAILURE)
    lam, k, T1, T2 = (float(v) for v in u)
    history.append(CycleIterate(lam, k, prob.x_l, math.nan, math.nan))
    if not (k >= 0 and prob.p.lam_min <= lam <= prob.p.lam_max and T1 > 0 and T2 > 0):
        failure = failure or (f"the root lies outside the bounds (lam = {lam:.6g}, "
                              f"{prob.free} = {k:.6g}, T_1 = {T1:.3g} s, T_2 = {T2:.3g} s)")
        cause = Cause.FREE_KEY_OUT_OF_BOUNDS if k < 0 else Cause.NO_PERIODIC_ORBIT
        return CycleOutcome(lam0 if not lam > 0 else lam, start if k < 0 else k, prob.x_l, iters,
                            history, failure, cause, info={"T_1": T1, "T_2": T2})
    return CycleOutcome(lam, k, prob.x_l, iters, history, failure,
                        Cause.SOLVER_FAILURE if failure else None, info={"T_1": T1, "T_2": T2})


def operating_point(prob: CycleProblem, lam: float, x_l0: float,
                    max_iter: int = 50) -> CycleOutcome:
    history: list = []
    prob.lam = lam
    run, err = try_run(prob, lam, None, x_l0)
    if err:
        return CycleOutcome(lam, None, x_l0, 0, history, f"at the start: {err.reason}", err.cause)
    history.append(CycleIterate(lam, None, x_l0, run.x_r, run.x_l_next))
    scale = np.array([prob.p.x_m, prob.p.x_m, run.t_power, run.t_return])
    G = residual_function(prob, False, scale)
    u0 = np.array([x_l0, run.x_r, run.t_power, run.t_return]) / scale
    u, failure, iters = _solve(prob, G, u0, scale, history, lam, None, False, max_iter)
    if u is None:
        return CycleOutcome(lam, None, x_l0, iters, history, failure, Cause.SOLVER_FAILURE)
    x_l, x_r = float(u[0]), float(u[1])
    history.append(CycleIterate(lam, None, x_l, x_r, math.nan))
    if not -prob.p.x_m < x_l < x_r:
        return CycleOutcome(lam, None, x_l0, iters, history, failure or
                            f"the root x_L = {x_l:.6g} m lies outside (-x_m, x_R)",
                            Cause.NO_PERIODIC_ORBIT)
    return CycleOutcome(lam, None, x_l, iters, history, failure,
                        Cause.SOLVER_FAILURE if failure else None,
                        info={"T_1": float(u[2]), "T_2": float(u[3])})
