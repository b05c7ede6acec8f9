"""Method ``"scipy"``: what a user would write by hand with SciPy alone.

``x_max(lam)`` comes from :func:`scipy.integrate.solve_ivp` (DOP853) with a
terminal event on ``v = 0`` falling through zero, the force of
Eq. 3 written out in scalar Python (the generator load ``-c_e v``, the
viscous friction ``-c_f v``, the kickback head ``x_mr`` and exponent ``n_r``
included, so ``c_e > 0`` works here); the root of ``x_max(lam) - x_s`` on
``[lam_min, lam_max]`` comes from :func:`scipy.optimize.brentq`. Nothing here
uses CasADi: it is the baseline the CasADi methods are compared against
(benchmarks time :func:`x_max_scipy`).

``brentq`` brackets, so ``lam0`` is not used. It stops on its own ``xtol`` /
``rtol`` in ``lam``, not on ``|x_max - x_s| <= tol``: the tolerances default
to tight values (``xtol = 1e-14``, ``rtol = 4 eps``) so that the ``lam`` it
returns meets any ``tol`` the integrator can resolve; ``solve`` re-checks it.
Every ``lam`` brentq evaluates is one iterate of the history; every
``solve_ivp`` call counts in ``n_sim`` (as ``Outcome.n_sim_extra``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .. import reference
from ..params import EngineParams, ParameterError, kick_head, kick_index
from ..limits import HEAD_GAP, IntegrationError, free_stroke_reaches_head, head_error
from ..results import Cause
from .base import Outcome, RootProblem, check_positive, check_int, record

__all__ = ["Options", "run", "x_max_scipy"]

#: Default relative tolerance of DOP853.
DEFAULT_RTOL = 1e-12
#: Default absolute tolerance on x, in units of x_m (the velocity gets the
#: same relative share of its own scale, see :func:`x_max_scipy`).
DEFAULT_ATOL_REL = 1e-14
#: Horizon of the first solve_ivp call, in free-flight times; later calls
#: continue from the end state over doubled horizons, at most this many times.
_HORIZON_FLIGHTS = 4.0
_MAX_CONTINUATIONS = 30
_EPS = float(np.finfo(float).eps)


def _scales(p: EngineParams, f0: float) -> tuple[float, float]:
    """Free-flight time (s) over the gap to the kickback head under ``F(x0)``, and a
    velocity scale (m/s)."""
    gap = kick_head(p) - p.x0
    t_ff = math.sqrt(2.0 * p.m_s * gap / f0)
    return t_ff, gap / t_ff


def _integrate(p: EngineParams, lam: float, rtol: float, atol: float | None
               ) -> tuple[float, float, int]:
    """``(x_max, t_turn, solve_ivp calls)`` of one stroke; see :func:`x_max_scipy`."""
    f0 = float(reference.force(p, p.x0, lam))
    if f0 <= 0.0:
        return p.x0, 0.0, 0                   # flat branch: the piston never moves right
    # The same limit as simulate (its HEAD_GAP): a stroke that comes that
    # close to the head is reported, not integrated (DOP853 would spend
    # seconds on it before it failed: docs/numerics.md, "The SciPy baseline").
    free_passes = free_stroke_reaches_head(p, lam)
    if free_passes and p.c_e == 0:
        raise head_error(p, lam)
    try:
        x_max, t_turn, calls = _integrate_moving(p, lam, rtol, atol, f0)
    except IntegrationError as exc:
        if free_passes:                       # with a load that did not stop it in time
            raise head_error(p, lam, f" ({exc.reason})") from None
        raise
    if x_max > kick_head(p) * (1.0 - HEAD_GAP):
        raise head_error(p, lam)
    return x_max, t_turn, calls


def _integrate_moving(p: EngineParams, lam: float, rtol: float, atol: float | None,
                      f0: float) -> tuple[float, float, int]:
    t_ff, v_scale = _scales(p, f0)
    atol_x = DEFAULT_ATOL_REL * p.x_m if atol is None else atol
    atol_v = atol_x * v_scale / p.x_m
    m_s = p.m_s

    # The right-hand side as a user would write it: scalar math on constants
    # computed once (reference.force validates its input on every call, a
    # large share of a stroke's time: docs/numerics.md, "The SciPy baseline").
    A, n, xm, xr, nr = p.area, p.n, p.x_m, kick_head(p), kick_index(p)
    c_left = A * p.p_l * (xm + p.p_l_at) ** n
    c_kick = lam ** 2 * A * p.p_r * (xr - p.p_r_at) ** nr
    c_heat = p.q_in * (n - 1) * (xm - p.x_s) ** (n - 1)
    f_f, c_v = p.f_f, p.c_e + p.c_f                 # the load and viscous friction, both ~ v

    # A trial stage of a step that is too long may lie beyond a head, where
    # the power laws are not real: evaluate it just inside the head instead.
    # The huge force there makes DOP853 reject that step and try a shorter
    # one (aborting instead lost strokes that turn near, not at, the head).
    x_lo, x_hi = -xm * (1.0 - _EPS), xr * (1.0 - _EPS)

    def rhs(t, z):
        x, v = min(max(z[0], x_lo), x_hi), z[1]
        force = (c_left + c_heat) / (xm + x) ** n - c_kick / (xr - x) ** nr - f_f - c_v * v
        return (v, force / m_s)

    def turn(t, z):
        return z[1]
    turn.terminal, turn.direction = True, -1

    t0, z0, horizon, calls = 0.0, (p.x0, 0.0), _HORIZON_FLIGHTS * t_ff, 0
    for _ in range(_MAX_CONTINUATIONS):
        calls += 1
        sol = solve_ivp(rhs, (t0, t0 + horizon), z0, method="DOP853", rtol=rtol,
                        atol=(atol_x, atol_v), events=turn)
        if np.max(sol.y[0]) > xr * (1.0 - HEAD_GAP):
            raise head_error(p, lam)          # an accepted step that close to the head
        if sol.status == 1 and sol.t_events[0].size:
            return float(sol.y_events[0][0][0]), float(sol.t_events[0][0]), calls
        if sol.status != 0:
            raise IntegrationError(lam, f"solve_ivp (DOP853) failed: {sol.message}")
        t0, z0, horizon = float(sol.t[-1]), tuple(sol.y[:, -1]), 2.0 * horizon
    raise IntegrationError(lam, "solve_ivp found no turning point (v stayed > 0)")


def x_max_scipy(p: EngineParams, lam: float, rtol: float = DEFAULT_RTOL,
                atol: float | None = None) -> tuple[float, float]:
    """Turning point and stroke time by SciPy DOP853 with a terminal ``v = 0`` event.

    Parameters
    ----------
    p : EngineParams
        Any parameter set (``c_e > 0`` included).
    lam : float
        Bore scale, dimensionless, ``> 0``.
    rtol : float
        DOP853 relative tolerance.
    atol : float, optional
        Absolute tolerance on ``x``, m; default ``1e-14 x_m``. The velocity
        gets ``atol`` times ``v_scale / x_m``, with ``v_scale`` the gap to the
        right head over a free-flight time. For the defaults' accuracy see
        docs/numerics.md, "The SciPy baseline".

    Returns
    -------
    x_max : float
        m; ``x0`` when ``F(x0) <= 0`` (no integration then).
    t_turn : float
        s; ``0.0`` on that flat branch.

    Raises
    ------
    IntegrationError
        When solve_ivp fails or steps beyond a head.
    ParameterError
        On a bad ``lam``, ``rtol`` or ``atol``.
    """
    check_positive("lam", lam)
    check_positive("rtol", rtol)
    if atol is not None:
        check_positive("atol", atol)
    x, t, _ = _integrate(p, float(lam), rtol, atol)
    return x, t


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the SciPy baseline.

    Attributes
    ----------
    rtol : float
        DOP853 relative tolerance (default 1e-12).
    atol : float or None
        DOP853 absolute tolerance on ``x``, m (default None: ``1e-14 x_m``).
    xtol : float
        brentq absolute tolerance on ``lam`` (default 1e-14).
    lam_rtol : float
        brentq relative tolerance on ``lam`` (default ``4 eps``, its minimum).
    max_iter : int
        Most brentq iterations (default 100).
    """

    rtol: float = DEFAULT_RTOL
    atol: float | None = None
    xtol: float = 1e-14
    lam_rtol: float = 4 * _EPS
    max_iter: int = 100

    def __post_init__(self):
        check_positive("rtol", self.rtol)
        if self.atol is not None:
            check_positive("atol", self.atol)
        check_positive("xtol", self.xtol)
        check_positive("lam_rtol", self.lam_rtol)
        if self.lam_rtol < 4 * _EPS:
            raise ParameterError("lam_rtol", self.lam_rtol,
                                 f"must be >= 4 eps = {4 * _EPS:.3g} (brentq's minimum)")
        check_int("max_iter", self.max_iter)


