"""The ``sweep`` command: the stroke's lam* or the cycle's design over a grid, into a CSV."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence

from ..params import EngineParams, ParameterError
from .common import EXIT_FAILED, EXIT_OK, PROG, methods, plot_dir_arg, print_error, \
    problem_args, solver_args
from .inputs import load_params, parse_optional, parse_options, sim_options
from .outputs import check_output, print_json, print_summary, writable_folder

__all__ = ["add_sweep_parser", "cmd_sweep"]


def add_sweep_parser(sub, common) -> None:
    """The ``sweep`` subcommand's options."""
    sp = sub.add_parser("sweep", parents=[common], help="lam* over a grid of operating points",
                        description="Solve for lam at every point of a grid of parameter values "
                                    "(the full product of the --grid items, the last fastest), "
                                    "in parallel, into a CSV written row by row (resumable). "
                                    "With --problem cycle: the periodic cycle's design (lam and "
                                    "the --free key) at every point.")
    sp.add_argument("--grid", dest="grid", action="append", default=[], required=True,
                    metavar="KEY=START:STOP:NUM",
                    help="a swept parameter: NUM values from START to STOP (linspace), or "
                         "KEY=V1,V2,... (repeatable, one per key)")
    problem_args(sp)
    sp.add_argument("--method", default="newton", metavar="M",
                    help="one of " + ", ".join(methods()) + " (default newton); cycle: one "
                         "of newton, ipopt, shooting, scipy, collocation")
    solver_args(sp, "start of a point without a solved neighbour (default 1.0; cycle: "
                    "estimated; the others start from a neighbour's lam)")
    sp.add_argument("--option", dest="options", action="append", default=[],
                    metavar="KEY=VALUE", help="an option of the method (repeatable)")
    sp.add_argument("--out", required=True, metavar="FILE.csv",
                    help="the CSV: one row per point, appended as each point finishes")
    sp.add_argument("--resume", action="store_true",
                    help="keep the rows already in --out (of the same sweep) and compute the rest")
    sp.add_argument("--workers", default=None, metavar="N",
                    help="local processes (default: every local core; 1: no pool)")
    sp.add_argument("--backend", default="local", choices=("local", "dask"),
                    help="local processes, or a dask.distributed cluster (default local)")
    sp.add_argument("--no-batch", dest="batch", action="store_false",
                    help="one solve per point (default for sweeps by newton: the points "
                         "solved together in waves along the last key, le.solve_many or "
                         "le.solve_cycle_many)")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="the dask scheduler, e.g. tcp://10.0.0.5:8786 (with --backend dask)")
    plot_dir_arg(sp, "also draw maps of lam* (and of the power when c_e > 0) over the "
                     "first two swept parameters into DIR")
    sp.add_argument("--no-progress", dest="progress", action="store_false",
                    help="no progress bar (it shows only when stderr is a terminal)")
    sp.set_defaults(func=cmd_sweep)


_SWEEP_KEYS = {"out": "--out", "resume": "--resume", "workers": "--workers",
               "scheduler": "--scheduler", "backend": "--backend"}
#: Errors on these keys are reported under their flag, with the value as given.
_SWEEP_FLAGS = {"problem": "--problem", "free": "--free", "x_l": "--x-l", "x_r": "--x-r",
                "start": "--start"}


def _parse_workers(text: str | None) -> int | None:
    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ParameterError("--workers", text, "must be an integer >= 1")
    return n


def _sweep_error(exc: ParameterError, args: argparse.Namespace) -> ParameterError:
    """The library's error on a key of :data:`_SWEEP_FLAGS` or :data:`_SWEEP_KEYS` under its
    flag (``--out`` with the path as given); any other error as it is."""
    if exc.key in _SWEEP_FLAGS:
        return ParameterError(_SWEEP_FLAGS[exc.key], exc.value, exc.rule)
    if exc.key in _SWEEP_KEYS:
        return ParameterError(_SWEEP_KEYS[exc.key], args.out if exc.key in ("out", "resume")
                              else exc.value, exc.rule)
    return exc


def _check_sweep(p: EngineParams, grid, *, method, workers, out, resume, backend, scheduler,
                 batch, problem, free, x_l, x_r, **solve_options) -> None:
    """Every argument of :func:`linear_engine.sweep` checked, nothing created.

    ``sweep`` itself creates a missing folder of ``out``; the command refuses
    one (:func:`check_output`), but only after the library's checks, so that a
    bad option is reported first even when the output's folder is missing too.
    """
    from ..sweeps.problems import problem_of
    from ..sweeps.runner import check_sweep      # the checks sweep() runs first, without writing
    check_sweep(p, grid, method, workers, out, resume, backend, scheduler,
                problem_of(problem, free, x_l, x_r), solve_options, batch)


