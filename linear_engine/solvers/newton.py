"""Newton on ``r(lam) = x_max(lam) - x_s`` with the derivative from the
stroke's sensitivity equations (no finite differences), stepping in
``mu = lam^2`` (the variable the force is linear in).

``x_max`` falls strictly with ``lam`` where the piston moves, so every
iterate tells on which side the root lies: the iterates keep a bracket
inside ``[lam_min, lam_max]``, and a Newton step that leaves it (or a flat
branch, where ``dr/dlam = 0``, or a stroke into the kickback head or one
that the load overdamps, which have no derivative but tell the side of the
root, see ``RootProblem.x_max``) is replaced by bisection. With
``backend="casadi"`` CasADi's own ``rootfinder`` (plugin ``newton`` or
``kinsol``) does the iteration on the embeddable ``x_max`` Function instead.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca


from ..results import Cause
from ..statuses import rootfinder_status
from ..xmax import xmax_function
from .base import (Outcome, RootfinderOptions, RootProblem, Schedule, flat_branch_start,
                   flat_edge, history_since, record, rootfinder_options)


@dataclasses.dataclass(frozen=True)
class Options(RootfinderOptions):
    """Options of the Newton method.

    Attributes
    ----------
    max_iter : int
        Most Newton iterations (each one stroke with its derivative).
    backend : {"own", "casadi"}
        ``own``: the safeguarded loop here. ``casadi``: ``casadi.rootfinder``.
    plugin : {"newton", "kinsol"}
        The rootfinder plugin when ``backend="casadi"`` (kinsol with its line search).
    """



def run(prob: RootProblem, opts: Options) -> Outcome:
    if opts.backend == "casadi":
        return _run_casadi(prob, opts)
    p = prob.p
    lo, hi = p.lam_min, p.lam_max
    lam, history, exits = prob.lam0, [], {}
    sched, predicted, prev = Schedule(prob), math.inf, None
    for it in range(opts.max_iter + 1):
        # s is None: into the head, or creeping (RootProblem.x_max)
        x_max, s, ev = sched.x_max(lam, predicted)
        record(history, lam, x_max)
        r = x_max - p.x_s
        if sched.converged(r, ev):
            return Outcome(lam, it, history, info=sched.info())
        why = sched.unresolvable()
        if why:
            return Outcome(lam, it, history, failure=why, cause=Cause.TOL_NOT_RESOLVABLE,
                           info=sched.info())
        if it == opts.max_iter:
            break
        # x_max falls with lam: r > 0 puts the root above lam (if r exceeds
        # the error of its level; else the step is taken without narrowing).
        if sched.trusted(r, ev):
            lo, hi = (lam, hi) if r > 0 else (lo, lam)
        if s is None:
            new = None                      # no derivative there: bisect
        elif s.moves:
            new = step_in_mu(lam, r, s.dx_max_dlam)
        else:
            lam_f, d_f = flat_edge(p)
            hi = min(hi, lam_f)
            new = step_in_mu(lam_f, p.x0 - p.x_s, d_f)
        if new is None or not lo < new < hi:
            # The second Newton step out through lam_min (lam_max) evaluates
            # that bound: if the root lies beyond it the bracket collapses
            # there at once, where bisecting toward it would spend every
            # iteration (bisection never reaches the bound itself).
            # (The first may be an overshoot: from lam0 = 1 with x0 = 0 it is.)
            bound = p.lam_min if r < 0 else p.lam_max
            exits[bound] = exits.get(bound, 0) + (s is not None and s.moves)
            new = bound if exits[bound] >= 2 and bound in (lo, hi) and \
                not any(h.lam == bound for h in history) else 0.5 * (lo + hi)
            predicted = math.inf
        else:
            predicted = predicted_residual(prev, s, new, ev, p.x_m)
        if s is not None and s.moves:
            prev = s
        if hi <= lo or (new == lam and ev is sched.decisive):   # collapsed onto a bound
            return Outcome(lam, it + 1, history, info=sched.info(),
                           failure=f"the bracket collapsed at lam = {lam!r} before |x_max - x_s| <= tol")
        lam = new
    return Outcome(lam, opts.max_iter, history, cause=Cause.MAX_ITERATIONS, info=sched.info(),
                   failure=f"max_iter = {opts.max_iter} reached with |x_max - x_s| = {abs(r):.3g} m")


def predicted_residual(prev, s, new: float, ev, x_m: float) -> float:
    """The residual expected at ``new`` after a Newton step from stroke ``s``, m.

    ``|x''| dlam^2 / 2`` with ``x''`` from the derivatives of the last two
    strokes, plus 10x the nominal error of the level ``s`` ran at (it moves
    the step). Without a previous stroke ``x''`` is taken as ``10 |x'| / lam``
    (a curvature on the scale of lam itself, with a margin of 10): a step
    from a far start then stays at the loose level, one from a warm start
    goes to the decisive level at once.
    """
    if s is None or not s.moves:
        return math.inf
    if prev is None or prev.lam == s.lam:
        curvature = 10.0 * abs(s.dx_max_dlam) / s.lam
    else:
        curvature = (s.dx_max_dlam - prev.dx_max_dlam) / (s.lam - prev.lam)
    return 0.5 * abs(curvature) * (new - s.lam) ** 2 + 10.0 * ev.options.rtol * x_m


def step_in_mu(lam: float, r: float, dr_dlam: float) -> float | None:
    """The Newton step taken in ``mu = lam^2``, returned as ``lam``.

    The kickback force is linear in ``lam^2``, so ``x_max`` is nearer linear
    in ``mu`` than in ``lam``, and the step in ``mu`` lands nearer the root
    (docs/numerics.md, "Steps and safeguards").
    ``dr/dmu = dr/dlam / (2 lam)``. None when there is no usable step.
    """
    if not dr_dlam < 0:
        return None
    mu = lam ** 2 - r * 2 * lam / dr_dlam
    return math.sqrt(mu) if mu > 0 else None


def _run_casadi(prob: RootProblem, opts: Options) -> Outcome:
    p = prob.p
    f = xmax_function(p, evaluator=prob.ev)
    lam = ca.MX.sym("lam")
    # Scaled residual (x_max - x_s) / x_s; unknown lam is O(1) already.
    resid = ca.Function("r", [lam], [(f(lam) - p.x_s) / p.x_s])
    rf_opts = rootfinder_options(opts.plugin, prob.tol / p.x_s, opts.max_iter)
    start = len(prob.ev.log)
    rf = ca.rootfinder("newton_rf", opts.plugin, resid, rf_opts)
    sol = float(rf(flat_branch_start(prob)))     # Newton cannot leave the flat branch
    st = rf.stats()
    history = history_since(prob.ev, start)
    cause, sentence = rootfinder_status(st, opts.max_iter, opts.plugin)
    failed = not st.get("success", False)
    return Outcome(sol, int(st.get("iter_count", len(history))), history,
                   failure=sentence if failed else None, cause=cause if failed else None,
                   info={"rootfinder_status": st.get("return_status"), "plugin": opts.plugin})

