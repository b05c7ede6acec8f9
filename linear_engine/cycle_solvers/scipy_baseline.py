"""The baseline a user writes by hand: ``scipy.optimize.root(method="hybr")`` with a
finite-difference Jacobian on two ``solve_ivp`` strokes ended by events.

It shares nothing with the library's CasADi path: the forces are written out
here in NumPy (docs/cycle.md) and each stroke is one DOP853 integration with
a terminal event at ``v = 0``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from ..cycle import CycleFailure, CycleIterate, check_damping
from ..limits import HEAD_GAP
from ..params import EngineParams, ParameterError, kick_head, kick_index
from ..results import Cause
from .base import EDGE_CAUSES, MAX_EDGE_FAILURES, NEAR_HEAD, CycleOutcome, CycleProblem

RTOL, ATOL = 1e-12, 1e-15


class _Failed(Exception):
    """A cycle of the baseline that cannot be completed, with its cause (None: unknown)."""

    def __init__(self, reason: str, cause: Cause | None = None):
        super().__init__(reason)
        self.cause = cause


def _forces(p: EngineParams, lam: float, x_l: float):
    A = math.pi * p.b_l ** 2 / 4
    x_m, n, x_mr, n_r = p.x_m, p.n, kick_head(p), kick_index(p)
    cl = A * p.p_l * (x_m + p.p_l_at) ** n
    ck = lam ** 2 * A * p.p_r * (x_mr - p.p_r_at) ** n_r
    ch = p.q_in * (n - 1) * (x_m + x_l) ** (n - 1)
    c = p.c_e + p.c_f

    def power(t, y):
        x, v = y
        return [v, (cl / (x_m + x) ** n + ch / (x_m + x) ** n - ck / (x_mr - x) ** n_r
                    - p.f_f - c * v) / p.m_s]

    def back(t, y):
        x, v = y
        return [v, (cl / (x_m + x) ** n - ck / (x_mr - x) ** n_r + p.f_f - c * v) / p.m_s]
    return power, back


def _turn(rhs, x0: float, direction: float, t_span: float, x_head: float) -> tuple[float, float]:
    """The turning point and time of a stroke from rest at ``x0``; a stroke that passes
    ``x_head`` (``HEAD_GAP`` short of its head) is stopped there: nearer the head
    DOP853's steps shrink without end."""
    ev = lambda t, y: y[1]
    ev.terminal, ev.direction = True, -direction
    head = lambda t, y: y[0] - x_head
    head.terminal, head.direction = True, direction
    r = solve_ivp(rhs, (0.0, t_span), [x0, 0.0], method="DOP853", rtol=RTOL, atol=ATOL,
                  events=[ev, head])
    if r.status == 1 and len(r.t_events[1]):
        raise _Failed(f"the {'power' if direction > 0 else 'return'} stroke runs into the "
                      + ("kickback head (closer than HEAD_GAP x_mr)" if direction > 0 else
                         "left head (closer than HEAD_GAP x_m)"), Cause.INTO_HEAD)
    if r.status != 1 or not len(r.t_events[0]):
        raise _Failed(f"no turning point within {t_span} s ({r.message})")
    return float(r.y_events[0][0][0]), float(r.t_events[0][0])


def cycle(p: EngineParams, lam: float, x_l: float) -> tuple[float, float]:
    """``(x_R, x_L')`` of one cycle from rest at ``x_l``; ``_Failed`` (with its cause)
    where it sticks, runs into a head or has no turning point."""
    x_head_l, x_head_r = -p.x_m * (1 - HEAD_GAP), kick_head(p) * (1 - HEAD_GAP)
    if not x_head_l < x_l < x_head_r:
        raise _Failed(f"x_L = {x_l!r} m lies closer than HEAD_GAP x_m to a head",
                      Cause.INTO_HEAD)
    power, back = _forces(p, lam, x_l)
    if power(0, [x_l, 0.0])[1] <= 0:
        raise _Failed("no power stroke", Cause.STICKS)
    span = 1e3 * math.sqrt(p.m_s * p.x_m / (p.area * p.p_r))
    # an overdamped stroke creeps for minutes of DOP853 steps: refuse it first
    check_damping(lambda x: power(0, [x, 0.0])[1] * p.m_s, p, x_l, kick_head(p), "power")
    x_r, _ = _turn(power, x_l, 1.0, span, x_head_r)
    if back(0, [x_r, 0.0])[1] >= 0:
        raise _Failed("sticks at x_R", Cause.STICKS)
    check_damping(lambda x: back(0, [x, 0.0])[1] * p.m_s, p, x_r, -p.x_m, "return")
    x_next, _ = _turn(back, x_r, -1.0, span, x_head_l)
    return x_r, x_next


