"""The work of a sweep: one point's solve, warm-started, and a chunk of points in order.

This is what runs in the workers (it is pickled to them). A point is solved
by its problem kind (:mod:`~linear_engine.sweeps.problems`: ``solve`` of the
stroke, or ``solve_cycle`` of the cycle) on ``p.replace(**point)``, started
from a neighbour: the point one step back along the last key (else along the
one before, ...), when it converged earlier in the same chunk or is already
in the CSV on a resume, its warm values (``lam``; for the cycle also the free
key's value) extrapolated linearly through the point two steps back when that
one is known too; otherwise from the sweep's start. A start of ``lam`` is
clipped into the point's ``[lam_min, lam_max]``; an extrapolated free value
that is not > 0 falls back to the neighbour's own.

A point that fails -- not converged, an ``IntegrationError``, a
``ParameterError`` from an invalid combination such as ``x_m <= x_s`` -- is a
row with ``converged = false``, its ``cause`` and its message; the sweep goes on.

A sweep by Newton (no method option but ``max_iter``) solves a chunk in
waves (lock-step Newton over stacked strokes: :func:`~linear_engine.batch.solve_many`
of the stroke, :func:`~linear_engine.cycle_batch.solve_cycle_many` of the
cycle): wave ``j`` holds the chunk's points with index ``j`` along the last
key (``j > 0``), started from the same neighbours as above (and with their
stroke times as the integrations' time guesses), solved by the waves before.
The points with ``j = 0`` come first, in waves along the key before the last
likewise (and so on); a wave of one point (the first column of a 2-D grid) is
solved alone (``solve`` or ``solve_cycle``), as in the per-point loop. So every
point starts from the neighbour it would start from in the per-point loop.
Rows are emitted a wave at a time. ``Job.batch = False`` keeps the per-point
loop.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..limits import IntegrationError
from ..params import EngineParams, ParameterError
from ..results import Cause
from .grid import Grid
from .problems import StrokeSweep, warm_values
from .store import one_line

__all__ = ["Job", "solve_point", "solve_chunk", "warm_start", "batched", "INVALID_POINT",
           "EXCEPTION"]

#: ``cause`` of a point whose parameter set is invalid (a ParameterError: no solve ran).
INVALID_POINT = Cause.INVALID_PARAMETERS
#: ``cause`` of a point whose solve raised anything else (its message names the exception).
EXCEPTION = Cause.EXCEPTION


@dataclasses.dataclass(frozen=True)
class Job:
    """Everything a worker needs to solve points of one sweep (picklable)."""

    p: EngineParams
    grid: Grid
    method: str
    start: tuple                # the warm values of a point without a solved neighbour
    tol: float
    options: tuple              # ((key, value), ...) of the method
    sim_options: Any
    sweep_id: str
    problem: Any = StrokeSweep()    # a kind of sweeps.problems
    batch: bool = True              # waves of le.solve_many where batched() allows


def _extrapolate(one: tuple, two: tuple) -> tuple:
    """``2 one - two``, keeping ``one``'s value where that would not be > 0 (a free key)."""
    out = [2.0 * a - b for a, b in zip(one, two)]
    return tuple(e if i == 0 or e > 0 else a for i, (e, a) in enumerate(zip(out, one)))


def _warm(index: int, grid: Grid, known: Mapping[int, tuple], start: tuple):
    """``(warm_start(...), the neighbour it came from or None)``."""
    for one, two in grid.neighbours(index):
        if one in known:
            if two is not None and two in known:
                return _extrapolate(known[one], known[two]), one
            return tuple(known[one]), one
    return tuple(start), None


def warm_start(index: int, grid: Grid, known: Mapping[int, tuple], start: tuple) -> tuple:
    """The start of point ``index``: the first neighbour with converged warm values,
    extrapolated linearly through the point two steps back where that one is known too;
    else ``start``."""
    return _warm(index, grid, known, start)[0]


def _row(job: Job, index: int, res: dict, cause: Cause, message: str, time_s: float) -> dict:
    row: dict[str, Any] = {"index": index, **job.grid.point(index)}
    row.update(res)
    row["time_s"] = time_s
    row["cause"] = cause
    row["message"] = one_line(message)
    row["sweep_id"] = job.sweep_id
    return row


def _failure(exc: Exception) -> tuple[Cause, str]:
    """``(cause, message)`` of a point whose solve raised ``exc``."""
    if isinstance(exc, ParameterError):
        cause = INVALID_POINT
    elif isinstance(exc, IntegrationError):
        cause = Cause.INTEGRATOR_FAILURE
    else:
        cause = EXCEPTION
    return cause, f"{type(exc).__name__}: {exc}"


