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

from ..cycle import CycleFailure, CycleIterate, _check_damping
from ..params import EngineParams, kick_head, kick_index
from ..results import Cause
from .base import CycleOutcome, CycleProblem

RTOL, ATOL = 1e-12, 1e-15


class _Failed(Exception):
    pass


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


def _turn(rhs, x0: float, direction: float, t_span: float) -> tuple[float, float]:
    ev = lambda t, y: y[1]
    ev.terminal, ev.direction = True, -direction
    r = solve_ivp(rhs, (0.0, t_span), [x0, 0.0], method="DOP853", rtol=RTOL, atol=ATOL,
                  events=ev)
    if r.status != 1 or not len(r.t_events[0]):
        raise _Failed(f"no turning point within {t_span} s ({r.message})")
    return float(r.y_events[0][0][0]), float(r.t_events[0][0])


def cycle(p: EngineParams, lam: float, x_l: float) -> tuple[float, float]:
    """``(x_R, x_L')`` of one cycle from rest at ``x_l``."""
    power, back = _forces(p, lam, x_l)
    if power(0, [x_l, 0.0])[1] <= 0:
        raise _Failed("no power stroke")
    span = 1e3 * math.sqrt(p.m_s * p.x_m / (p.area * p.p_r))
    # an overdamped stroke creeps for minutes of DOP853 steps: refuse it first
    _check_damping(lambda x: power(0, [x, 0.0])[1] * p.m_s, p, x_l, kick_head(p), "power")
    x_r, _ = _turn(power, x_l, 1.0, span)
    if back(0, [x_r, 0.0])[1] >= 0:
        raise _Failed("sticks at x_R")
    _check_damping(lambda x: back(0, [x, 0.0])[1] * p.m_s, p, x_r, -p.x_m, "return")
    x_next, _ = _turn(back, x_r, -1.0, span)
    return x_r, x_next


def _solve(fun, u0, prob):
    calls = [0]

    def counted(u):
        calls[0] += 1
        prob.n_sim += 1
        try:
            return fun(u)
        except (_Failed, CycleFailure, ValueError, ZeroDivisionError, OverflowError) as exc:
            counted.last = str(exc)
            return np.full(len(u0), 1e3)       # hybr backs off from a failed point
    counted.last = None
    sol = root(counted, u0, method="hybr", options={"xtol": 1e-13})
    return sol, counted.last


def design(prob: CycleProblem, lam0: float, start: float) -> CycleOutcome:
    hist: list = []

    def fun(u):
        lam, k = u[0] * lam0, u[1] * start
        x_r, x_n = cycle(prob.params(k), lam, prob.x_l)
        hist.append(CycleIterate(float(lam), float(k), prob.x_l, x_r, x_n))
        return np.array([x_r - prob.x_r, x_n - prob.x_l]) / prob.p.x_s

    def fun_checked(u):
        if u[0] * lam0 <= 0 or u[1] * start < 0:
            raise _Failed("an unknown left its bounds")
        return fun(u)
    sol, last = _solve(fun_checked, np.array([1.0, 1.0]), prob)
    lam, k = float(sol.x[0] * lam0), float(sol.x[1] * start)
    failure = None if sol.success else f"scipy.optimize.root: {' '.join(sol.message.split())}" + \
        (f" (last failed cycle: {last})" if last else "")
    return CycleOutcome(lam, k, prob.x_l, int(sol.nfev), hist, failure,
                        None if sol.success else Cause.SOLVER_FAILURE,
                        info={"nfev": int(sol.nfev), "status": int(sol.status)})


def operating_point(prob: CycleProblem, lam: float, x_l0: float) -> CycleOutcome:
    hist: list = []
    s = prob.p.x_m

    def fun(u):
        x = u[0] * s
        x_r, x_n = cycle(prob.p, lam, x)
        hist.append(CycleIterate(float(lam), None, float(x), x_r, x_n))
        return np.array([(x_n - x) / s])
    sol, last = _solve(fun, np.array([x_l0 / s]), prob)
    failure = None if sol.success else f"scipy.optimize.root: {' '.join(sol.message.split())}"
    return CycleOutcome(lam, None, float(sol.x[0] * s), int(sol.nfev), hist, failure,
                        None if sol.success else Cause.SOLVER_FAILURE,
                        info={"nfev": int(sol.nfev), "status": int(sol.status)})
