"""Newton with ``dx_max/dlam`` by a forward difference of two strokes: what a
user without automatic differentiation writes.

The iteration is :mod:`newton`'s own (the same bracket, bisection fallback,
steps in ``mu = lam^2`` and flat-branch handling), so that the two differ in
the derivative only. Each derivative costs a second stroke at ``lam + h``
with the usual rule ``h = fd_step max(1, |lam|)``, ``fd_step = sqrt(eps)``
by default; a backward difference is taken where ``lam + h`` leaves
``[lam_min, lam_max]`` or its stroke has no turning point. Its strokes
integrate the (unused) sensitivity equations unless ``sim_options``
(``SimOptions(sensitivities=False)``) says otherwise: cheaper strokes, but
CVODES then controls the error of fewer components and ``x_max`` is less
accurate (the solver study in the docs measures both).
"""
from __future__ import annotations

import dataclasses
import math

from ..limits import IntegrationError
from . import newton
from .base import Outcome, RootProblem, check_int, check_positive

#: sqrt of the double-precision machine epsilon: the textbook relative step.
SQRT_EPS = math.sqrt(2.0 ** -52)


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of Newton with a finite-difference derivative.

    Attributes
    ----------
    fd_step : float
        Relative forward-difference step, dimensionless: ``h = fd_step
        max(1, |lam|)``. Default ``sqrt(eps)``, the rule for a function
        known to machine precision (``x_max`` is known to the integrator's
        tolerance only, see the solver study in the docs).
    max_iter : int
        Most Newton iterations (each two strokes).
    """

    fd_step: float = SQRT_EPS
    max_iter: int = 50

    def __post_init__(self):
        check_positive("fd_step", self.fd_step)
        check_int("max_iter", self.max_iter)


def fd_slope(prob: RootProblem, lam: float, x_max: float, rel_step: float, ev=None) -> float:
    """``dx_max/dlam`` at ``lam`` (m) from one more stroke, forward (else backward).

    ``x_max`` is the turning point already known at ``lam`` (integrated at
    the level ``ev``, default ``prob.ev``, as the other stroke is); nan when
    neither neighbour has a turning point.
    """
    p = prob.p
    h = rel_step * max(1.0, abs(lam))
    for sign in (1.0, -1.0):
        other = lam + sign * h
        if not p.lam_min <= other <= p.lam_max:
            continue
        try:
            x_other = prob.stroke(other, ev).x_max
        except IntegrationError:
            continue
        return (x_other - x_max) / (other - lam)
    return math.nan


class _FDStroke:
    """A stroke whose ``dx_max_dlam`` is the forward difference, taken only when asked
    for (Newton does not ask at the iterate that meets tol)."""

    def __init__(self, prob: "_FDProblem", s, ev):
        self._prob, self._s, self._ev = prob, s, ev

    def __getattr__(self, name):
        return getattr(self._s, name)

    @property
    def dx_max_dlam(self) -> float:
        return fd_slope(self._prob, self._s.lam, self._s.x_max, self._prob.rel_step, self._ev)


@dataclasses.dataclass(eq=False)
class _FDProblem(RootProblem):
    """A RootProblem whose strokes carry the forward-difference slope as ``dx_max_dlam``."""

    rel_step: float = SQRT_EPS

    def x_max(self, lam, ev=None):
        x, s = RootProblem.x_max(self, lam, ev)
        return (x, s) if s is None or not s.moves else (x, _FDStroke(self, s, ev))


def run(prob: RootProblem, opts: Options) -> Outcome:
    fd = _FDProblem(prob.p, prob.lam0, prob.tol, prob.ev, prob.levels, rel_step=opts.fd_step)
    out = newton.run(fd, newton.Options(max_iter=opts.max_iter))
    prob.escalated = fd.escalated           # solve's re-check at the level newton ended on
    out.info["fd_step"] = opts.fd_step
    return out
