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

A segment spans a whole stroke in one integration, so its global error is
about ``rtol x_m`` times the stroke's steps' worth of accumulation: at the
cycle's default tolerances that is the size of ``tol`` itself, above the
rootfinder's ``abstol = tol / 10``, and the Newton line search then stalls
on the integrator's noise (where it stalls turns on the last bit of
``pow``). The segments therefore integrate at a tenth of the options'
tolerances (:func:`segment_options`). A rootfinder that still stops short
returns its point when its position residuals are within ``tol``, for the
re-check to judge; farther off it fails with the rootfinder's status in words.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import math

import casadi as ca
import numpy as np

from ..cycle import CycleIterate, cycle_integrators
from ..results import Cause
from ..statuses import rootfinder_status
from .base import NEAR_HEAD, CycleOutcome, CycleProblem, start_cycle, try_run

_NOM = [1.0, 1.0, 1.0]         # the integrators' sensitivity scales (unused: no directions)
#: The segments' integrator tolerances relative to the options' (see the module's docstring).
SEGMENT_TIGHTENING = 0.1
#: A rootfinder that stops with its turning points this many tol or fewer from the targets
#: hands its answer to the dispatcher's re-check.
_NEAR_ROOT = 100.0
#: Newton steps on the cycle's drift that polish an operating point's root at most.
_POLISH_STEPS = 2
#: An operating point's root whose cycle (integrated with events) turns farther than this
#: many tol from the root's x_R is a root of other segments (past a turning point).
_NOT_THIS_CYCLE = 1e3


def segment_options(options):
    """The options ``options`` with ``rtol`` and ``atol`` tightened for whole-stroke segments."""
    return dataclasses.replace(options, rtol=options.rtol * SEGMENT_TIGHTENING,
                               atol=options.atol * SEGMENT_TIGHTENING)


def _segment(prob: CycleProblem, phase: str, x0, lam, T, x_l, pv):
    """Scaled end state ``(x/x_m, v T/x_m)`` of one stroke from rest at ``x0`` over ``T``."""
    p = prob.p
    opts = segment_options(prob.options)
    I_end = cycle_integrators(phase, prob.free or "c_e", (), opts)[1].integrator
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


def _solve(prob, G, u0, scale, max_iter):
    """``(answer, failure, cause, iterations)`` of the rootfinder on ``G`` from ``u0``."""
    rf = ca.rootfinder("cycle_rf", "newton", G, {
        "abstol": 0.1 * prob.tol / prob.p.x_m, "abstolStep": 1e-16, "max_iter": max_iter,
        "error_on_fail": False})
    try:
        # a failed integration inside the rootfinder makes CasADi print the call's inputs
        # to stderr; the exception carries what a user needs
        with contextlib.redirect_stderr(io.StringIO()):
            u = np.array(rf(u0)).ravel()
    except RuntimeError as exc:
        return None, f"rootfinder failed: {str(exc).splitlines()[-1]}", Cause.SOLVER_FAILURE, 0
    st = rf.stats()
    iters = int(st.get("iter_count", 0))
    prob.n_sim += iters + 1            # each iteration: one integration of both segments
    if not np.all(np.isfinite(u)):
        return u * scale, "the rootfinder ended at a non-finite point", Cause.DIVERGED, iters
    if st.get("success", False):
        return u * scale, None, None, iters
    # positions are residuals 0 and 2, scaled by x_m; near the root the re-check judges:
    # a whole-stroke segment's error can keep the rootfinder from abstol, while the cycle
    # integrated with events (its drift) meets tol
    miss = float(np.max(np.abs(np.array(G(u)).ravel()[[0, 2]]))) * prob.p.x_m
    prob.n_sim += 1
    if miss <= _NEAR_ROOT * prob.tol:
        return u * scale, None, None, iters
    cause, sentence = rootfinder_status(st, max_iter)
    return u * scale, f"{sentence} (its turning points miss by {miss:.3g} m, tol " \
                      f"{prob.tol:g} m)", cause, iters


