"""The exact reference of docs/reference.md, in NumPy/SciPy only.

With ``c_e = 0`` every force of the generalized Eq. 3 depends on ``x`` alone
and is a power law, so the work ``W(x; lam) = int_{x0}^{x} F dx'`` is closed
form. ``F`` strictly decreases in ``x``, so ``W`` is concave: when
``F(x0) > 0`` the turning point ``x_max`` is the unique root of ``W`` in
``(x0, x_m)``, otherwise the piston never moves (``x_max = x0``).

This module deliberately shares no code with :mod:`linear_engine.model`
(CasADi): it is the independent check of that path.

Numerics. The power-law integrals are written as ``expm1``/``log1p`` of the
*mean* of each force over ``[a, b]``, so they keep full relative accuracy
both for ``b -> a`` (tiny strokes) and near the heads (``b -> +-x_m``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .params import EngineParams, ParameterError

__all__ = ["force", "work", "work_terms", "lam_star", "moves", "x_max", "dx_max_dlam",
           "d2x_max_dlam2", "t_turn"]

# Largest k tried for the upper bracket x_m - (x_m - x0) 2^-k; beyond ~50 the
# point is within a few ulps of x_m and stops being distinct from it.
_MAX_BRACKET_HALVINGS = 60
# Gauss-Legendre orders tried (doubling) for t_turn; the integrand is smooth
# after the cosine substitution, so convergence is spectral.
_GL_ORDERS = (32, 64, 128, 256, 512, 1024)
# Strokes below this fraction of the distance to the nearer head use the
# Taylor form of h in t_turn; the series then converges like 1e-2^k.
_SHORT_STROKE = 1e-2
_SHORT_STROKE_TERMS = 12


# -- helpers -----------------------------------------------------------------
def _require_closed_form(p: EngineParams) -> None:
    if p.c_e > 0:
        raise ParameterError("c_e", p.c_e,
                             "must be 0: the closed form only holds for c_e = 0 "
                             "(with a generator load the force depends on v)")


def _check_x(p: EngineParams, x: np.ndarray) -> None:
    if not np.all((x > -p.x_m) & (x < p.x_m)):
        raise ValueError(f"x must lie strictly between the heads -x_m and x_m "
                         f"(x_m = {p.x_m!r}); got {x!r}")


def _log_ratio(delta, base, target):
    """``log(target / base)`` with ``target = base + delta`` (both > 0).

    ``log1p(delta/base)`` is exact for small ``delta``; ``log(target/base)``,
    with ``target`` formed directly by the caller, stays exact when the ratio
    nears 0 (a point near a head), where ``1 + delta/base`` would cancel.
    """
    r = delta / base
    small = np.abs(r) <= 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(small, np.log1p(np.where(small, r, 0.0)),
                        np.log(np.where(small, 1.0, target / base)))


def _mean_power(n, delta, base, target):
    """Mean of ``(base + s)^-n`` over ``s`` in ``[0, delta]``, times ``base^n``.

    That is ``(1 - (target/base)^(1-n)) / ((n - 1) delta/base)``, written with
    ``expm1`` so that it tends to 1 without cancellation as ``delta -> 0``.
    """
    r = delta / base
    lr = _log_ratio(delta, base, target)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = -np.expm1((1.0 - n) * lr) / ((n - 1.0) * r)
    return np.where(r == 0.0, 1.0, m)


def _mean_terms(p: EngineParams, a, b):
    """Mean over ``[a, b]`` of each position-only force (kick at ``lam = 1``), N.

    Returns ``(left, heat, kick)``, each positive; ``b < a`` is allowed (the
    mean over the reversed interval is the same number).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = p.n
    # The left and heat terms share the profile (x_m + x)^-n.
    mp = _mean_power(n, b - a, p.x_m + a, p.x_m + b) * (p.x_m + a) ** (-n)
    # The kickback profile (x_m - x)^-n: same form with x -> -x.
    mm = _mean_power(n, a - b, p.x_m - a, p.x_m - b) * (p.x_m - a) ** (-n)
    left = p.area * p.p_l * (p.x_m + p.p_l_at) ** n * mp
    heat = p.q_in * (n - 1.0) * (p.x_m - p.x_s) ** (n - 1.0) * mp
    kick = p.area * p.p_r * (p.x_m - p.p_r_at) ** n * mm
    return left, heat, kick


def _mean_force(p: EngineParams, a, b, lam):
    """Mean net force over ``[a, b]`` for ``c_e = 0``, N (``F(a)`` when ``b = a``)."""
    left, heat, kick = _mean_terms(p, a, b)
    return left + heat - lam ** 2 * kick - p.f_f


def _scalar(value):
    value = np.asarray(value)
    return float(value) if value.ndim == 0 else value


