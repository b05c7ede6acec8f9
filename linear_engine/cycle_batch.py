"""Batched cycles: many cycles integrated together in stacked CVODES systems, and a
lock-step Newton that solves many cycle design problems at once.

A cycle (:func:`~linear_engine.cycle.cycle_steps`), the design Newton built of
cycles (:func:`~linear_engine.cycle_solvers.newton.design_steps`) and the
dispatcher's re-check are generators that yield each integration they need as
a :class:`~linear_engine.cycle.Request` and are sent its answer; alone they are
driven one CVODES call per request (:func:`~linear_engine.cycle.run_steps`),
which is what ``simulate_cycle`` and ``solve_cycle`` do. :func:`run_many`
drives many of them in rounds: the requests of a round that use the same
integrator (stroke, free key, sensitivity directions, grid or end point) go into
one CVODES call on stacked copies of that stroke's scaled ODE, each copy with its
own parameters and horizon, as :mod:`linear_engine.batch` does for single strokes
(same stacked sizes, padding that repeats real requests, copies sharing CVODES's
steps and its error norm). So every cycle takes the same steps of its algorithm
as alone; only the integrations are served together.

Failures stay with their point: when a stacked call fails or gives a non-finite
state, each of its requests is served again alone, so the point gets what it would
have got alone; a cycle that fails (into a head, sticking, overdamped) is that
point's ``CycleFailure``.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import time
from typing import Sequence

import numpy as np

from .batch import MAX_COPIES, stack_size, listed, per_point, per_value
from .cycle import DIRECTIONS, CycleFailure, Request, cycle_integrators, cycle_steps, serve
from .params import EngineParams, ParameterError
from .results import Cause

__all__ = ["simulate_cycle_many", "solve_cycle_many", "run_many"]


#: Causes that say the point's problem has no answer (not how it was integrated):
#: a batched point that stops with one of them is not solved again alone.
_NO_ANSWER = frozenset(c.value for c in (Cause.FREE_KEY_OUT_OF_BOUNDS, Cause.NO_PERIODIC_ORBIT,
                                         Cause.STICKS, Cause.OVERDAMPED))


def run_many(steps: Sequence) -> list:
    """Drive generators of :class:`~linear_engine.cycle.Request` together.

    Returns, in order, each generator's return value, or the ``CycleFailure`` or
    ``ParameterError`` it raised (as an object).
    """
    out: list = [None] * len(steps)
    pending: dict[int, Request] = {}

    def advance(i: int, answer) -> None:
        try:
            pending[i] = next(steps[i]) if answer is None else steps[i].send(answer)
        except StopIteration as done:
            out[i] = done.value
        except (CycleFailure, ParameterError) as exc:
            out[i] = exc

    for i in range(len(steps)):
        advance(i, None)
    while pending:
        current, pending = pending, {}
        groups: dict[tuple, list] = {}
        for i, req in current.items():
            groups.setdefault((req.key, req.end_only), []).append(i)
        for idx in groups.values():
            for k in range(0, len(idx), MAX_COPIES):
                part = idx[k:k + MAX_COPIES]
                for i, answer in zip(part, _serve_stacked([current[i] for i in part])):
                    advance(i, answer)
    return out


def _serve_stacked(reqs: list) -> list:
    """The answers of requests for one integrator, from one stacked CVODES call."""
    n = len(reqs)
    if n == 1:
        return [serve(reqs[0])]
    copies = stack_size(n)
    integ = cycle_integrators(*reqs[0].key, copies=copies)[1 if reqs[0].end_only else 0]
    order = [j % n for j in range(copies)]          # padding repeats real requests
    try:
        xf, qf = integ(np.concatenate([reqs[j].x0 for j in order]),
                       np.concatenate([reqs[j].p for j in order]))
    except RuntimeError:                            # whose failure is not known: each alone
        return [serve(r) for r in reqs]
    ny = len(reqs[0].x0)
    xs, qs = xf[:ny * n].reshape(n, ny, -1), qf[:n].reshape(n, 1, -1)
    return [(xs[j], qs[j]) if np.isfinite(xs[j]).all() and np.isfinite(qs[j]).all()
            else serve(reqs[j]) for j in range(n)]


def _pairs(t_guesses, n: int) -> list:
    """Per point ``None`` or a pair of stroke times (s); entries that are not > 0 are None."""
    out = per_value(t_guesses, n, "t_guesses")
    for i, g in enumerate(out):
        ok = g is None or (isinstance(g, (tuple, list)) and len(g) == 2 and all(
            isinstance(t, numbers.Real) and not isinstance(t, bool) for t in g))
        if not ok:
            raise ParameterError(f"t_guesses[{i}]", g, "must be None or a pair of stroke "
                                 "times (t_power, t_return), s")
        if g is not None:
            out[i] = tuple(float(t) for t in g) if all(math.isfinite(t) and t > 0
                                                       for t in g) else None
    return out


def simulate_cycle_many(p, lams: Sequence[float], x_ls: Sequence[float | None] | None = None,
                        *, free: str = "c_e", options=None, t_guesses=None,
                        directions: tuple = DIRECTIONS) -> list:
    """Integrate ``len(lams)`` cycles together; what :func:`~linear_engine.simulate_cycle`
    gives for each.

    Parameters
    ----------
    p : EngineParams or sequence of EngineParams
        One parameter set for every cycle, or one per cycle.
    lams : sequence of float
        Bore scales, dimensionless.
    x_ls : sequence of float or None, optional
        Left turning points (starts), m; None (or an entry None) for ``-x_s``.
    free, options, directions
        As for ``simulate_cycle``, the same for every cycle.
    t_guesses : sequence of (float, float) or None, optional
        Expected durations of each cycle's two strokes, s.

    Returns
    -------
    list
        In the order of ``lams``: the cycle's ``CycleRun``, or the ``CycleFailure`` or
        ``ParameterError`` ``simulate_cycle`` would raise for it, as an object.

    Raises
    ------
    ParameterError
        When ``p``, ``x_ls`` or ``t_guesses`` do not match ``lams`` in length.
    """
    lams = listed(lams, "lams")
    n = len(lams)
    ps = per_point(p, n, "p")
    x_ls = per_value(x_ls, n, "x_ls")
    guesses = _pairs(t_guesses, n)
    return run_many([cycle_steps(ps[i], lams[i], x_ls[i], free=free, options=options,
                                 t_guess=guesses[i], directions=directions) for i in range(n)])


def solve_cycle_many(ps, free: str = "c_e", *, x_l: float | None = None,
                     x_r: float | None = None, lam0s: Sequence[float | None] | None = None,
                     starts: Sequence[float | None] | None = None, tol: float | None = None,
                     options=None, max_iter: int = 40, t_guesses=None) -> list:
    """Solve the cycle's design problem for many parameter sets at once by Newton.

    The same answers as ``[solve_cycle(p, free, x_l, x_r, lam0, start, "newton", tol,
    options, max_iter=max_iter) ...]`` point by point, to within ``tol`` (the
    iterates differ where the integrations do, by the integrator's error), with
    the cycles of all points integrated together (:func:`run_many`), the re-checks
    too.

    Parameters
    ----------
    ps : sequence of EngineParams, or EngineParams
        One parameter set per point, or one for every start of ``lam0s``.
    free, x_l, x_r
        As for ``solve_cycle``, the same for every point (None: ``-x_s``, ``+x_s``
        of each point).
    lam0s, starts : sequence of float or None, optional
        Per point, the starts of ``lam`` and of the free key (None, or an entry
        None: ``solve_cycle``'s estimate), e.g. extrapolated from solved neighbours.
    tol : float, optional
        Tolerance on the residuals, m (default ``solve_cycle``'s).
    options : SimOptions, optional
    max_iter : int
        Most Newton iterations per point.
    t_guesses : sequence of (float, float) or None, optional
        Per point, expected durations of the two strokes at the start, s (e.g. a
        neighbour's ``t_power``, ``t_return``); they change the cost only.

    Returns
    -------
    list
        In the order of the points: a ``CycleResult`` (``method = "newton"``), or,
        where ``solve_cycle`` would refuse the point's inputs, that
        ``ParameterError`` as an object. A point the batch did not converge is
        solved again alone by ``solve_cycle``, whose result (with its diagnosis)
        fills the slot, unless its cause says its problem has no answer (the free
        key driven to its bound, no periodic orbit in the lam bounds, friction
        that sticks, a load that overdamps); ``info["batched"]`` says which.
        ``time_s`` of a batched point is the batch's wall time shared equally
        among its points.

    Raises
    ------
    ParameterError
        On a bad ``max_iter``, or ``ps``, ``lam0s``, ``starts`` or ``t_guesses``
        that do not match in length.
    """
    from .cycle_solvers import DEFAULT_CYCLE_TOL, finish_steps, design_problem, solve_cycle
    from .cycle_solvers.newton import design_steps
    from .params import check_int

    t0 = time.perf_counter()
    check_int("max_iter", max_iter)
    if isinstance(ps, EngineParams):
        if lam0s is None:
            raise ParameterError("lam0s", lam0s, "must give one start per point when ps is "
                                 "one EngineParams")
        n = len(listed(lam0s, "lam0s"))
    else:
        ps = listed(ps, "ps")
        n = len(ps)
    ps = per_point(ps, n, "ps")
    lam0s, starts = per_value(lam0s, n, "lam0s"), per_value(starts, n, "starts")
    guesses = _pairs(t_guesses, n)
    tol = DEFAULT_CYCLE_TOL if tol is None else tol
    out: list = [None] * n
    steps, slots = [], []

    def solve_steps(prob, lam_s, start):
        res = yield from design_steps(prob, lam_s, start, max_iter)
        return (yield from finish_steps(prob, "newton", "design", res, t0, lam_s, start,
                                         prob.x_r))

    for i in range(n):
        try:
            _, prob, lam_s, start = design_problem(ps[i], free, x_l, x_r, lam0s[i], starts[i],
                                                   "newton", tol, options, {})
        except ParameterError as exc:
            out[i] = exc
            continue
        prob.t_guess = guesses[i]
        steps.append(solve_steps(prob, lam_s, start))
        slots.append(i)
    results = run_many(steps)
    shared = (time.perf_counter() - t0) / max(len(slots), 1)
    for i, r in zip(slots, results):
        if r.converged or r.cause in _NO_ANSWER:
            r.info["batched"] = True
            out[i] = dataclasses.replace(r, time_s=shared)
            continue
        # Not finished in the batch: solved alone, as solve_cycle would (a marginal
        # re-check can fall either side of tol with other integrations' errors).
        out[i] = solve_cycle(ps[i], free, x_l, x_r, lam0s[i], starts[i], "newton", tol,
                             options, max_iter=max_iter)
        out[i].info["batched"] = False
    return out
