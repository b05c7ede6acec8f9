"""Newton on the cycle's residuals with the Jacobian from CVODES forward sensitivities.

Design: unknowns ``(lam, free key)``, residual ``(x_R - x_R_target, x_L' - x_L)``;
the Jacobian's columns are the sensitivities of ``x_R`` and ``x_L'`` with
respect to ``lam`` and the free key, carried through both strokes.
Operating point: unknown ``x_L``, residual ``x_L' - x_L``, derivative
``mu - 1``. Safeguards: ``lam`` kept in ``[lam_min, lam_max]``, the free key
above a tenth of its value per step (its rule is ``> 0`` or ``>= 0``; it is
declared driven to its bound only after steps that aim at or below 0), ``x_L``
between the left head and ``x_R``; a step whose cycle fails or whose residual
does not fall is halved.
"""
from __future__ import annotations

import math

import numpy as np

from ..results import Cause
from ..cycle import run_steps
from .base import NEAR_HEAD, CycleOutcome, CycleProblem, max_abs, record, try_run, try_steps

#: Halvings of a step before the line search gives up.
_MAX_HALVINGS = 10
#: Successive steps cut short by a bound before the root is declared outside it.
_MAX_AT_BOUND = 4
#: A residual within tol but above this fraction of it takes one more (unevaluated) Newton
#: step, free with the Jacobian at hand: the re-check integrates the cycle with other steps
#: and can put a residual that close to tol just over it.
_NEAR_TOL = 0.1
#: The sensitivities each problem's Jacobian needs (fewer directions integrate faster).
_DESIGN, _OPERATING = ("lam", "free"), ("x_l",)


def _last_step(norm: float, prev: float, tol: float) -> bool:
    """Whether the full Newton step from a residual ``norm`` (previous ``prev``) is
    the last: in the quadratic regime the next residual is about ``norm^3 / prev^2``;
    when that is far below ``tol`` the step is taken without simulating its cycle,
    which the dispatcher's re-check simulates anyway (and judges)."""
    return math.isfinite(prev) and norm < 0.1 * prev and norm ** 3 <= 0.1 * tol * prev ** 2


def design(prob: CycleProblem, lam0: float, start: float, max_iter: int = 40) -> CycleOutcome:
    """Solve the design problem from ``(lam0, start)``."""
    return run_steps(design_steps(prob, lam0, start, max_iter))


def design_steps(prob: CycleProblem, lam0: float, start: float, max_iter: int = 40):
    """:func:`design` as a generator of integration requests (``cycle.cycle_steps``), so
    that many designs can be iterated in lock-step (:mod:`linear_engine.cycle_batch`)."""
    p = prob.p
    lam, k = lam0, start
    history: list = []
    run, err = yield from try_steps(prob, lam, k, directions=_DESIGN)
    record(history, lam, k, run, prob.x_l)
    if err:
        return CycleOutcome(lam, k, prob.x_l, 0, history, f"at the start: {err.reason}", err.cause)
    at_bound = {"lam": 0, "key": 0}
    prev = math.nan
    for it in range(1, max_iter + 1):
        r = np.array([run.x_r - prob.x_r, run.x_l_next - prob.x_l])
        J = np.array([run.dx_r[:2], run.dx_l_next[:2]])
        if max_abs(r) <= prob.tol:
            if max_abs(r) > _NEAR_TOL * prob.tol:
                step = np.linalg.lstsq(J, -r, rcond=None)[0]
                if np.all(np.isfinite(step)) and p.lam_min <= lam + step[0] <= p.lam_max \
                        and k + step[1] > 0:
                    lam, k = lam + step[0], k + step[1]
                    record(history, lam, k, None, prob.x_l)
                    return CycleOutcome(lam, k, prob.x_l, it, history,
                                        info={"last_step_unevaluated": True})
            return CycleOutcome(lam, k, prob.x_l, it - 1, history)
        try:
            step = -np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            return CycleOutcome(lam, k, prob.x_l, it, history, "singular Jacobian: the "
                                f"residuals do not depend on lam and {prob.free} here",
                                Cause.SOLVER_FAILURE)
        if not np.all(np.isfinite(step)):
            return CycleOutcome(lam, k, prob.x_l, it, history, "non-finite Newton step",
                                Cause.SOLVER_FAILURE)
        t, hit = 1.0, set()
        if lam + step[0] < p.lam_min or lam + step[0] > p.lam_max:
            bound = p.lam_min if step[0] < 0 else p.lam_max
            t = min(t, 0.9 * (bound - lam) / step[0]) if bound != lam else 0.0
            hit.add("lam")
        if k + step[1] < 0.1 * k:
            t = min(t, 0.9 * k / -step[1])
            if k + step[1] <= 0:
                # only a step that aims at or below 0 says the root may lie outside; one
                # that is merely cut to a tenth walks down to a small positive root
                hit.add("key")
        for name in at_bound:
            at_bound[name] = at_bound[name] + 1 if name in hit else 0
        if at_bound["key"] >= _MAX_AT_BOUND:
            return CycleOutcome(lam, k, prob.x_l, it, history,
                                f"the free key {prob.free} is driven to 0 (its bound): no "
                                f"periodic orbit with {prob.free} > 0 holds this stroke",
                                Cause.FREE_KEY_OUT_OF_BOUNDS)
        if at_bound["lam"] >= _MAX_AT_BOUND or t == 0.0:
            return CycleOutcome(lam, k, prob.x_l, it, history,
                                f"lam is driven to its bound ([{p.lam_min}, {p.lam_max}]): no "
                                "periodic orbit inside the bounds", Cause.NO_PERIODIC_ORBIT)
        norm = np.linalg.norm(r / p.x_s)
        if t == 1.0 and _last_step(norm, prev, prob.tol / p.x_s):
            lam, k = lam + step[0], k + step[1]
            record(history, lam, k, None, prob.x_l)
            return CycleOutcome(lam, k, prob.x_l, it, history, info={"last_step_unevaluated": True})
        best = accepted = None
        for _half in range(_MAX_HALVINGS):
            lt, kt = lam + t * step[0], k + t * step[1]
            trial, err = yield from try_steps(prob, lt, kt, directions=_DESIGN)
            record(history, lt, kt, trial, prob.x_l)
            if trial is not None:
                rt = np.array([trial.x_r - prob.x_r, trial.x_l_next - prob.x_l])
                nt = np.linalg.norm(rt / p.x_s)
                if best is None or nt < best[0]:
                    best = (nt, lt, kt, trial, t)
                if nt < (1 - 1e-4 * t) * norm or max_abs(rt) <= prob.tol:
                    accepted = (lt, kt, trial, t)
                    break
            t *= 0.5
        if accepted is None:
            if best is None:
                return CycleOutcome(lam, k, prob.x_l, it, history, "every shortened step "
                                    f"failed: {err.reason}", err.cause)
            if best[0] >= norm:
                return CycleOutcome(lam, k, prob.x_l, it, history,
                                    "the residual stopped falling at "
                                    f"{max_abs(r):.3g} m > tol = {prob.tol:g} m",
                                    Cause.TOL_NOT_RESOLVABLE if max_abs(r) <= 1e-9
                                    else Cause.DIVERGED)
            accepted = best[1:]
        lam, k, run, t = accepted
        # the quadratic prediction of _last_step holds only after a full Newton step
        prev = norm if t == 1.0 else math.nan
    return CycleOutcome(lam, k, prob.x_l, max_iter, history,
                        f"no convergence in {max_iter} Newton iterations", Cause.MAX_ITERATIONS)