def design(prob: CycleProblem, lam0: float, start: float, max_iter: int = 50) -> CycleOutcome:
    history: list = []
    run, failed = start_cycle(prob, lam0, start, history)
    if failed:
        return failed
    scale = np.array([lam0, start, run.t_power, run.t_return])
    G = residual_function(prob, True, scale)
    u, failure, cause, iters = _solve(prob, G, np.ones(4), scale, max_iter)
    if u is None:
        return CycleOutcome(lam0, start, prob.x_l, iters, history, failure, cause)
    lam, k, T1, T2 = (float(v) for v in u)
    history.append(CycleIterate(lam, k, prob.x_l, math.nan, math.nan))
    if not (k >= 0 and prob.p.lam_min <= lam <= prob.p.lam_max and T1 > 0 and T2 > 0):
        failure = failure or (f"the root lies outside the bounds (lam = {lam:.6g}, "
                              f"{prob.free} = {k:.6g}, T_1 = {T1:.3g} s, T_2 = {T2:.3g} s)")
        cause = Cause.FREE_KEY_OUT_OF_BOUNDS if k < 0 else Cause.NO_PERIODIC_ORBIT
        return CycleOutcome(lam0 if not lam > 0 else lam, start if k < 0 else k, prob.x_l, iters,
                            history, failure, cause, info={"T_1": T1, "T_2": T2})
    return CycleOutcome(lam, k, prob.x_l, iters, history, failure, cause,
                        info={"T_1": T1, "T_2": T2})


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
    u, failure, cause, iters = _solve(prob, G, u0, scale, max_iter)
    if u is None:
        return CycleOutcome(lam, None, x_l0, iters, history, failure, cause)
    x_l, x_r = float(u[0]), float(u[1])
    history.append(CycleIterate(lam, None, x_l, x_r, math.nan))
    if not -prob.p.x_m * (1 - NEAR_HEAD) < x_l < x_r:
        at_head = -prob.p.x_m < x_l < x_r
        return CycleOutcome(lam, None, x_l0, iters, history, failure or
                            (f"the root x_L = {x_l:.6g} m lies within {NEAR_HEAD:g} x_m of the "
                             "left head (a head strike)" if at_head else
                             f"the root x_L = {x_l:.6g} m lies outside (-x_m, x_R)"),
                            Cause.INTO_HEAD if at_head else Cause.NO_PERIODIC_ORBIT)
    info = {"T_1": float(u[2]), "T_2": float(u[3])}
    if failure is None:
        # a segment over T_1 may pass its turning point and end at rest at a later one: a
        # root of G that is not the cycle from x_L, which the cycle's events show
        run, err = try_run(prob, lam, None, x_l, directions=("x_l",))
        if err or max(abs(run.x_r - x_r), abs(run.x_l_next - x_l)) > _NOT_THIS_CYCLE * prob.tol:
            return CycleOutcome(lam, None, x_l0, iters, history,
                                f"the rootfinder's root (x_L = {x_l:.9g} m, x_R = {x_r:.9g} m, "
                                f"T_1 = {info['T_1']:.4g} s, T_2 = {info['T_2']:.4g} s) is not "
                                "the cycle from its x_L, " + (
                                    f"which fails: {err.reason}" if err else
                                    f"which turns at x_R = {run.x_r:.9g} m after "
                                    f"{run.t_power:.4g} s and at x_L' = {run.x_l_next:.9g} m "
                                    f"after {run.t_return:.4g} s: its segments pass a turning "
                                    "point"), Cause.SOLVER_FAILURE, info=info)
        # the segments' error leaves the root a few tol off the cycle's fixed point: polish
        # at the decisive level, Newton steps on the cycle's drift with its mu
        info["polish_steps"] = 0
        while abs(run.x_l_next - x_l) > prob.tol and info["polish_steps"] < _POLISH_STEPS \
                and run.mu != 1.0:
            x_l -= (run.x_l_next - x_l) / (run.mu - 1.0)
            info["polish_steps"] += 1
            history.append(CycleIterate(lam, None, x_l, math.nan, math.nan))
            run, err = try_run(prob, lam, None, x_l, directions=("x_l",))
            if err:
                return CycleOutcome(lam, None, x_l0, iters, history, "the polish step's cycle "
                                    f"failed: {err.reason}", err.cause, info=info)
    return CycleOutcome(lam, None, x_l, iters, history, failure, cause, info=info)
