"""The work of a sweep: one point's solve, warm-started, and a chunk of points in order.

This is what runs in the workers (it is pickled to them). A point is
``solve(p.replace(**point), method, ...)`` started from a neighbour: the
point one step back along the last key (else along the one before, ...), when
it converged earlier in the same chunk or is already in the CSV on a resume,
its ``lam`` extrapolated linearly through the point two steps back when that
one is known too; otherwise from ``lam0``. Every start is clipped into the
point's ``[lam_min, lam_max]``.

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
    lam0: float                 # the start of a point without a solved neighbour
    tol: float
    options: tuple              # ((key, value), ...) of the method
    sim_options: Any
    sweep_id: str


def warm_start(index: int, grid: Grid, lams: Mapping[int, float], lam0: float) -> float:
    """The start of point ``index``: the first neighbour with a converged ``lam``, extrapolated
    linearly through the point two steps back where that one is known too; else ``lam0``."""
    for one, two in grid.neighbours(index):
        if one in lams:
            if two is not None and two in lams:
                return 2.0 * lams[one] - lams[two]
            return lams[one]
    return lam0


def _cause(result) -> str:
    c = getattr(result, "cause", None)
    if c is None:               # a SolveResult without a cause field
        return Cause.CONVERGED.value if result.converged else ""
    return str(getattr(c, "value", c))


def solve_point(job: Job, index: int, lam_start: float) -> dict:
    """The row of point ``index`` solved from ``lam_start`` (clipped into its bounds)."""
    from ..solvers import solve

    t0 = time.perf_counter()
    values = job.grid.point(index)
    nan = math.nan
    row: dict[str, Any] = {"index": index, **values}
    res = dict(lam=nan, x_max=nan, residual=nan, converged=False, iterations=0, n_sim=0,
               energy_out=nan, power=nan, t_turn=nan, frequency=nan, lam0=lam_start)
    try:
        q = job.p.replace(**values)
        lam_start = min(max(lam_start, q.lam_min), q.lam_max)
        res["lam0"] = lam_start
        r = solve(q, job.method, lam0=lam_start, tol=job.tol, sim_options=job.sim_options,
                  **dict(job.options))
        res.update(lam=r.lam, x_max=r.x_max, residual=r.residual, converged=bool(r.converged),
                   iterations=int(r.iterations), n_sim=int(r.n_sim), energy_out=r.energy_out,
                   power=r.power if math.isfinite(r.t_turn) else nan, t_turn=r.t_turn,
                   frequency=r.frequency)
        cause, message = _cause(r), r.message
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


def solve_chunk(job: Job, indices: Sequence[int], known: Mapping[int, float],
                emit: Callable[[dict], None] | None = None) -> list[dict]:
    """Solve ``indices`` in order, each warm-started from a solved neighbour.

    ``known`` holds converged ``lam`` of points solved elsewhere (e.g. rows
    already in the CSV). ``emit(row)`` is called as each point finishes.
    """
    lams = dict(known)
    rows = []
    for index in indices:
        row = solve_point(job, index, warm_start(index, job.grid, lams, job.lam0))
        if row["converged"]:
            lams[index] = row["lam"]
        if emit is not None:
            emit(row)
        rows.append(row)
    return rows