# -- public functions ----------------------------------------------------------
def force(p: EngineParams, x, lam: float, v=0.0):
    """Net force on the translator along +x during the left-to-right stroke.

    Parameters
    ----------
    p : EngineParams
        Parameter set (any ``c_e`` is accepted here).
    x : float or array_like
        Position, m; ``-x_m < x < x_m``.
    lam : float
        Bore scale ``b_r / b_l``, dimensionless.
    v : float or array_like, optional
        Velocity, m/s (only the generator load ``c_e v`` uses it).

    Returns
    -------
    float or ndarray
        ``F = A P_l(x) - lam^2 A P_r(x) + H(x) - f_f - c_e v``, N.
    """
    x = np.asarray(x, dtype=float)
    _check_x(p, x)
    n, A = p.n, p.area
    left = A * p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** n
    kick = A * p.p_r * ((p.x_m - p.p_r_at) / (p.x_m - x)) ** n
    heat = p.q_in * (n - 1.0) * (p.x_m - p.x_s) ** (n - 1.0) / (p.x_m + x) ** n
    return _scalar(left - lam ** 2 * kick + heat - p.f_f - p.c_e * np.asarray(v, dtype=float))


def work_terms(p: EngineParams, x) -> dict:
    """The pieces of ``W(x; lam) = int_{x0}^{x} F dx'`` (closed form, ``c_e = 0``).

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.
    x : float or array_like
        End of the stroke, m; ``-x_m < x < x_m``.

    Returns
    -------
    dict
        ``left`` (left gas), ``heat`` (heat term H), ``kick`` (kickback gas at
        ``lam = 1``, a positive number to be multiplied by ``lam^2`` and
        subtracted) and ``friction`` (``f_f (x - x0)``), each in J, so that
        ``W = left + heat - lam^2 kick - friction``.

    Raises
    ------
    ValueError
        If ``p.c_e > 0`` or ``x`` is outside ``(-x_m, x_m)``.
    """
    _require_closed_form(p)
    x = np.asarray(x, dtype=float)
    _check_x(p, x)
    d = x - p.x0
    left, heat, kick = _mean_terms(p, p.x0, x)
    return {"left": _scalar(left * d), "heat": _scalar(heat * d), "kick": _scalar(kick * d),
            "friction": _scalar(p.f_f * d)}


def work(p: EngineParams, x, lam: float):
    """Work of the net force from ``x0`` to ``x``, ``W(x; lam)``, J (``c_e = 0``).

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.
    x : float or array_like
        End of the stroke, m; ``-x_m < x < x_m``.
    lam : float
        Bore scale, dimensionless.

    Returns
    -------
    float or ndarray
        ``W``, J; the kinetic energy ``m_s v^2 / 2`` at ``x`` while ``W > 0``.
    """
    _require_closed_form(p)
    x = np.asarray(x, dtype=float)
    _check_x(p, x)
    return _scalar(_mean_force(p, p.x0, x, lam) * (x - p.x0))


def lam_star(p: EngineParams) -> float:
    """The bore scale whose stroke turns exactly at ``x_s`` (closed form).

    ``lam*^2 = (W_left + W_heat - f_f (x_s - x0)) / W_kick(lam = 1)`` over
    ``[x0, x_s]`` (docs/reference.md).

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.

    Returns
    -------
    float
        ``lam* > 0``, dimensionless.

    Raises
    ------
    ValueError
        If ``p.c_e > 0``, or if friction eats all the driving work so that no
        positive ``lam`` reaches ``x_s``.
    """
    _require_closed_form(p)
    # Ratio of mean forces = ratio of works: the common factor (x_s - x0) cancels.
    left, heat, kick = _mean_terms(p, p.x0, p.x_s)
    drive = float(left + heat - p.f_f)
    if drive <= 0.0:
        raise ValueError(
            f"no lam > 0 reaches x_s = {p.x_s!r}: the left gas and heat work over "
            f"[x0, x_s] does not exceed the friction work (f_f = {p.f_f!r} N); "
            f"even lam -> 0 stops short")
    return math.sqrt(drive / float(kick))


def moves(p: EngineParams, lam: float) -> bool:
    """Whether the piston starts moving right: ``F(x0) > 0`` at rest.

    Parameters
    ----------
    p : EngineParams
        Parameter set. Any ``c_e`` is accepted: at rest the load ``c_e v``
        vanishes.
    lam : float
        Bore scale, dimensionless.

    Returns
    -------
    bool
    """
    return bool(force(p, p.x0, lam) > 0.0)