def solve_point(job: Job, index: int, start: tuple) -> dict:
    """The row of point ``index`` solved from ``start`` (its warm values)."""
    t0 = time.perf_counter()
    values = job.grid.point(index)
    res = job.problem.empty(start)
    try:
        q = job.p.replace(**values)
        cause, message = job.problem.solve(job, q, start, res)
    except Exception as exc:        # a failed point is a row, never the end of the sweep
        cause, message = _failure(exc)
    return _row(job, index, res, cause, message, time.perf_counter() - t0)


def batched(job: Job) -> bool:
    """Whether ``job``'s chunks are solved in waves (``solve_many`` of the stroke,
    ``solve_cycle_many`` of the cycle): a sweep by Newton with no option but
    ``max_iter`` (the batched solvers have no other), unless ``job.batch`` is off."""
    return (job.batch and job.method == "newton"
            and all(k == "max_iter" for k, _ in job.options))


def _wave(grid: Grid, index: int) -> tuple:
    """The wave of point ``index``: ``(a, m[a])`` for ``a`` the last axis along which its
    index ``m[a]`` is not 0 (``(-1, 0)`` for the first point). In the order of these keys
    every point's first neighbour (one step back along ``a``) is in an earlier wave."""
    multi = np.unravel_index(index, grid.shape)
    for a in range(len(multi) - 1, -1, -1):
        if multi[a] > 0:
            return a, int(multi[a])
    return -1, 0


def _solve_wave(job: Job, wave: Sequence[int], known: Mapping[int, tuple],
                guesses: Mapping[int, Any]) -> list[dict]:
    """The rows of ``wave`` (points whose neighbours are not in it), by one batched solve
    (``job.problem.solve_many``); ``guesses``: the solved points' stroke times."""
    rows: dict[int, dict] = {}
    todo = []                                   # (index, params, start, t_guess, res)
    for index in wave:
        t0 = time.perf_counter()
        start, one = _warm(index, job.grid, known, job.start)
        res = job.problem.empty(start)
        try:
            q = job.p.replace(**job.grid.point(index))
        except ParameterError as exc:           # as solve_point: an invalid point is a row
            rows[index] = _row(job, index, res, INVALID_POINT, f"{type(exc).__name__}: {exc}",
                               time.perf_counter() - t0)
            continue
        todo.append((index, q, start, guesses.get(one), res))
    if todo:
        try:
            results = job.problem.solve_many(job, [t[1] for t in todo], [t[2] for t in todo],
                                             [t[3] for t in todo], [t[4] for t in todo])
        except Exception:                       # not expected: the points alone say what
            results = [None] * len(todo)
        for (index, q, start, _, res), r in zip(todo, results):
            if isinstance(r, Exception):        # what the solver would refuse or raise
                rows[index] = _row(job, index, res, *_failure(r), 0.0)
            elif r is not None:
                cause, message = job.problem.fill(res, r)
                rows[index] = _row(job, index, res, cause, message, r.time_s)
            else:
                rows[index] = solve_point(job, index, start)
    return [rows[i] for i in wave]


def solve_chunk(job: Job, indices: Sequence[int], known: Mapping[int, tuple],
                emit: Callable[[list[dict]], None] | None = None) -> list[dict]:
    """Solve ``indices`` in order, each warm-started from a solved neighbour.

    ``known`` holds the warm values of converged points solved elsewhere
    (e.g. rows already in the CSV). ``emit(rows)`` is called with each point's row
    as it finishes (batched: with a wave's rows, see the module's text); the rows
    come in that order.
    """
    known = dict(known)
    rows = []
    if batched(job):
        waves: dict[tuple, list[int]] = {}
        for index in indices:
            waves.setdefault(_wave(job.grid, index), []).append(index)
        guesses: dict[int, Any] = {}
        for key in sorted(waves):
            wave = waves[key]
            rows_of = (_solve_wave(job, wave, known, guesses) if len(wave) > 1 else
                       [solve_point(job, wave[0], warm_start(wave[0], job.grid, known, job.start))])
            for row in rows_of:
                if row["converged"]:
                    known[row["index"]] = warm_values(job.problem, row)
                    guesses[row["index"]] = job.problem.time_guess(row)
            if emit is not None:
                emit(rows_of)
            rows.extend(rows_of)
        return rows
    for index in indices:
        row = solve_point(job, index, warm_start(index, job.grid, known, job.start))
        if row["converged"]:
            known[index] = warm_values(job.problem, row)
        if emit is not None:
            emit([row])
        rows.append(row)
    return rows
