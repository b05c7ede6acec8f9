"""The secant method on ``r(lam) = x_max(lam) - x_s``: derivative-free, order
``(1 + sqrt 5) / 2 ~ 1.618`` per stroke.

Like :mod:`newton` it steps in ``mu = lam^2`` (the kickback force is linear
in it, so ``x_max`` is nearer linear there). The first two points are
``lam0`` and ``lam0 (1 -+ delta)``, toward the root (``x_max`` falls with
``lam``, so the sign of ``r`` says which way). Safeguard: every iterate
narrows a bracket inside ``[lam_min, lam_max]`` (the root lies above an
iterate with ``r > 0``, below one with ``r < 0``); a secant step that
leaves it, or that has no slope (the flat branch, strokes into the head),
is replaced by bisection of the bracket.
"""
from __future__ import annotations

import dataclasses
import math

from .base import Outcome, Problem, check_int, check_positive, record


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the secant method.

    Attributes
    ----------
    delta : float
        Relative offset of the second point, dimensionless: ``lam1 = lam0
        (1 + delta)`` when the root lies above ``lam0``, ``(1 - delta)`` below.
    max_iter : int
        Most steps (each one stroke).
    """

    delta: float = 0.01
    max_iter: int = 60

    def __post_init__(self):
        check_positive("delta", self.delta)
        check_int("max_iter", self.max_iter)


class Bracket:
    """The interval ``(lo, hi)`` inside ``[lam_min, lam_max]`` known to hold the root."""

    def __init__(self, prob: Problem):
        self.lo, self.hi = prob.p.lam_min, prob.p.lam_max

    def update(self, lam: float, r: float) -> None:
        """Narrow with an evaluated point: ``x_max`` falls with ``lam``."""
        if r > 0:
            self.lo = max(self.lo, lam)
        else:
            self.hi = min(self.hi, lam)

    def inside(self, lam) -> bool:
        return lam is not None and math.isfinite(lam) and self.lo < lam < self.hi

    def middle(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def collapsed(self) -> bool:
        return not self.hi - self.lo > 4 * 2.0 ** -52 * self.hi


def secant_in_mu(lam0: float, r0: float, lam1: float, r1: float) -> float | None:
    """The secant step through two points, taken in ``mu = lam^2``, returned as ``lam``."""
    if r1 == r0:
        return None
    mu = lam1 ** 2 - r1 * (lam1 ** 2 - lam0 ** 2) / (r1 - r0)
    return math.sqrt(mu) if mu > 0 else None


def run(prob: Problem, opts: Options) -> Outcome:
    p = prob.p
    br, history = Bracket(prob), []

    def residual(lam):
        x = prob.x_max(lam)[0]     # into the head: x_m; creeping: its rest point (Problem.x_max)
        record(history, lam, x)
        br.update(lam, x - p.x_s)
        return x - p.x_s

    lam1 = prob.lam0
    r1 = residual(lam1)
    lam0, r0 = lam1, r1
    for it in range(opts.max_iter + 1):
        if abs(r1) <= prob.tol:
            return Outcome(lam1, it, history)
        if it == opts.max_iter:
            break
        if br.collapsed():
            return Outcome(lam1, it, history, failure=f"the bracket collapsed at lam = {lam1!r} "
                           "before |x_max - x_s| <= tol")
        if it == 0:
            new = lam1 * (1 + opts.delta if r1 > 0 else 1 - opts.delta)
        else:
            new = secant_in_mu(lam0, r0, lam1, r1)
        if not br.inside(new):
            new = br.middle()
        lam0, r0 = lam1, r1
        lam1, r1 = new, residual(new)
    return Outcome(lam1, opts.max_iter, history,
                   failure=f"max_iter = {opts.max_iter} reached with |x_max - x_s| = {abs(r1):.3g} m")