def _turning_point(p: EngineParams, lam: float) -> float:
    """The turning point ``x_max`` of a moving stroke, m (requires ``F(x0) > 0``)."""
    R = p.x_m - p.x0
    # Root of the mean force G(d) over [x0, x0 + d]: G(0) = F(x0) > 0 and G
    # falls strictly, so unlike W (also 0 at d = 0) it brackets cleanly.
    g = lambda d: float(_mean_force(p, p.x0, p.x0 + d, lam))
    lo = 0.0
    hi = None
    for k in range(1, _MAX_BRACKET_HALVINGS + 1):
        # Approach the head geometrically: the kick work blows up there.
        b = p.x_m - R * 2.0 ** -k
        if b >= p.x_m:
            break
        d = b - p.x0
        if g(d) < 0.0:
            hi = d
            break
        lo = d
    if hi is None:
        raise ValueError(
            f"no turning point before the right head x_m = {p.x_m!r} for lam = {lam!r}: "
            f"the kickback is too weak and the piston crashes")
    d = brentq(g, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200)
    # Newton polish on W itself (W' = F), in x, so that the float returned is
    # the one whose residual W is round-off small. Stay in the bracket.
    x = p.x0 + d
    for _ in range(3):
        fx = float(force(p, x, lam))
        if fx >= 0.0:
            break
        x_new = x - float(work(p, x, lam)) / fx
        if not (p.x0 + lo <= x_new <= p.x0 + hi) or x_new == x:
            break
        x = x_new
    return x


def _short_stroke_h(p: EngineParams, lam: float, D: float, d):
    """``h = W / (d (D - d)) = (G0(d) - G0(D)) / (D - d)`` from the Taylor series at x0.

    ``G0(d) = sum_k F^(k)(x0) d^k / (k+1)!`` (mean force over [x0, x0 + d]),
    so ``h = -sum_{k>=1} F^(k)(x0) / (k+1)! * (D^k - d^k) / (D - d)``: the
    nearly zero ``F(x0)`` drops out. N/m.
    """
    n = p.n
    c_left = p.area * p.p_l * (p.x_m + p.p_l_at) ** n + \
        p.q_in * (n - 1.0) * (p.x_m - p.x_s) ** (n - 1.0)
    c_kick = lam ** 2 * p.area * p.p_r * (p.x_m - p.p_r_at) ** n
    lp, lk = p.x_m + p.x0, p.x_m - p.x0
    d = np.asarray(d, dtype=float)
    h = np.zeros_like(d)
    rising = 1.0           # (n)_k, the rising factorial
    fact = 1.0             # (k+1)!
    s = np.ones_like(d)    # (D^k - d^k) / (D - d) = sum_j D^j d^(k-1-j)
    for k in range(1, _SHORT_STROKE_TERMS + 1):
        rising *= n + k - 1
        fact *= k + 1
        deriv = (c_left * (-1.0) ** k * rising * lp ** (-n - k)
                 - c_kick * rising * lk ** (-n - k))
        h -= deriv / fact * s
        s = D ** k + d * s
    return h


def x_max(p: EngineParams, lam: float) -> float:
    """The turning point of the stroke, m (``c_e = 0``).

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.
    lam : float
        Bore scale, dimensionless.

    Returns
    -------
    float
        The unique root of ``W(x; lam)`` in ``(x0, x_m)`` when ``F(x0) > 0``;
        ``x0`` otherwise (the piston never moves right).

    Raises
    ------
    ValueError
        If ``p.c_e > 0``, or no turning point exists before the head (only
        possible for ``lam = 0``).
    """
    _require_closed_form(p)
    if not moves(p, lam):
        return p.x0
    return _turning_point(p, lam)


def dx_max_dlam(p: EngineParams, lam: float) -> float:
    """Derivative of the turning point with respect to ``lam``, m.

    From ``W(x_max; lam) = 0``: ``dx_max/dlam = 2 lam W_kick(x0..x_max;
    lam = 1) / F(x_max)``, negative since ``F(x_max) < 0``.

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.
    lam : float
        Bore scale, dimensionless.

    Returns
    -------
    float
        m per unit ``lam``; ``0.0`` on the flat branch ``F(x0) <= 0``.
    """
    _require_closed_form(p)
    if not moves(p, lam):
        return 0.0
    xm = _turning_point(p, lam)
    kick = work_terms(p, xm)["kick"]
    return 2.0 * lam * kick / float(force(p, xm, lam))