def operating_point(prob: CycleProblem, lam: float, x_l0: float,
                    max_iter: int = 40) -> CycleOutcome:
    """Find ``x_L`` with ``x_L' = x_L`` at fixed ``lam`` and keys, from ``x_l0``."""
    p = prob.p
    x = x_l0
    prev = math.nan
    history: list = []
    run, err = try_run(prob, lam, None, x, directions=_OPERATING)
    record(history, lam, None, run, x)
    if err:
        return CycleOutcome(lam, None, x, 0, history, f"at the start: {err.reason}", err.cause)
    for it in range(1, max_iter + 1):
        g = run.x_l_next - x
        dg = run.mu - 1.0
        if abs(g) <= prob.tol:
            if abs(g) > _NEAR_TOL * prob.tol and dg != 0 and math.isfinite(dg):
                record(history, lam, None, None, x - g / dg)
                return CycleOutcome(lam, None, x - g / dg, it, history,
                                    info={"mu": run.mu, "last_step_unevaluated": True})
            return CycleOutcome(lam, None, x, it - 1, history, info={"mu": run.mu})
        if dg == 0 or not math.isfinite(dg):
            return CycleOutcome(lam, None, x, it, history, "mu = 1: the return map is flat "
                                "here; Newton has no step", Cause.SOLVER_FAILURE)
        step = -g / dg
        lo = -p.x_m + 0.1 * (p.x_m + x)           # at most 90% of the way to the left head
        hi = x + 0.9 * (run.x_r - x)              # and to the right turning point
        t = 1.0
        if x + step < lo:
            t = (lo - x) / step
        elif x + step > hi:
            t = (hi - x) / step
        if t == 1.0 and _last_step(abs(g), prev, prob.tol):
            record(history, lam, None, None, x + step)
            return CycleOutcome(lam, None, x + step, it, history, info={"mu": run.mu,
                                "last_step_unevaluated": True})
        best = None
        for _half in range(_MAX_HALVINGS):
            xt = x + t * step
            trial, err = try_run(prob, lam, None, xt, directions=_OPERATING)
            record(history, lam, None, trial, xt)
            if trial is not None:
                gt = trial.x_l_next - xt
                if best is None or abs(gt) < best[0]:
                    best = (abs(gt), xt, trial, t)
                if abs(gt) < (1 - 1e-4 * t) * abs(g) or abs(gt) <= prob.tol:
                    break
            t *= 0.5
        if best is None:
            return CycleOutcome(lam, None, x, it, history, f"every shortened step failed: "
                                f"{err.reason}", err.cause)
        if best[0] >= abs(g):
            return CycleOutcome(lam, None, x, it, history, "the drift stopped falling at "
                                f"{abs(g):.3g} m > tol = {prob.tol:g} m",
                                Cause.TOL_NOT_RESOLVABLE if abs(g) <= 1e-9 else Cause.DIVERGED)
        _, x, run, t = best
        prev = abs(g) if t == 1.0 else math.nan      # as in the design's loop
        if x + p.x_m < NEAR_HEAD * p.x_m:
            # the drift shrinks only because the stroke does: no fixed point on this side
            return CycleOutcome(lam, None, x, it, history, "Newton runs into the left head "
                                f"(x_L = {x:.9g} m, within {NEAR_HEAD:g} x_m of -x_m): the drift "
                                "keeps its sign down to the head, so no operating point lies "
                                "that way; start nearer x_R (x_l0)", Cause.INTO_HEAD)
    return CycleOutcome(lam, None, x, max_iter, history,
                        f"no convergence in {max_iter} Newton iterations", Cause.MAX_ITERATIONS)
