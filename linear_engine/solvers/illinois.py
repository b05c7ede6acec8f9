"""Regula falsi with the Illinois modification on ``r(lam) = x_max(lam) - x_s``:
a bracketing, derivative-free method (superlinear, order ``3^(1/3) ~ 1.44``
per stroke).

Phase 1 brackets the root: from ``lam0`` steps of ``s0, 2 s0, 4 s0, ...``
toward the root (``x_max`` falls with ``lam``, so the sign of ``r`` says
which way), clipped to ``[lam_min, lam_max]``; a bound reached without a
sign change means the root lies outside the bounds. Phase 2 is regula falsi
in ``mu = lam^2`` (as :mod:`newton` steps) on the bracket ``[a, b]`` with
``r(a) > 0 > r(b)``; when the same end is kept twice in a row its residual
is halved (the Illinois rule), which stops the one-sided stagnation of
plain regula falsi.
"""
from __future__ import annotations

import dataclasses
import math

from .base import Outcome, Problem, check_int, check_positive, record


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the Illinois method.

    Attributes
    ----------
    s0 : float
        First bracketing step, dimensionless (doubled until the sign changes).
    max_iter : int
        Most strokes after the start, both phases together.
    """

    s0: float = 0.5
    max_iter: int = 80

    def __post_init__(self):
        check_positive("s0", self.s0)
        check_int("max_iter", self.max_iter)


def run(prob: Problem, opts: Options) -> Outcome:
    p = prob.p
    history: list = []

    def residual(lam):
        x = prob.x_max(lam)[0]     # into the head: x_m; creeping: its rest point (Problem.x_max)
        record(history, lam, x)
        return x - p.x_s

    lam, r = prob.lam0, residual(prob.lam0)
    it, step = 0, float(opts.s0)
    # Phase 1: a bracket [a, b], r(a) > 0 > r(b).
    while abs(r) > prob.tol and it < opts.max_iter:
        up = r > 0
        bound = p.lam_max if up else p.lam_min
        if lam == bound:
            return Outcome(lam, it, history, failure=(
                f"root outside bounds: at {'lam_max' if up else 'lam_min'} = {bound} x_max "
                f"{'>' if up else '<'} x_s = {p.x_s} m"))
        new = min(lam + step, bound) if up else max(lam - step, bound)
        r_new = residual(new)
        it += 1
        if (r_new > 0) != up or abs(r_new) <= prob.tol:
            a, ra, b, rb = (lam, r, new, r_new) if up else (new, r_new, lam, r)
            lam, r = new, r_new
            break
        lam, r, step = new, r_new, 2 * step
    else:
        return _end(prob, opts, lam, r, it, history)
    # Phase 2: Illinois on [a, b] in mu.
    side = 0
    while abs(r) > prob.tol and it < opts.max_iter:
        ma, mb = a * a, b * b
        mu = (ma * rb - mb * ra) / (rb - ra)
        new = math.sqrt(mu) if ma < mu < mb else 0.5 * (a + b)
        if not a < new < b:
            return Outcome(lam, it, history, failure=f"the bracket collapsed at lam = {lam!r} "
                           "before |x_max - x_s| <= tol")
        lam, r = new, residual(new)
        it += 1
        if r > 0:
            a, ra = lam, r
            rb, side = (0.5 * rb if side == 1 else rb), 1
        else:
            b, rb = lam, r
            ra, side = (0.5 * ra if side == -1 else ra), -1
    return _end(prob, opts, lam, r, it, history)


def _end(prob, opts, lam, r, it, history) -> Outcome:
    if abs(r) <= prob.tol:
        return Outcome(lam, it, history)
    return Outcome(lam, it, history,
                   failure=f"max_iter = {opts.max_iter} reached with |x_max - x_s| = {abs(r):.3g} m")