def _solve(fun, u0, prob):
    """``root`` on ``fun``; a failed cycle gives a large residual. Returns the solution
    and the last failure, ``(reason, cause)`` or None."""
    last, edge = [None], []

    def counted(u):
        if prob.free is None and len(edge) >= MAX_EDGE_FAILURES:
            # (as base.CycleProblem.at_edge): an operating point's search along the edge
            return np.full(len(u0), 1e3)
        prob.n_sim += 1
        try:
            return fun(u)
        except (_Failed, CycleFailure) as exc:
            last[0] = (str(exc), exc.cause)
            if exc.cause in EDGE_CAUSES:
                edge.append(exc)
        except ParameterError as exc:           # a trial value that breaks a key's rule
            last[0] = (f"a trial point is invalid: {exc}", Cause.FREE_KEY_OUT_OF_BOUNDS
                       if prob.free is not None and exc.key == prob.free else None)
        except (ValueError, ZeroDivisionError, OverflowError) as exc:
            last[0] = (str(exc), None)
        return np.full(len(u0), 1e3)            # hybr backs off from a failed point
    sol = root(counted, u0, method="hybr", options={"xtol": 1e-13})
    return sol, last[0]


def _failure(sol, last) -> tuple[str | None, Cause | None]:
    """The method's own reason and cause for an unsuccessful ``root`` (the dispatcher's
    diagnosis may decide otherwise)."""
    if sol.success:
        return None, None
    reason = f"scipy.optimize.root: {' '.join(sol.message.split())}"
    if last is None:
        return reason, Cause.SOLVER_FAILURE
    return f"{reason} (last failed cycle: {last[0]})", last[1] or Cause.SOLVER_FAILURE


def design(prob: CycleProblem, lam0: float, start: float) -> CycleOutcome:
    hist: list = []

    def fun(u):
        lam, k = u[0] * lam0, u[1] * start
        x_r, x_n = cycle(prob.params(k), lam, prob.x_l)
        hist.append(CycleIterate(float(lam), float(k), prob.x_l, x_r, x_n))
        return np.array([x_r - prob.x_r, x_n - prob.x_l]) / prob.p.x_s

    def fun_checked(u):
        # hybr has no bounds: a trial beyond one is a failed cycle, which it backs off from
        if u[1] * start < 0:
            raise _Failed(f"{prob.free} = {u[1] * start:.6g} left its bound 0",
                          Cause.FREE_KEY_OUT_OF_BOUNDS)
        if u[0] * lam0 <= 0:
            raise _Failed(f"lam = {u[0] * lam0:.6g} left its bound 0", Cause.NO_PERIODIC_ORBIT)
        return fun(u)
    sol, last = _solve(fun_checked, np.array([1.0, 1.0]), prob)
    lam, k = float(sol.x[0] * lam0), float(sol.x[1] * start)
    failure, cause = _failure(sol, last)
    return CycleOutcome(lam, k, prob.x_l, int(sol.nfev), hist, failure, cause,
                        info={"nfev": int(sol.nfev), "status": int(sol.status)})


def operating_point(prob: CycleProblem, lam: float, x_l0: float) -> CycleOutcome:
    hist: list = []
    s = prob.p.x_m

    def fun(u):
        x = u[0] * s
        if x <= -s * (1 - NEAR_HEAD):
            # hybr has no bounds: a trial at the head is a failed cycle, which it backs off from
            raise _Failed(f"x_L = {x:.9g} m lies within {NEAR_HEAD:g} x_m of the left head",
                          Cause.INTO_HEAD)
        x_r, x_n = cycle(prob.p, lam, x)
        hist.append(CycleIterate(float(lam), None, float(x), x_r, x_n))
        return np.array([(x_n - x) / s])
    sol, last = _solve(fun, np.array([x_l0 / s]), prob)
    failure, cause = _failure(sol, last)
    return CycleOutcome(lam, None, float(sol.x[0] * s), int(sol.nfev), hist, failure, cause,
                        info={"nfev": int(sol.nfev), "status": int(sol.status)})
