"""The generalized Eq. 3 (docs/model.md, "Keys") and the cycle's strokes
(docs/cycle.md) as CasADi SX expressions.

The model holds no numbers. Every function takes ``p``, anything with the
attributes of :class:`~linear_engine.params.EngineParams` — an
``EngineParams`` (numbers) or :func:`symbolic_params` (SX symbols) — so
that one integrator built on symbolic parameters serves every parameter set.

    m_s x'' = A P_l(x) - lam^2 A P_r(x) + H(x) - f_f - (c_e + c_f) v

The kickback head ``x_mr`` and exponent ``n_r`` are used resolved
(:func:`~linear_engine.params.kick_head`, :func:`~linear_engine.params.kick_index`):
unset, they are ``x_m`` and ``n``.
"""
from __future__ import annotations

import types

import casadi as ca

from .params import EngineParams, kick_head, kick_index

__all__ = ["symbolic_params", "area", "pressure_left", "pressure_kick", "force_terms",
           "force", "ode", "heat_cycle", "force_power", "force_return"]


def symbolic_params() -> tuple[types.SimpleNamespace, ca.SX]:
    """SX symbols for every parameter key.

    Returns
    -------
    p : SimpleNamespace
        One scalar SX symbol per key of ``EngineParams`` (``x_mr`` and
        ``n_r`` stand for their resolved values: see ``EngineParams.resolved``).
    vec : SX
        The same symbols stacked in ``EngineParams.keys()`` order.
    """
    syms = {k: ca.SX.sym(k) for k in EngineParams.keys()}
    return types.SimpleNamespace(**syms), ca.vertcat(*syms.values())


def area(p):
    """Left piston area ``pi b_l^2 / 4``, m^2."""
    return ca.pi * p.b_l ** 2 / 4


def pressure_left(p, x):
    """Left cylinder pressure, Pa: adiabatic from ``p_l`` at ``x = p_l_at``."""
    return p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** p.n


def pressure_kick(p, x):
    """Kickback cylinder pressure at ``lam = 1``, Pa: polytropic (``n_r``) from ``p_r``
    at ``x = p_r_at``, head at ``x_mr``."""
    x_mr = kick_head(p)
    return p.p_r * ((x_mr - p.p_r_at) / (x_mr - x)) ** kick_index(p)


def force_terms(p, x, v, lam) -> dict:
    """Each force on the translator during the left-to-right stroke, N.

    Parameters
    ----------
    p : EngineParams or symbolic namespace
    x : position, m
    v : velocity, m/s
    lam : bore scale ``b_r / b_l``, dimensionless

    Returns
    -------
    dict
        ``left`` (left gas, pushes right), ``kick`` (kickback gas, pushes
        left), ``heat`` (the heat term H of Eq. 3), ``friction``, ``load``
        (generator force) and ``viscous`` (viscous friction), each signed as
        it acts along +x.
    """
    A = area(p)
    return {
        "left": A * pressure_left(p, x),
        "kick": -lam ** 2 * A * pressure_kick(p, x),
        "heat": p.q_in * (p.n - 1) * (p.x_m - p.x_s) ** (p.n - 1) / (p.x_m + x) ** p.n,
        "friction": -p.f_f,
        "load": -p.c_e * v,
        "viscous": -p.c_f * v,
    }


def force(p, x, v, lam):
    """Net force along +x, N: the sum of :func:`force_terms`."""
    return sum(force_terms(p, x, v, lam).values())


def ode(p) -> dict:
    """The state ODE ``[x, v]' = [v, F / m_s]`` with ``lam`` symbolic.

    Returns
    -------
    dict
        ``x`` (SX, 2: position m, velocity m/s), ``lam`` (SX scalar),
        ``ode`` (SX, 2) and ``power`` (SX: electrical power ``c_e v^2``, W).
    """
    z = ca.SX.sym("z", 2)
    lam = ca.SX.sym("lam")
    x, v = z[0], z[1]
    return {"x": z, "lam": lam, "ode": ca.vertcat(v, force(p, x, v, lam) / p.m_s),
            "power": p.c_e * v ** 2}


# -- the cycle (docs/cycle.md) ------------------------------------------------------
def heat_cycle(p, x, x_l):
    """The heat term of the power stroke from the left turning point ``x_l``, N:
    ``q_in (n-1) (x_m + x_l)^(n-1) / (x_m + x)^n`` (heat ``q_in`` released at the
    constant volume ``A (x_m + x_l)``, then expanded adiabatically)."""
    return p.q_in * (p.n - 1) * (p.x_m + x_l) ** (p.n - 1) / (p.x_m + x) ** p.n


def _gas(p, x, lam):
    """Compression adiabat minus the kickback spring, N."""
    A = area(p)
    return A * pressure_left(p, x) - lam ** 2 * A * pressure_kick(p, x)


def force_power(p, x, v, lam, x_l):
    """Net force of the power stroke (``v >= 0``) from ``x_l``, N."""
    return _gas(p, x, lam) + heat_cycle(p, x, x_l) - p.f_f - (p.c_e + p.c_f) * v


def force_return(p, x, v, lam):
    """Net force of the return stroke (``v <= 0``; burnt charge replaced at ``x_R``), N."""
    return _gas(p, x, lam) + p.f_f - (p.c_e + p.c_f) * v