def d2x_max_dlam2(p: EngineParams, lam: float) -> float:
    """Second derivative of the turning point with respect to ``lam``, m.

    ``W(x_max(lam); lam) = 0`` with ``W = W_drive(x) - lam^2 W_kick(x)``
    differentiated twice in ``lam``::

        F x'' + F_x x'^2 + 2 F_lam x' - 2 W_kick = 0,

    where ``F = W_x`` is the net force, ``F_x`` its slope in ``x``,
    ``F_lam = -2 lam A P_r(x)`` (the kickback force at ``lam = 1`` times
    ``-2 lam``) and ``x' = dx_max/dlam``, all at ``x_max``.

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.
    lam : float
        Bore scale, dimensionless.

    Returns
    -------
    float
        m per unit ``lam^2``; ``0.0`` on the flat branch ``F(x0) <= 0``.
    """
    _require_closed_form(p)
    if not moves(p, lam):
        return 0.0
    xm = _turning_point(p, lam)
    n, A = p.n, p.area
    drive = A * p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + xm)) ** n + \
        p.q_in * (n - 1.0) * (p.x_m - p.x_s) ** (n - 1.0) / (p.x_m + xm) ** n
    kick1 = A * p.p_r * ((p.x_m - p.p_r_at) / (p.x_m - xm)) ** n     # kick force at lam = 1
    f = float(force(p, xm, lam))
    f_x = -n * drive / (p.x_m + xm) - lam ** 2 * n * kick1 / (p.x_m - xm)
    w_kick = work_terms(p, xm)["kick"]
    d1 = 2.0 * lam * w_kick / f
    return -(f_x * d1 ** 2 - 4.0 * lam * kick1 * d1 - 2.0 * w_kick) / f


def t_turn(p: EngineParams, lam: float) -> float:
    """Time from rest at ``x0`` to the turning point, s (``c_e = 0``).

    ``t = int_{x0}^{x_max} dx / sqrt(2 W(x) / m_s)``. With ``D = x_max - x0``
    and ``x = x0 + D (1 - cos theta) / 2``, ``W = d (D - d) h(d)`` with ``h``
    smooth and positive, and the integrand becomes ``sqrt(m_s / (2 h))``:
    both inverse-square-root end singularities vanish and Gauss-Legendre
    (orders doubled until two agree to 1e-14) converges spectrally. ``h`` is
    formed from the mean force anchored at ``x0`` on the first half and at
    the exact root on the second, so that it keeps full relative accuracy at
    both ends; for a very short stroke (``F(x0)`` barely positive) from the
    Taylor series of ``F`` at ``x0``, which avoids the cancelling ``F(x0)``.
    Relative accuracy about 1e-14.

    Parameters
    ----------
    p : EngineParams
        Parameter set with ``c_e = 0``.
    lam : float
        Bore scale, dimensionless.

    Returns
    -------
    float
        Stroke time, s; ``0.0`` on the flat branch ``F(x0) <= 0``.
    """
    _require_closed_form(p)
    if not moves(p, lam):
        return 0.0
    xm = _turning_point(p, lam)
    # The float xm misses the exact root by delta < 1 ulp; near a head, where
    # |F| is huge, the residual W(xm) = r is not negligible. Integrate to the
    # exact root xm + delta instead: W(xm + s) = r + s G1(xm, xm + s).
    r = float(work(p, xm, lam))
    delta = -r / float(force(p, xm, lam))
    for _ in range(2):
        delta = -r / float(_mean_force(p, xm, xm + delta, lam))
    D = (xm - p.x0) + delta
    # A stroke short against the distances to the heads (F(x0) barely > 0):
    # h is then far better from the Taylor series of F at x0, which does not
    # need the cancelling, nearly zero F(x0) (t tends to pi sqrt(m_s/-F')).
    short = D <= _SHORT_STROKE * min(p.x_m + p.x0, p.x_m - p.x0)

    def quad(order):
        z, w = np.polynomial.legendre.leggauss(order)
        theta = 0.5 * np.pi * (z + 1.0)
        if short:
            h = _short_stroke_h(p, lam, D, D * np.sin(0.5 * theta) ** 2)
        else:
            first = theta < 0.5 * np.pi
            # x = x0 + D sin^2(theta/2) = x_root - D cos^2(theta/2): the
            # first form is exact near x0, the second near the root.
            x = np.where(first, p.x0 + D * np.sin(0.5 * theta) ** 2,
                         xm + (delta - D * np.cos(0.5 * theta) ** 2))
            d = x - p.x0              # distance from the start
            s = x - xm                # offset from the float turning point
            e = np.where(first, D - d, delta - s)   # distance to the exact root
            # h = W / (d e): W from the x0 anchor on the first half, from
            # the xm anchor (plus its residual r) on the second.
            w_first = d * _mean_force(p, p.x0, np.where(first, x, p.x0), lam)
            w_second = r + s * _mean_force(p, xm, np.where(first, xm, x), lam)
            h = np.where(first, w_first, w_second) / (d * e)
        return 0.5 * np.pi * float(np.sum(w * np.sqrt(p.m_s / (2.0 * h))))

    prev = quad(_GL_ORDERS[0])
    for order in _GL_ORDERS[1:]:
        cur = quad(order)
        if abs(cur - prev) <= 1e-14 * abs(cur):
            return cur
        prev = cur
    return prev
