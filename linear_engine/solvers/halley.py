"""Halley's method on ``r(lam) = x_max(lam) - x_s``: third order, with
``d2x_max/dlam2`` from CasADi's second-order forward sensitivities
(:mod:`linear_engine.second_order`).

Like :mod:`newton` it steps in ``mu = lam^2``::

    mu+ = mu - 2 r r_mu / (2 r_mu^2 - r r_mumu),
    r_mu = r' / (2 lam),   r_mumu = (r'' - r' / lam) / (4 lam^2).

Each iterate costs one stroke with first-order sensitivities (``x_max``
and ``dx_max/dlam``) and one six-state integration for ``S2`` (counted in
``n_sim``); the iterate that meets ``tol`` needs only the first. The
safeguards are the secant method's bracket: a step that leaves it, or a
point without a usable derivative (a stroke into the head or one the load
overdamps), is replaced by bisection; a start on the flat branch moves to
the moving branch first (:func:`~linear_engine.solvers.base.flat_branch_start`).
"""
from __future__ import annotations

import dataclasses
import math

from ..second_order import curvature
from .base import Outcome, Problem, check_int, flat_branch_start, record
from .secant import Bracket


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of Halley's method.

    Attributes
    ----------
    max_iter : int
        Most iterations (each two integrations).
    """

    max_iter: int = 50

    def __post_init__(self):
        check_int("max_iter", self.max_iter)


def halley_in_mu(lam: float, r: float, d1: float, d2: float) -> float | None:
    """Halley's step from ``lam`` taken in ``mu = lam^2``, returned as ``lam`` (None if unusable)."""
    if not d1 < 0:
        return None
    r_mu, r_mumu = d1 / (2 * lam), (d2 - d1 / lam) / (4 * lam ** 2)
    den = 2 * r_mu ** 2 - r * r_mumu
    if not den > 0:            # the correction would reverse Newton's direction
        return None
    mu = lam ** 2 - 2 * r * r_mu / den
    return math.sqrt(mu) if mu > 0 else None


def run(prob: Problem, opts: Options) -> Outcome:
    p = prob.p
    br, history, extra = Bracket(prob), [], 0
    lam = flat_branch_start(prob)
    r = math.nan
    for it in range(opts.max_iter + 1):
        x, s = prob.x_max(lam)          # s is None: into the head, or creeping (Problem.x_max)
        record(history, lam, x)
        r = x - p.x_s
        br.update(lam, r)
        if abs(r) <= prob.tol:
            return Outcome(lam, it, history, n_sim_extra=extra)
        if it == opts.max_iter:
            break
        new = None
        if s is not None and s.moves:
            c = curvature(p, lam, options=prob.ev.options, stroke=s)
            extra += 1
            new = halley_in_mu(lam, r, s.dx_max_dlam, c.d2x_max_dlam2)
        if not br.inside(new):
            if br.collapsed():
                return Outcome(lam, it, history, n_sim_extra=extra,
                               failure=f"the bracket collapsed at lam = {lam!r} "
                                       "before |x_max - x_s| <= tol")
            new = br.middle()
        lam = new
    return Outcome(lam, opts.max_iter, history, n_sim_extra=extra,
                   failure=f"max_iter = {opts.max_iter} reached with |x_max - x_s| = {abs(r):.3g} m")