def run(prob: RootProblem, opts: Options) -> Outcome:
    """brentq on ``x_max_scipy(lam) - x_s`` over ``[lam_min, lam_max]`` (``lam0`` unused)."""
    p = prob.p
    history: list = []
    calls = [0]

    def resid(lam: float) -> float:
        try:
            x, _, n = _integrate(p, float(lam), opts.rtol, opts.atol)
        except IntegrationError as exc:
            # x_max = x_mr to within HEAD_GAP x_mr: beyond x_s (as RootProblem.x_max).
            if not (exc.reaches_head and p.x_s < kick_head(p) * (1.0 - HEAD_GAP)):
                raise
            x, n = exc.x_limit, 0
        calls[0] += n
        record(history, lam, x)
        return x - p.x_s

    lo, hi = p.lam_min, p.lam_max
    r_lo, r_hi = resid(lo), resid(hi)
    info = {"integrator": "scipy DOP853", "rtol": opts.rtol}
    if r_lo == 0.0 or r_hi == 0.0:
        return Outcome(lo if r_lo == 0.0 else hi, 0, history, info=info, n_sim_extra=calls[0])
    if (r_lo > 0) == (r_hi > 0):
        side = "beyond lam_max" if r_lo > 0 else "below lam_min"
        return Outcome(math.nan, 0, history, info=info, n_sim_extra=calls[0],
                       cause=Cause.ROOT_OUTSIDE_BOUNDS, failure=f"root not bracketed in [lam_min, lam_max] = [{lo}, {hi}]: "
                               f"x_max - x_s = {r_lo:.3g} m at lam_min and {r_hi:.3g} m at "
                               f"lam_max have the same sign (the root lies {side})")
    # brentq evaluates the bounds again; the cache of recorded values avoids a second integration.
    known = {lo: r_lo, hi: r_hi}
    root, res = brentq(lambda lam: known[lam] if lam in known else resid(lam), lo, hi,
                       xtol=opts.xtol, rtol=opts.lam_rtol, maxiter=opts.max_iter,
                       full_output=True, disp=False)
    info["brentq_flag"] = res.flag
    info["function_calls"] = res.function_calls
    failure = None if res.converged else \
        f"brentq: {res.flag} after max_iter = {opts.max_iter} iterations"
    return Outcome(float(root), int(res.iterations), history, failure=failure, info=info,
                   n_sim_extra=calls[0], cause=failure and Cause.MAX_ITERATIONS)
