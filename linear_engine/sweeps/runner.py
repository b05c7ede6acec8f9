"""``sweep``: validate, fingerprint, open the CSV, run a backend, return the table."""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..params import EngineParams, ParameterError, check_int
from . import backends
from .grid import Grid
from .points import Job
from .problems import DEFAULT_START, problem_of, warm_values
from .store import CsvStore, check_out
from .table import SweepTable

__all__ = ["sweep", "DEFAULT_START",
           # for the package's other modules
           "check_sweep"]



def _fingerprint(p: EngineParams, grid: Grid, method: str, tol: float,
                 options: Mapping[str, Any], sim_options, problem=None) -> str:
    """What defines the answers: the unswept parameters, the grid, the method, ``tol``, the
    method's options, the integrator options and the problem (a cycle's free key and
    targets; nothing for the stroke, so a stroke sweep keeps its fingerprint) -- not the
    start, the workers or the backend."""
    from ..stroke import SimOptions
    keys = grid.keys
    doc = {"params": {k: repr(v) for k, v in p.to_dict().items() if k not in keys},
           "grid": [[k, [repr(v) for v in vals]] for k, vals in grid.axes],
           "method": method, "tol": repr(float(tol)),
           "options": [[k, repr(options[k])] for k in sorted(options)],
           "sim_options": repr(sim_options or SimOptions())}
    if problem is not None:
        doc.update(problem.definition())
    return hashlib.sha256(json.dumps(doc).encode()).hexdigest()[:16]


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    class _Bar(tqdm):
        monitor_interval = 0      # no monitor thread (the pool may fork after a sweep)

    on = bool(enabled) and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    return _Bar(total=total, initial=initial, unit="pt", desc="sweep", file=sys.stderr,
                disable=not on, dynamic_ncols=True, smoothing=0.1)


def check_sweep(p, grid, method, workers, out, resume, backend, scheduler, kind,
                solve_options, batch=True):
    """Every argument checked, nothing created: ``(Job, workers)``."""
    if not isinstance(p, EngineParams):
        raise ParameterError("p", p, "must be an EngineParams")
    g = Grid.of(grid)
    start, tol, solve_options, sim_options = kind.check(p, g.keys, method, solve_options)
    if not isinstance(batch, bool):
        raise ParameterError("batch", batch, "must be True or False")
    if backend not in ("local", "dask"):
        raise ParameterError("backend", backend, "must be 'local' or 'dask'")
    if backend == "local":
        if scheduler is not None:
            raise ParameterError("scheduler", scheduler, "needs backend 'dask'")
        if workers is None:
            workers = backends.local_cores()
        check_int("workers", workers, 1)
    else:
        if scheduler is None:
            raise ParameterError("scheduler", None, "is required with backend 'dask' "
                                 "(the address of a dask scheduler, e.g. tcp://host:8786)")
        if workers is not None:
            raise ParameterError("workers", workers, "applies to backend 'local' only "
                                 "(a dask cluster has its own workers)")
    if resume and out is None:
        raise ParameterError("resume", True, "needs out (the CSV to resume)")
    if out is not None:
        check_out(Path(out), resume)
    sid = _fingerprint(p, g, method, tol, solve_options, sim_options,
                       kind if kind.name != "stroke" else None)
    job = Job(p, g, method, start, float(tol), tuple(solve_options.items()), sim_options, sid,
              kind, batch)
    return job, workers


