"""The paper's heuristic step search (its Eqs. 6-8) on ``x_max(lam)``.

From ``lam_0``, for ``j = 0, 1, 2, ...``::

    lam_{j+1} = lam_j + p_j s_j                                         (6)
    p_j = +1 if x_s <= x_max(lam_j) else -1
    if (x_s - x_max(lam_j)) (x_s - x_max(lam_{j+1})) < 0:
        s_{j+1} = s_j |x_s - x_max(lam_{j+1})| / |x_max(lam_j) - x_max(lam_{j+1})|   (7)
    else:
        s_{j+1} = s_j                                                   (8)

Eq. 7 is a secant step from ``lam_{j+1}`` back across the root; Eq. 8 keeps
the step. Run on an accurate ``x_max`` the two alternate and the iteration
converges with an order of about 1.34 per evaluation (docs/numerics.md, "The heuristic's order").

The paper gives no initial step, no stopping rule and nothing that keeps
``lam`` inside its own bounds (Eq. 4). What is added here, and only this:

* ``s_0`` (option ``s0``, default 0.5, see :class:`Options`);
* until the first step that crosses the root, Eq. 8 doubles the step instead
  of keeping it: ``s_0`` is absolute, and a root far from ``lam_0`` in units
  of it (``lam* ~ 100`` from ``lam_0 = 10``) is then reached in
  ``log2(|lam_0 - lam*| / s_0)`` steps rather than ``|lam_0 - lam*| / s_0``.
  After the first crossing Eqs. 7 and 8 act as written;
* stop when ``|x_max(lam_j) - x_s| <= tol`` (``tol`` of ``solve``), decided
  at the integrator tolerances of :class:`~.base.Schedule` (which also picks
  looser ones for the early steps), or after ``max_iter`` steps (a failure);
* the bounds of Eq. 4: a step that would leave ``[lam_min, lam_max]`` is
  clipped to the bound, and the clipped length is the step ``s_j`` that
  Eq. 7 scales (so Eq. 7 stays the secant through the points actually
  evaluated). An iterate on a bound whose direction ``p_j`` still points
  outward stops with a failure: ``x_max`` falls strictly with ``lam``, so
  the root lies outside the bounds;
* a step lost in round-off (``lam_j + p_j s_j == lam_j``) stops with a
  failure instead of repeating the same point until ``max_iter``.

The flat branch (``F(x0) <= 0``: the piston does not move, ``x_max = x0 <
x_s``) needs nothing more: there ``p_j = -1``, which is the right way, and
the doubled step reaches, within ``log2((lam_j - lam_min) / s_j)`` steps, a
``lam`` where the piston moves or the bound ``lam_min``, pointing outward.
"""
from __future__ import annotations

import dataclasses


from ..results import Cause
from .base import Outcome, RootProblem, Schedule, check_positive, check_int, record


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the heuristic (paper's Eqs. 6-8).

    Attributes
    ----------
    s0 : float
        Initial step ``s_0`` of Eq. 6, dimensionless (the paper gives none).
        Default 0.5: ``lam`` is O(1), and from the paper's starts ``lam_0 = 1``
        and ``2`` a step of 0.5 crosses the root of both presets (``lam* =
        1.040`` and ``1.461``) within two steps, after which Eq. 7 shrinks it.
        A much smaller step spends ``log2(|lam_0 - lam*| / s_0)`` evaluations
        doubling before the first crossing; a larger one only overshoots
        further on the first step (the bounds clip it).
    max_iter : int
        Most steps (each one stroke). Default 200, far more than the presets
        need (docs/numerics.md, "The heuristic's order"), so that reaching it
        means something is wrong.
    """

    s0: float = 0.5
    max_iter: int = 200

    def __post_init__(self):
        check_positive("s0", self.s0)
        check_int("max_iter", self.max_iter)


def run(prob: RootProblem, opts: Options) -> Outcome:
    """Iterate Eqs. 6-8 from ``prob.lam0`` (see the module docstring for what is added).

    Every evaluated ``lam`` is one entry of the history, starting with ``lam0``;
    ``iterations`` is the number of steps taken.
    """
    p = prob.p
    lo, hi = p.lam_min, p.lam_max
    x_s = p.x_s
    lam, step = prob.lam0, float(opts.s0)
    history: list = []
    sched = Schedule(prob)

    def done(it, **kw):
        return Outcome(lam, it, history, info={"s0": opts.s0, "step": step, **sched.info()}, **kw)
    if not lo <= lam <= hi:
        # Eq. 4 holds for every iterate, the start included.
        return done(0, failure=f"lam0 = {lam!r} lies outside [lam_min, lam_max] = [{lo}, {hi}]")
    # A stroke into the kickback head has x_max = x_m to within HEAD_GAP x_m,
    # an overdamped one creeps to its rest point (RootProblem.x_max): Eqs. 6-8
    # go on with that value.
    x, _, ev = sched.x_max(lam, sure=True)
    record(history, lam, x)
    r_prev, crossed = None, False
    for it in range(opts.max_iter + 1):
        r = x - x_s
        if sched.converged(r, ev):
            return done(it)
        why = sched.unresolvable()
        if why:
            return done(it, failure=why, cause=Cause.TOL_NOT_RESOLVABLE)
        if it == opts.max_iter:
            break
        direction = 1.0 if x_s <= x else -1.0
        if (direction > 0 and lam >= hi) or (direction < 0 and lam <= lo):
            bound, name = (hi, "lam_max") if direction > 0 else (lo, "lam_min")
            return done(it, cause=Cause.ROOT_OUTSIDE_BOUNDS,
                        failure=f"root outside bounds: at {name} = {bound} x_max = {x:.6g} m "
                                f"{'>' if direction > 0 else '<'} x_s = {x_s} m and the "
                                f"search direction points out of [lam_min, lam_max]")
        new = lam + direction * step                           # Eq. 6
        if new > hi or new < lo:                                # Eq. 4: clip to the bound
            new = hi if new > hi else lo
            step = abs(new - lam)
        if new == lam:
            return done(it, failure=f"step s = {step:.3g} lost in round-off at lam = {lam!r} with "
                                    f"|x_max - x_s| = {abs(r):.3g} m > tol = {prob.tol:g} m; "
                                    "x_max cannot resolve so tight a tol",
                        cause=Cause.TOL_NOT_RESOLVABLE)
        # The residual expected at the new point: this one's times the last
        # ratio. Eqs. 6-8 act on the sign of every residual: each must be sure.
        x_new, _, ev = sched.x_max(new, abs(r) * min(1.0, abs(r) / r_prev) if r_prev else abs(r),
                                   sure=True)
        record(history, new, x_new)
        if (x_s - x) * (x_s - x_new) < 0:                       # Eq. 7
            step, crossed = step * abs(x_s - x_new) / abs(x - x_new), True
        elif not crossed:                                       # no bracket yet
            step *= 2.0
        # else Eq. 8: the step is kept
        lam, x, r_prev = new, x_new, abs(r)
    return done(opts.max_iter, cause=Cause.MAX_ITERATIONS,
                failure=f"max_iter = {opts.max_iter} reached with "
                        f"|x_max - x_s| = {abs(x - x_s):.3g} m")
