"""What a stroke can resolve in double precision, decided without integrating.

A turn within ``HEAD_GAP x_m`` of the kickback head, a start that close to
the left head, and a load that overdamps the stroke (it creeps to its rest
point and never turns) are reported as such (:class:`IntegrationError` with
``x_limit``), not integrated. Nothing here needs CasADi: the forces are the
closed-form ones of :mod:`linear_engine.reference`.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from . import reference
from .params import EngineParams, ParameterError, kick_head, kick_index

__all__ = ["HEAD_GAP", "SimulationError", "IntegrationError", "check_resolvable", "free_stroke_reaches_head",
           "free_work", "head_error", "rest_point", "creep_error", "stiffness"]


#: A stroke whose piston comes closer than ``HEAD_GAP * x_m`` to the kickback
#: head ``x_m`` is reported as reaching the head (an IntegrationError with
#: ``reaches_head``) instead of being integrated: closer, a stroke costs ever
#: more time, its dx_max/dlam loses accuracy, and CVODES finally fails
#: (docs/numerics.md, "What the turning point's rules buy").
#: A turning point 1e-7 x_m (3 nm on the presets) from the head is a crash for
#: any real engine.
HEAD_GAP = 1e-7


class SimulationError(RuntimeError):
    """What the simulator cannot resolve: the base of :class:`IntegrationError` (a
    stroke) and :class:`~linear_engine.cycle.CycleFailure` (a cycle). ``str()`` of one
    is its whole message, one line."""


class IntegrationError(SimulationError):
    """CVODES failed on a stroke, or the stroke runs into the kickback head.

    Attributes
    ----------
    lam : float
        The bore scale of the failed stroke.
    reason : str
        CVODES's return flag (e.g. ``CV_TOO_MUCH_WORK``) or a description.
    reaches_head : bool
        True when the piston comes within ``HEAD_GAP * x_m`` of the kickback
        head: ``x_max`` is then ``x_m`` to within that (so ``x_max > x_s``
        whenever ``x_s`` is farther from the head), and ``lam`` is too small.
    x_limit : float or None
        The supremum of ``x`` over the stroke where it is known although the
        stroke has no resolvable turning point, m: ``x_m`` for a stroke into
        the head, the rest point for a stroke that the load overdamps (it
        creeps there and never turns). None otherwise.
    """

    def __init__(self, lam: float, reason: str, reaches_head: bool = False,
                 x_limit: float | None = None):
        self.lam, self.reason, self.reaches_head, self.x_limit = lam, reason, reaches_head, x_limit
        super().__init__(f"integration failed at lam = {lam!r}: {reason}")


def stiffness(p: EngineParams, lam: float, x: float) -> float:
    """``-dF/dx`` at ``x``, N/m (> 0: every position force is a power law that stiffens)."""
    push = reference.force(p, x, 0.0) + p.f_f            # left gas + heat, N
    kick = push - p.f_f - reference.force(p, x, lam)      # lam^2 A P_r, N
    # n_r / n is exactly 1 when n_r is unset: the same float as n (push/.. + kick/..)
    return float(p.n * (push / (p.x_m + x) + kick * (kick_index(p) / p.n) / (kick_head(p) - x)))


def check_resolvable(p: EngineParams, target: bool = False) -> None:
    """Raise ParameterError if the start (and with ``target`` the target ``x_s``)
    lies within ``HEAD_GAP x_m`` of a head, where a stroke cannot be resolved.

    Near the left head the push changes over ``x_m + x0``: with the start
    1e-8 x_m from it x_max was 3.4e-10 m off, 1e-9 x_m 4e-8 m, 1e-12 x_m
    1.4e-6 m (paper-eq3); at 1e-7 x_m still 8e-12 m. A target that close
    to the right head cannot be told from a crash.
    """
    gap = HEAD_GAP * p.x_m
    if p.x0 + p.x_m < gap:
        raise ParameterError("x0", p.x0, f"must lie more than {HEAD_GAP:g} x_m = {gap:.3g} m "
                             f"from the left head -x_m = {-p.x_m!r} m to be simulated (closer, "
                             "the integrator cannot resolve the start); raise x0")
    x_mr = kick_head(p)
    if target and x_mr - p.x_s < HEAD_GAP * x_mr:
        raise ParameterError("x_s", p.x_s, f"must lie more than {HEAD_GAP:g} x_mr = "
                             f"{HEAD_GAP * x_mr:.3g} m from the kickback head x_mr = {x_mr!r} m "
                             "(closer, a stroke to x_s cannot be told from one into the head); "
                             "lower x_s or raise x_mr (unset, x_mr is x_m)")


def free_stroke_reaches_head(p: EngineParams, lam: float) -> bool:
    """Whether the stroke without its load (``c_e = 0``) comes within ``HEAD_GAP x_m``
    of the kickback head, for a piston that moves (``F(x0) > 0``).

    ``W`` is concave with ``W(x0) = 0``, so the turning point lies beyond
    ``x_head`` exactly when ``W(x_head) > 0``. With a load the stroke is
    shorter: then this is only a bound.
    """
    x_head = kick_head(p) * (1.0 - HEAD_GAP)
    return p.x0 >= x_head or free_work(p, lam, x_head) > 0


def free_work(p: EngineParams, lam: float, x: float) -> float:
    """Work of the net force at rest from ``x0`` to ``x``, J (no load: closed form).

    ``int_a^b s^-n ds = a^(1-n) (-expm1((1-n) log(b/a))) / (n-1)`` keeps its
    accuracy for n near 1 and for ``a`` near 0 (a point near the head).
    nan if the parameters overflow.
    """
    n, n_r, x_mr = p.n, kick_index(p), kick_head(p)

    def power_integral(a, b, n):
        return a ** (1 - n) * -math.expm1((1 - n) * math.log(b / a)) / (n - 1)
    try:
        push = p.area * p.p_l * (p.x_m + p.p_l_at) ** n + p.q_in * (n - 1) * (p.x_m - p.x_s) ** (n - 1)
        kick = lam ** 2 * p.area * p.p_r * (x_mr - p.p_r_at) ** n_r
        return (push * power_integral(p.x_m + p.x0, p.x_m + x, n)
                - kick * power_integral(x_mr - x, x_mr - p.x0, n_r) - p.f_f * (x - p.x0))
    except (OverflowError, ZeroDivisionError, ValueError):
        return math.nan


def head_error(p: EngineParams, lam: float, detail: str = "") -> IntegrationError:
    x_mr = kick_head(p)
    gap = HEAD_GAP * x_mr
    name = "x_m" if p.x_mr is None else "x_mr"
    reason = (f"the piston reaches the kickback head {name} = {x_mr!r} m ({name} - x < "
              f"{HEAD_GAP:g} {name} = {gap:.3g} m, where x_max cannot be told from {name})"
              f"{detail}: lam is too small for these parameters; use a larger lam (to solve: raise lam_min)")
    if p.x_s >= x_mr - gap:
        reason += f"; x_s itself lies within {gap:.3g} m of {name}: lower x_s or raise {name}"
    return IntegrationError(lam, reason, reaches_head=True, x_limit=x_mr)


#: With ``c_e`` above this fraction of the critical load at the rest point,
#: a failure near that point is reported as the stroke settling there: just
#: below critical the first turn lies within round-off of the rest point, and
#: the turn cannot be found
#: (docs/numerics.md, "What the turning point's rules buy").
NEAR_CRITICAL = 0.9


def rest_point(p: EngineParams, lam: float) -> tuple[float, float, float, float] | None:
    """``(x_eq, r_fast, c_e, c_crit)`` of the rest point ``x_eq`` (``F(x_eq, 0) = 0``)
    for a loaded stroke (None if ``c_e = 0``).

    Linearized there, ``m_s e'' + c_e e' + k e = 0`` with ``k = -dF/dx``; it is
    overdamped when ``c_e >= c_crit = 2 sqrt(k m_s)``, with decay rates
    ``r_fast > r_slow > 0`` (``r_fast`` is nan when underdamped). A piston
    that comes near ``x_eq`` from below with ``v <= r_fast (x_eq - x)`` then
    creeps to it and never stops (a turning point at t = infinity): see
    :func:`linear_engine.stroke.simulate`.
    """
    c = p.c_e + p.c_f               # the velocity-proportional forces damp alike
    if c <= 0:
        return None

    def g(x):                       # F(x0) > 0, F -> -inf at x_mr
        return reference.force(p, x, lam)
    lo, hi, x_mr = p.x0, None, kick_head(p)
    for k in range(1, 61):
        b = x_mr - (x_mr - p.x0) * 2.0 ** -k
        if b >= x_mr:               # no rest point short of the head in double precision
            break
        if g(b) < 0:
            hi = b
            break
        lo = b
    if hi is None:
        return None
    x_eq = brentq(g, lo, hi, xtol=1e-15 * p.x_m, rtol=4 * np.finfo(float).eps)
    c_crit = 2.0 * math.sqrt(stiffness(p, lam, x_eq) * p.m_s)
    r_fast = (c + math.sqrt(c ** 2 - c_crit ** 2)) / (2.0 * p.m_s) \
        if c >= c_crit else math.nan
    return x_eq, r_fast, c, c_crit


def creep_error(p: EngineParams, lam: float, rest, detail: str = "") -> IntegrationError:
    x_eq, _, c, c_crit = rest
    how = "overdamps it" if c >= c_crit else "damps it almost critically"
    load = f"c_e = {p.c_e!r} N s/m" if p.c_f == 0 else \
        f"c_e + c_f = {p.c_e!r} + {p.c_f!r} N s/m"
    reason = (f"the stroke has no resolvable turning point: the load {load} "
              f"{how} (critical 2 sqrt(k m_s) = {c_crit:.4g} N s/m at its rest point "
              f"x = {x_eq:.9g} m, which the piston settles at without a turn that can be "
              f"told from it){detail}; lower c_e or raise m_s")
    return IntegrationError(lam, reason, x_limit=x_eq)