def sweep(p: EngineParams, grid: Mapping[str, Sequence[float]], method: str = "newton",
          workers: int | None = None, out: str | os.PathLike | None = None,
          resume: bool = False, progress: bool = False, backend: str = "local",
          scheduler: Any = None, problem: str = "stroke", free: str | None = None,
          x_l: float | None = None, x_r: float | None = None, batch: bool = True,
          **solve_options) -> SweepTable:
    """``lam*`` (and x_max, energy_out, power, t_turn, frequency) at every point of ``grid``,
    or with ``problem="cycle"`` the periodic cycle's design (``lam``, the free key, the
    frequency, power, efficiency, ``mu``, ...).

    Every argument is checked before anything is created: a rejected sweep
    leaves nothing on disk.

    Parameters
    ----------
    p : EngineParams
        The base parameters; each point replaces the swept keys.
    grid : mapping of str to 1-D sequences
        Parameter keys to values; the points are the full Cartesian product
        (last key fastest). See :func:`~linear_engine.sweeps.parse_grid` for the text form.
    method : str
        One of ``METHODS`` (default ``"newton"``); for the cycle one of
        ``CYCLE_METHODS``.
    workers : int, optional
        Local processes (default: every local core; 1 runs in this process).
        ``backend="local"`` only.
    out : str or Path, optional
        The CSV (see :mod:`linear_engine.sweeps.store`), its folder created
        if missing. None: no file.
    resume : bool
        Keep the finished rows of ``out`` and compute only the others.
    progress : bool
        A tqdm progress bar (rate, ETA) on stderr, when stderr is a terminal.
    backend : {"local", "dask"}
    scheduler : str or distributed.Client
        The dask scheduler's address (or a connected client); ``backend="dask"`` only.
    problem : {"stroke", "cycle"}
        The stroke from rest (``le.solve``) or the periodic cycle's design
        problem (``le.solve_cycle``) at each point.
    free : str, optional
        The cycle's second unknown (default ``"c_e"``); not a swept key.
        ``problem="cycle"`` only.
    x_l, x_r : float, optional
        The cycle's target turning points, m (default ``-x_s``, ``+x_s`` of each
        point). ``problem="cycle"`` only.
    batch : bool
        Solve a sweep by Newton (no option but ``max_iter``) in waves of
        :func:`~linear_engine.batch.solve_many` (stroke) or
        :func:`~linear_engine.cycle_batch.solve_cycle_many` (cycle) along the last
        key, in each process or dask chunk (default); False: one solve per point. The rows agree to
        within the solve's tolerance (they are not bit-identical) and the CSV is
        the same either way; ``batch`` is not part of the sweep's fingerprint.
    **solve_options
        ``lam0`` (the start of a point without a solved neighbour; default
        1.0 for the stroke, clipped into each point's bounds; for the cycle
        ``solve_cycle``'s own estimate), ``start`` (cycle: the free key's
        start, default ``solve_cycle``'s), ``tol`` (default ``DEFAULT_TOL``,
        or ``DEFAULT_CYCLE_TOL`` for the cycle, m), ``sim_options`` and the
        method's options (``options_of(method)``; cycle: ``max_iter``). The
        cycle's points start from a solved neighbour's ``lam`` and free value.

    Returns
    -------
    SweepTable
        The rows, sorted by ``index`` (the CSV's rows, when ``out`` is given).

    Raises
    ------
    ParameterError
        On a bad grid, problem, free key (not a key, swept, excluded by the
        cycle's invariant, given with the stroke), target, method, option,
        ``lam0``/``start``/``tol``, ``workers``,
        backend or scheduler; an ``out`` that is a folder, not writable,
        existing without ``resume``, locked by another sweep, or of another
        sweep on ``resume``.
    BackendError
        A worker or the dask cluster failed part-way; the CSV keeps every
        finished row (resume it).
    KeyboardInterrupt
        Passed on after the workers are stopped; the CSV keeps every finished row.
    """
    t_start = time.perf_counter()
    kind = problem_of(problem, free, x_l, x_r)
    job, workers = check_sweep(p, grid, method, workers, out, resume, backend, scheduler,
                               kind, dict(solve_options), batch)
    n_points = job.grid.n_points
    client, own_client = backends.dask_client(scheduler) if backend == "dask" else (None, False)
    try:
        store = CsvStore(Path(out), job.grid, job.sweep_id, resume, kind) \
            if out is not None else None
    except BaseException:
        if own_client:
            backends.close_client(client)
        raise
    try:
        done = dict(store.done) if store is not None else {}
        todo = [i for i in range(n_points) if i not in done]
        known = {i: warm_values(kind, r) for i, r in done.items() if r["converged"]}
        results: dict[int, dict] = dict(done)
        n_failed = sum(not r["converged"] for r in done.values())
        bar = None

        def receive(rows):          # a list of rows: one write (and fsync) for all
            nonlocal n_failed
            for row in rows:
                results[row["index"]] = row
            if store is not None:
                store.write_rows(rows)
            if bar is not None:
                failed = sum(not row["converged"] for row in rows)
                if failed:
                    n_failed += failed
                    bar.set_postfix(failed=n_failed, refresh=False)
                bar.update(len(rows))

        def make_bar():
            nonlocal bar
            bar = _progress_bar(n_points, len(done), progress)
            if n_failed:
                bar.set_postfix(failed=n_failed, refresh=False)

        try:
            if not todo:
                used = 0
            elif backend == "dask":
                used = backends.run_dask(job, todo, known, client, receive, make_bar)
            elif workers == 1 or len(todo) == 1:
                used = backends.run_serial(job, todo, known, receive, make_bar)
            else:
                used = backends.run_local(job, todo, known, min(workers, len(todo)),
                                          receive, make_bar)
        finally:
            if bar is not None:
                bar.close()
    finally:
        if store is not None:
            store.close()
        if own_client:
            backends.close_client(client)
    return SweepTable(rows=tuple(results[i] for i in sorted(results)), grid=job.grid.as_dict(),
                      out=Path(out) if out is not None else None, n_resumed=len(done),
                      n_computed=len(todo), elapsed_s=time.perf_counter() - t_start,
                      workers=used, backend=backend, sweep_id=job.sweep_id,
                      problem=kind.name, free=kind.free)
