"""The generalized Eq. 3 (docs/model.md, "Keys") as CasADi SX expressions.

The model holds no numbers. Every function takes ``p``, anything with the
attributes of :class:`~linear_engine.params.EngineParams` — an
``EngineParams`` (numbers) or :func:`symbolic_params` (SX symbols) — so
that one integrator built on symbolic parameters serves every parameter set.

    m_s x'' = A P_l(x) - lam^2 A P_r(x) + H(x) - f_f - c_e v
"""
from __future__ import annotations

import types

import casadi as ca

from .params import EngineParams

__all__ = ["symbolic_params", "area", "pressure_left", "pressure_kick", "force_terms",
           "force", "ode"]

def symbolic_params() -> tuple[types.SimpleNamespace, ca.SX]:
    """SX symbols for every parameter key.

    Returns
    -------
    p : SimpleNamespace
        One scalar SX symbol per key of ``EngineParams``.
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
    """Kickback cylinder pressure at ``lam = 1``, Pa: adiabatic from ``p_r`` at ``x = p_r_at``."""
    return p.p_r * ((p.x_m - p.p_r_at) / (p.x_m - x)) ** p.n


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
        left), ``heat`` (the heat term H of Eq. 3), ``friction`` and ``load``
        (generator force), each signed as it acts along +x.
    """
    A = area(p)
    return {
        "left": A * pressure_left(p, x),
        "kick": -lam ** 2 * A * pressure_kick(p, x),
        "heat": p.q_in * (p.n - 1) * (p.x_m - p.x_s) ** (p.n - 1) / (p.x_m + x) ** p.n,
        "friction": -p.f_f,
        "load": -p.c_e * v,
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
