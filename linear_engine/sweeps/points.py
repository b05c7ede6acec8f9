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
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable, Mapping, Sequence

from ..limits import IntegrationError
from ..params import EngineParams, ParameterError
from ..results import Cause
from .grid import Grid
from .problems import StrokeSweep, warm_values
from .store import one_line

__all__ = ["Job", "solve_point", "solve_chunk", "warm_start", "INVALID_POINT", "EXCEPTION"]

#: ``cause`` of a point whose parameter set is invalid (a ParameterError: no solve ran).
INVALID_POINT = "invalid_parameters"
#: ``cause`` of a point whose solve raised anything else (its message names the exception).
EXCEPTION = "exception"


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


def _extrapolate(one: tuple, two: tuple) -> tuple:
    """``2 one - two``, keeping ``one``'s value where that would not be > 0 (a free key)."""
    out = [2.0 * a - b for a, b in zip(one, two)]
    return tuple(e if i == 0 or e > 0 else a for i, (e, a) in enumerate(zip(out, one)))


def warm_start(index: int, grid: Grid, known: Mapping[int, tuple], start: tuple) -> tuple:
    """The start of point ``index``: the first neighbour with converged warm values,
    extrapolated linearly through the point two steps back where that one is known too;
    else ``start``."""
    for one, two in grid.neighbours(index):
        if one in known:
            if two is not None and two in known:
                return _extrapolate(known[one], known[two])
            return tuple(known[one])
    return tuple(start)


def solve_point(job: Job, index: int, start: tuple) -> dict:
    """The row of point ``index`` solved from ``start`` (its warm values)."""
    t0 = time.perf_counter()
    values = job.grid.point(index)
    row: dict[str, Any] = {"index": index, **values}
    res = job.problem.empty(start)
    try:
        q = job.p.replace(**values)
        cause, message = job.problem.solve(job, q, start, res)
    except ParameterError as exc:   # a failed point is a row, never the end of the sweep
        cause, message = INVALID_POINT, f"{type(exc).__name__}: {exc}"
    except IntegrationError as exc:
        cause, message = Cause.INTEGRATOR_FAILURE.value, f"{type(exc).__name__}: {exc}"
    except Exception as exc:
        cause, message = EXCEPTION, f"{type(exc).__name__}: {exc}"
    row.update(res)
    row["time_s"] = time.perf_counter() - t0
    row["cause"] = cause
    row["message"] = one_line(message)
    row["sweep_id"] = job.sweep_id
    return row


def solve_chunk(job: Job, indices: Sequence[int], known: Mapping[int, tuple],
                emit: Callable[[dict], None] | None = None) -> list[dict]:
    """Solve ``indices`` in order, each warm-started from a solved neighbour.

    ``known`` holds the warm values of converged points solved elsewhere
    (e.g. rows already in the CSV). ``emit(row)`` is called as each point finishes.
    """
    known = dict(known)
    rows = []
    for index in indices:
        row = solve_point(job, index, warm_start(index, job.grid, known, job.start))
        if row["converged"]:
            known[index] = warm_values(job.problem, row)
        if emit is not None:
            emit(row)
        rows.append(row)
    return rows