def cmd_sweep(args: argparse.Namespace) -> int:
    """``linear-engine sweep --grid KEY=START:STOP:NUM ... --out FILE.csv``."""
    import logging

    from ..solvers import DEFAULT_TOL
    from ..sweeps import parse_grid, read_sweep, sweep

    p = load_params(args)
    grid = parse_grid(args.grid)
    cycle = args.problem == "cycle"
    if args.lam0 is None and not cycle:
        args.lam0 = "1.0"
    lam0 = parse_optional("lam0", args.lam0)
    tol = parse_optional("tol", args.tol)
    problem_kw = dict(problem=args.problem, free=args.free, x_l=parse_optional("x_l", args.x_l),
                      x_r=parse_optional("x_r", args.x_r))
    starts = {k: v for k, v in (("lam0", lam0), ("start", parse_optional("start", args.start)))
              if v is not None}
    if tol is not None or not cycle:
        starts["tol"] = DEFAULT_TOL if tol is None else tol
    options = parse_options(args.options)
    for key in options:
        if key in ("lam0", "tol", "start", "sim_options", *problem_kw):
            raise ParameterError("--option", key, "is not a method option: use its own flag "
                                 f"(--{key.replace('_', '-')})")
    workers = _parse_workers(args.workers)
    out = Path(args.out)
    kwargs = dict(method=args.method, workers=workers, out=out, resume=args.resume,
                  backend=args.backend, scheduler=args.scheduler, batch=args.batch,
                  **problem_kw, **starts, sim_options=sim_options(args), **options)
    try:                             # the library's checks first: they name the real mistake
        _check_sweep(p, grid, **kwargs)
    except ParameterError as exc:
        raise _sweep_error(exc, args) from None
    check_output("--out", out, folder=False)
    if args.plot is not None:        # created after the sweep: a rejected one leaves nothing
        check_output("--plot", args.plot, folder=True)
    muted = logging.root.manager.disable
    if args.backend == "dask":       # dask logs a lost scheduler as tracebacks: one line says it
        logging.disable(logging.CRITICAL)
    try:
        table = sweep(p, grid, progress=args.progress, **kwargs)
    except ParameterError as exc:
        raise _sweep_error(exc, args) from None
    except (OSError, RuntimeError) as exc:     # a write that failed, a worker or cluster gone
        detail = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        print_error(f"sweep into {args.out} stopped: {detail}; the rows written so far are "
                    "kept: fix the cause and run the same command with --resume")
        return EXIT_FAILED
    except KeyboardInterrupt:
        try:
            n = len(read_sweep(out))
        except (OSError, ParameterError):
            n = 0
        print(f"{PROG}: interrupted: {n} points are in {out}; run the same command with "
              "--resume to finish", file=sys.stderr)
        return 130
    finally:
        logging.disable(muted)
    plots, note = [], None
    if args.plot is not None:
        from ..plotting import sweep_figures
        plots, note = sweep_figures(table, p, writable_folder("--plot", args.plot), args.fmt)
    code = EXIT_OK if table.all_converged else EXIT_FAILED
    n_sims = [r["n_sim"] for r in table]
    strokes = sum(n_sims) / len(n_sims) if n_sims else math.nan    # the CSV's n_sim column
    if args.json:
        doc = {"out": str(out), "grid": table.grid, "problem": table.problem,
               "free": table.free, "method": args.method,
               "n_points": len(table), "n_converged": table.n_converged,
               "n_failed": table.n_failed, "n_resumed": table.n_resumed,
               "n_computed": table.n_computed, "all_converged": table.all_converged,
               "elapsed_s": table.elapsed_s, "workers": table.workers,
               "backend": table.backend, "sweep_id": table.sweep_id,
               ("cycles_per_point" if cycle else "strokes_per_point"): strokes,
               "plots": [str(f) for f in plots], "plot_note": note, "rows": list(table)}
        print_json(doc, p)
        return code
    shape = " x ".join(f"{len(v)} {k}" for k, v in table.grid.items())
    rate = table.n_computed / table.elapsed_s if table.elapsed_s > 0 else math.nan
    failed = table.failed
    kind = "dask thread" if table.backend == "dask" else "worker"
    rows = [("points", f"{len(table)} ({shape})"),
            ("converged", f"{table.n_converged}" + (f", {len(failed)} NOT" if failed
                                                   else " (all)")),
            ("computed", (f"{table.n_computed} in {table.elapsed_s:.3g} s ({rate:.4g} points/s, "
                          f"{table.workers} {kind}"
                          f"{'s' if table.workers != 1 else ''})" if table.n_computed else
                          "none (every point was in the CSV)")
             + (f"; {table.n_resumed} kept from the CSV" if table.n_resumed else "")),
            ("cycles" if cycle else "strokes", f"{strokes:.3g} per point (mean n_sim)"),
            ("out", str(out))]
    conv = [r for r in table if r["converged"]]
    if conv and cycle:
        rows.extend(_cycle_sweep_rows(table, conv))
    elif conv:
        lams = [r["lam"] for r in conv]
        rows.append(("lam", f"{min(lams):.6g} .. {max(lams):.6g}"))
        if p.c_e > 0 or any(k == "c_e" for k in table.grid):
            pw = [r["power"] for r in conv]
            rows.append(("power", f"{min(pw):.6g} .. {max(pw):.6g} W"))
    for f in plots:
        rows.append(("plot", str(f)))
    if note:
        rows.append(("plot note", note))
    if failed:
        r = failed[0]
        at = ", ".join(f"{k} = {r[k]:g}" for k in table.keys)
        rows.append(("first failure", f"index {r['index']} ({at}), {r['cause'] or 'cause unknown'}"
                                      f": {r['message']}"))
    print_summary(rows)
    return code


def _cycle_sweep_rows(table, conv: Sequence[dict]) -> list[tuple[str, str]]:
    """The summary's ranges over the converged points of a cycle sweep."""
    from ..plotting.sweep_maps import PARAM_UNITS

    def span(key, unit=""):
        vals = [r[key] for r in conv if math.isfinite(r[key])]
        return (f"{min(vals):.6g} .. {max(vals):.6g}" + (f" {unit}" if unit else "")) \
            if vals else "-"
    free = table.free
    unstable = sum(not r["stable"] for r in conv)
    return [("lam", span("lam")), (free, span(free, PARAM_UNITS.get(free, ""))),
            ("frequency", span("frequency", "Hz")), ("power", span("power", "W")),
            ("efficiency", span("efficiency")),
            ("mu", span("mu") + (f" ({unstable} unstable, |mu| >= 1)" if unstable
                                 else " (all stable)"))]
