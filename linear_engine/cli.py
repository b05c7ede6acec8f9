"""The ``linear-engine`` command.

Every subcommand takes the shared options of :func:`_common_parser`
(``--preset``, ``--params``, ``--set``, ``--json``) and is one function
``cmd_<name>(args) -> int`` plus one entry in :func:`build_parser`.

Exit codes: 0 success; 1 a computation that did not succeed (a solver that
did not converge, a failed integration); 2 bad input. Errors are one line on
stderr, ``linear-engine: error: <key> = <value>: <rule>``, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, NoReturn, Sequence

from .params import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError
from .results import jsonable

__all__ = ["main", "build_parser", "load_params", "parse_set_items"]

PROG = "linear-engine"
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


# -- argument parsing --------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        _print_error(message)
        raise SystemExit(EXIT_BAD_INPUT)


def _one_line(text: str) -> str:
    return " ".join(str(text).split("\n")).strip()


def _print_error(message: str) -> None:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)


def _common_parser(preset_default: str | None = DEFAULT_PRESET) -> argparse.ArgumentParser:
    """The options every subcommand shares (a parent parser).

    ``preset_default=None`` (for ``reproduce``) means every preset.
    """
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("parameters and output")
    g.add_argument("--preset", default=preset_default, metavar="NAME",
                   help=f"base parameter set, one of {', '.join(PRESETS)} "
                        f"(default {preset_default or 'all'})")
    g.add_argument("--params", metavar="FILE",
                   help="flat TOML file of key = value lines over the preset")
    g.add_argument("--set", dest="set_items", action="append", default=[], metavar="KEY=VALUE",
                   help="override one parameter (SI units; repeatable; applied after --params)")
    g.add_argument("--sim", dest="sim_items", action="append", default=[], metavar="KEY=VALUE",
                   help="an integrator option of SimOptions (repeatable), e.g. "
                        "max_num_steps=500000, rtol=1e-13, method=bdf")
    g.add_argument("--json", action="store_true",
                   help="print one JSON document on stdout instead of a summary")
    return common


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``linear-engine`` with all its subcommands."""
    parser = _Parser(prog=PROG, description="Stroke design of free-piston linear generators: "
                                            "the kickback bore scale lam = b_r / b_l.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    common = _common_parser()

    sp = sub.add_parser("simulate", parents=[common], help="integrate one stroke at a given lam",
                        description="Integrate one left-to-right stroke from rest at x0 to its "
                                    "first turning point.")
    sp.add_argument("--lam", required=True, metavar="L",
                    help="bore scale lam = b_r / b_l (a finite number > 0)")
    sp.add_argument("--plot", metavar="FILE",
                    help="also draw the stroke (x(t), v(t), v(x), pressures and forces) to FILE")
    format_arg(sp, "format of --plot (default: from the suffix of FILE, else png)", None)
    sp.set_defaults(func=cmd_simulate)

    def solver_args(sp, lam0_help):
        sp.add_argument("--lam0", default="1.0", metavar="L", help=lam0_help)
        sp.add_argument("--tol", default=None, metavar="T",
                        help="tolerance on |x_max - x_s|, m (default 1e-12)")

    sp = sub.add_parser("solve", parents=[common], help="find lam with x_max(lam) = x_s",
                        description="Find the bore scale lam whose stroke turns at x_s.")
    sp.add_argument("--method", default="newton", metavar="M",
                    help="one of " + ", ".join(_methods()) + " (default newton)")
    solver_args(sp, "start value of lam (default 1.0)")
    sp.add_argument("--option", dest="options", action="append", default=[],
                    metavar="KEY=VALUE", help="an option of the method (repeatable), "
                                              "e.g. max_iter=20, s0=0.25, n_mesh=80")
    sp.set_defaults(func=cmd_solve)

    sp = sub.add_parser("compare", parents=[common], help="every method side by side",
                        description="Run every method from the same lam0 and tabulate them "
                                    "with the closed-form reference.")
    solver_args(sp, "start value of lam for every method (default 1.0)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also write the convergence figure DIR/convergence.<format>")
    format_arg(sp, "format of --plot (default png)")
    # -- compare --collection (solver study; see _cmd_compare_collection) --
    sp.add_argument("--collection", nargs="?", const="all", metavar="TAG",
                    help="every method over the solver-study collection (or its cases with "
                         "TAG); --plot DIR writes the performance and data profiles")
    # -- end compare --collection --
    sp.set_defaults(func=cmd_compare)

    sp = sub.add_parser("sweep", parents=[common], help="lam* over a grid of operating points",
                        description="Solve for lam at every point of a grid of parameter values "
                                    "(the full product of the --grid items, the last fastest), "
                                    "in parallel, into a CSV written row by row (resumable).")
    sp.add_argument("--grid", dest="grid", action="append", default=[], required=True,
                    metavar="KEY=START:STOP:NUM",
                    help="a swept parameter: NUM values from START to STOP (linspace), or "
                         "KEY=V1,V2,... (repeatable, one per key)")
    sp.add_argument("--method", default="newton", metavar="M",
                    help="one of " + ", ".join(_methods()) + " (default newton)")
    solver_args(sp, "start of a point without a solved neighbour (default 1.0; the others "
                    "start from a neighbour's lam)")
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
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="the dask scheduler, e.g. tcp://10.0.0.5:8786 (with --backend dask)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also draw maps of lam* (and of the power when c_e > 0) over the "
                         "first two swept parameters into DIR")
    format_arg(sp, "format of --plot (default png)")
    sp.add_argument("--no-progress", dest="progress", action="store_false",
                    help="no progress bar (it shows only when stderr is a terminal)")
    sp.set_defaults(func=cmd_sweep)

    sp = sub.add_parser("reproduce", parents=[_common_parser(preset_default=None)],
                        help="the paper's figures and a report against it",
                        description="Regenerate the paper's Figs. 2 (a, b) and 3 for both "
                                    "presets (paper-eq3, paper-bdc; --preset runs one), the "
                                    "lam*(x_m) figure, and report.md setting the paper's "
                                    "numbers against this project's. --params and --set "
                                    "apply over every preset.")
    sp.add_argument("--out", required=True, metavar="DIR",
                    help="output folder (created if missing; must be writable)")
    format_arg(sp, "figure format (default png)")
    sp.set_defaults(func=cmd_reproduce)
    return parser


def format_arg(sp, help_text, default="png"):
    """The ``--format png|pdf|svg`` option of a figure-writing subcommand."""
    from .plotting import FORMATS
    sp.add_argument("--format", dest="fmt", default=default, choices=FORMATS, help=help_text)


def _methods():
    from .solvers import METHODS
    return METHODS


# -- shared helpers ------------------------------------------------------------
def parse_float(key: str, text: str, rule: str = "must be a number") -> float:
    """``float(text)``, or a ParameterError naming ``key``, ``text`` and ``rule``."""
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ParameterError(key, text, rule) from None


def split_item(flag: str, item: str, example: str) -> tuple[str, str]:
    """``"KEY=VALUE"`` -> ``(KEY, VALUE)``, or a ParameterError naming ``flag``."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ParameterError(flag, item, f"must have the form KEY=VALUE, e.g. {example}")
    return key.strip(), text.strip()


def parse_set_items(items: Sequence[str]) -> dict[str, float]:
    """``["KEY=VALUE", ...]`` -> ``{KEY: float(VALUE)}``; later items win.

    Raises
    ------
    ParameterError
        On an item without ``=`` or without a key, an unknown key (the message
        lists the valid ones) or a value that is not a number.
    """
    valid = EngineParams.keys()
    out: dict[str, float] = {}
    for item in items:
        key, text = split_item("--set", item, "x_m=0.03")
        if key not in valid:
            raise ParameterError(key, text, f"unknown key; valid keys: {', '.join(valid)}")
        out[key] = parse_float(key, text)
    return out


def load_params(args: argparse.Namespace) -> EngineParams:
    """The parameters of ``args``: preset, then ``--params`` file, then ``--set`` items.

    All ``--set`` items are applied in one ``replace``, so the rules see the
    final set (``--set x_s=0.03 --set x_m=0.04`` works in either order).
    """
    p = EngineParams.from_preset(args.preset)
    if args.params is not None:
        p = EngineParams.from_toml(args.params, base=p)
    changes = parse_set_items(args.set_items)
    return p.replace(**changes) if changes else p


def writable_folder(key: str, folder: str | os.PathLike, value: str | None = None) -> Path:
    """``folder``, created if missing, after checking that a file can be written in it.

    Raises
    ------
    ParameterError
        Naming ``key`` and ``value`` (default: the folder) when the folder
        cannot be made or written in.
    """
    path = Path(folder)
    where = "" if value is None else f"its folder {str(path)!r} "

    def bad(reason):
        return ParameterError(key, str(path) if value is None else value,
                              f"{where}must be a writable folder ({reason})")
    if path.exists() and not path.is_dir():
        raise bad("it is a file")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".linear-engine-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise bad(exc.strerror or type(exc).__name__) from None
    return path


def print_json(result_dict: dict, p: EngineParams) -> None:
    """One JSON document: the result's fields plus ``"params"``."""
    doc = dict(result_dict)
    doc["params"] = p.to_dict()
    print(json.dumps(jsonable(doc), allow_nan=False))


def print_summary(rows: Sequence[tuple[str, str]]) -> None:
    """Aligned ``name : value unit`` lines."""
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}} : {value}")


# -- subcommands -----------------------------------------------------------------
def cmd_simulate(args: argparse.Namespace) -> int:
    """``linear-engine simulate --lam L``: one stroke."""
    from .stroke import simulate

    p = load_params(args)
    lam = parse_float("lam", args.lam, "must be a finite number > 0")
    if not math.isfinite(lam) or lam <= 0:
        raise ParameterError("lam", lam, "must be a finite number > 0")
    plot_file = None
    if args.plot is not None:
        from .plotting import figure_path
        plot_file, fmt = figure_path(args.plot, args.fmt)
        if plot_file.is_dir():
            raise ParameterError("--plot", args.plot, "must be a file name, not a folder")
        writable_folder("--plot", plot_file.parent, args.plot)
    elif args.fmt is not None:
        raise ParameterError("--format", args.fmt, "needs --plot FILE")
    s = simulate(p, lam, options=sim_options(args))
    if plot_file is not None:
        from .plotting import stroke_figure
        plot_file = stroke_figure(p, s, plot_file, fmt)
    if args.json:
        doc = s.to_dict()
        if plot_file is not None:
            doc["plot"] = str(plot_file)
        print_json(doc, p)
        return EXIT_OK
    print_summary([
        ("preset", args.preset + (f" + {args.params}" if args.params else "")
         + (" + --set" if args.set_items else "")),
        ("lam", f"{s.lam:.10g}"),
        ("x_max", f"{s.x_max:.10g} m ({s.x_max * 1e3:.7g} mm)"),
        ("|x_max - x_s|", f"{abs(s.x_max - p.x_s):.4g} m (x_s = {p.x_s:.10g} m)"),
        ("t_turn", f"{s.t_turn * 1e3:.7g} ms"),
        ("dx_max/dlam", f"{s.dx_max_dlam:.7g} m"),
        ("energy_out", f"{s.energy_out:.7g} J"),
        ("moves", "yes" if s.moves else "no (net force at x0 <= 0: x_max = x0)"),
    ] + ([("plot", str(plot_file))] if plot_file is not None else []))
    return EXIT_OK


def sim_options(args: argparse.Namespace):
    """The ``SimOptions`` of ``--sim KEY=VALUE`` items (None without any)."""
    import dataclasses
    from .stroke import SimOptions
    items = _parse_options(getattr(args, "sim_items", []))
    if not items:
        return None
    valid = [f.name for f in dataclasses.fields(SimOptions)]
    for key, value in items.items():
        if key not in valid:
            raise ParameterError(key, value, f"unknown integrator option; valid: {', '.join(valid)}")
    try:
        return SimOptions(**items)
    except TypeError as exc:
        raise ParameterError("--sim", " ".join(args.sim_items), str(exc)) from None


def _solver_inputs(args) -> tuple[float, float | None]:
    lam0 = parse_float("lam0", args.lam0, "must be a finite number > 0")
    tol = None if args.tol is None else parse_float("tol", args.tol, "must be a finite number > 0")
    return lam0, tol


def _parse_options(items: Sequence[str]) -> dict[str, Any]:
    """``["KEY=VALUE"]`` -> options; values become int, float, bool or stay text."""
    out: dict[str, Any] = {}
    for item in items:
        key, text = split_item("--option", item, "max_iter=20")
        value: Any = text
        if text.lower() in ("true", "false"):
            value = text.lower() == "true"
        else:
            for conv in (int, float):
                try:
                    value = conv(text)
                    break
                except ValueError:
                    pass
        out[key] = value
    return out


def _solve_rows(r, p: EngineParams) -> list[tuple[str, str]]:
    rows = [("method", r.method), ("converged", "yes" if r.converged else "NO"),
            ("lam", f"{r.lam:.12g}"),
            ("kickback bore", f"{r.lam * p.b_l * 1e3:.6g} mm (b_r = lam * b_l)"),
            ("x_max", f"{r.x_max:.12g} m"),
            ("|x_max - x_s|", f"{abs(r.residual):.3g} m (tol {r.tol:g} m)"),
            ("iterations", str(r.iterations)), ("n_sim", str(r.n_sim)),
            ("time", f"{r.time_s * 1e3:.1f} ms"), ("t_turn", f"{r.t_turn * 1e3:.6g} ms"),
            ("frequency", f"{r.frequency:.6g} Hz (1 / (2 t_turn))"),
            ("energy_out", f"{r.energy_out:.6g} J per stroke (c_e = {p.c_e:g} N s/m)"),
            ("power", f"{r.power:.6g} W (energy_out / t_turn)")]
    return rows + [("message", r.message)]


def cmd_solve(args: argparse.Namespace) -> int:
    """``linear-engine solve --method M --lam0 L --tol T``."""
    from .solvers import DEFAULT_TOL, solve

    p = load_params(args)
    lam0, tol = _solver_inputs(args)
    r = solve(p, args.method, lam0=lam0, tol=DEFAULT_TOL if tol is None else tol,
              sim_options=sim_options(args),
              **_parse_options(args.options))
    if args.json:
        print_json(r.to_dict(), p)
    else:
        print_summary(_solve_rows(r, p))
    return EXIT_OK if r.converged else EXIT_FAILED


def cmd_compare(args: argparse.Namespace) -> int:
    """``linear-engine compare``: every method from the same lam0."""
    from .comparison import PAPER_LAM, compare
    from .solvers import DEFAULT_TOL

    if getattr(args, "collection", None) is not None:      # compare --collection
        return _cmd_compare_collection(args)
    p = load_params(args)
    lam0, tol = _solver_inputs(args)
    plot_dir = writable_folder("--plot", args.plot) if args.plot is not None else None
    c = compare(p, lam0=lam0, tol=DEFAULT_TOL if tol is None else tol,
                sim_options=sim_options(args))
    plot_file = None
    if plot_dir is not None:
        from .plotting import convergence_figure
        plot_file = convergence_figure(c, p, plot_dir / "convergence", args.fmt)
    if args.json:
        doc = c.to_dict()
        if plot_file is not None:
            doc["plot"] = str(plot_file)
        print_json(doc, p)
        return EXIT_OK if c.all_converged else EXIT_FAILED
    ref = c.lam_ref
    print(f"preset {args.preset}: lam with x_max(lam) = x_s = {p.x_s} m, from lam0 = {lam0:g}, "
          f"tol = {c.tol:g} m")
    head = ("method", "lam", "|lam - lam*|", "|x_max - x_s| m", "iter", "n_sim", "time ms",
            "converged")
    rows = [head]
    for r in c.results:
        err = f"{abs(r.lam - ref):.1e}" if math.isfinite(ref) and math.isfinite(r.lam) else "-"
        rows.append((r.method, f"{r.lam:.12f}", err, f"{abs(r.residual):.1e}", str(r.iterations),
                     str(r.n_sim), f"{r.time_s * 1e3:.1f}", "yes" if r.converged else "NO"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    for row in rows:
        print("  ".join(cell.rjust(w) if i else cell.ljust(w)
                        for i, (cell, w) in enumerate(zip(row, widths))))
    if math.isfinite(ref):
        print(f"closed-form reference lam* = {ref:.13f} (docs/reference.md)")
    for r in c.results:
        if not r.converged:
            print(f"{r.method}: {r.message}")
    print(f"The paper reports lam = {PAPER_LAM}; its printed Eq. 3 cannot give it (lam* < "
          f"sqrt(p_l/p_r) = {p.lam_bound:.4f} here). The reading p_l at x = +x_s does: "
          "try --preset paper-bdc, and `linear-engine reproduce` for the paper's figures.")
    if plot_file is not None:
        print(f"convergence figure: {plot_file}")
    return EXIT_OK if c.all_converged else EXIT_FAILED


# -- compare --collection (solver study) ---------------------------------------
def _cmd_compare_collection(args: argparse.Namespace) -> int:
    """``linear-engine compare --collection [TAG]``: every method over the collection.

    Exit 0 when the study ran (failures are its results, in the table), 2 on bad input.
    """
    from . import collection
    from .solvers import DEFAULT_TOL
    from .study import run_study

    if args.params or args.set_items or args.sim_items:
        raise ParameterError("--collection", args.collection, "does not combine with "
                             "--params, --set or --sim (every case carries its parameters)")
    lam0, tol = _solver_inputs(args)
    tag = None if args.collection == "all" else args.collection
    cases = collection.cases(tag)
    plot_dir = writable_folder("--plot", args.plot) if args.plot is not None else None
    res = run_study(cases, tol=DEFAULT_TOL if tol is None else tol, lam0=lam0,
                    progress=not args.json)
    plots = []
    if plot_dir is not None:
        from .study_figures import profile_figures
        plots = profile_figures(res, plot_dir, args.fmt)
    if args.json:
        doc = res.to_dict()
        doc["tag"], doc["lam0"] = tag, lam0
        doc["plots"] = [str(f) for f in plots]
        print(json.dumps(jsonable(doc), allow_nan=False))
        return EXIT_OK
    print(f"{len(cases)} cases{f' tagged {tag}' if tag else ''}, lam0 = {lam0:g}, "
          f"tol = {res.tol:g} m; solved = converged and |x_max - x_s| <= 10 tol by the "
          "reference; strokes and ms are medians over the solved cases")
    print(res.table())
    for f in plots:
        print(f"figure: {f}")
    return EXIT_OK
# -- end compare --collection --


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``linear-engine reproduce --out DIR``: the paper's figures and report.md."""
    from .reproduction import reproduce

    out = writable_folder("--out", args.out)
    res = reproduce(out, args.fmt, names=(args.preset,) if args.preset else None,
                    params_file=args.params, changes=parse_set_items(args.set_items))
    if args.json:
        print(json.dumps(jsonable(res), allow_nan=False))
        return EXIT_OK if res["all_converged"] else EXIT_FAILED
    paper = res["paper"]
    print(f"paper: lam = {paper['lam']}, kickback bore {paper['bore_m'] * 1e3:.6g} mm, "
          "iterations not given")
    for name, d in res["presets"].items():
        runs = ", ".join(f"from lam0 = {r['lam0']:g}: lam = {r['lam']:.12g} in "
                         f"{r['iterations']} iterations"
                         + ("" if r["converged"] else " (NOT converged)")
                         for r in d["runs"])
        print(f"{name}: closed-form lam* = {d['lam_star']:.12g} "
              f"(bore {d['bore_star_mm']:.6g} mm); heuristic {runs}")
    for key, path in res["paths"].items():
        print(f"wrote {path}")
    return EXIT_OK if res["all_converged"] else EXIT_FAILED


_SWEEP_KEYS = {"out": "--out", "resume": "--resume", "workers": "--workers",
               "scheduler": "--scheduler", "backend": "--backend"}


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


def cmd_sweep(args: argparse.Namespace) -> int:
    """``linear-engine sweep --grid KEY=START:STOP:NUM ... --out FILE.csv``."""
    from .solvers import DEFAULT_TOL
    from .sweep import parse_grid, sweep

    p = load_params(args)
    grid = parse_grid(args.grid)
    lam0, tol = _solver_inputs(args)
    options = _parse_options(args.options)
    workers = _parse_workers(args.workers)
    if args.backend == "dask" and args.scheduler is None:
        raise ParameterError("--scheduler", None, "is required with --backend dask "
                             "(the scheduler's address, e.g. tcp://host:8786)")
    if args.backend == "local" and args.scheduler is not None:
        raise ParameterError("--scheduler", args.scheduler, "needs --backend dask")
    if args.backend == "dask" and workers is not None:
        raise ParameterError("--workers", args.workers, "applies to --backend local only "
                             "(a dask cluster has its own workers)")
    out = Path(args.out)
    if out.is_dir():
        raise ParameterError("--out", args.out, "must be a file name, not a folder")
    writable_folder("--out", out.parent, args.out)
    plot_dir = writable_folder("--plot", args.plot) if args.plot is not None else None
    try:
        table = sweep(p, grid, method=args.method, workers=workers, out=out, resume=args.resume,
                      progress=args.progress, backend=args.backend, scheduler=args.scheduler,
                      lam0=lam0, tol=DEFAULT_TOL if tol is None else tol,
                      sim_options=sim_options(args), **options)
    except ParameterError as exc:
        if exc.key in _SWEEP_KEYS:
            raise ParameterError(_SWEEP_KEYS[exc.key], args.out if exc.key in ("out", "resume")
                                 else exc.value, exc.rule) from None
        raise
    except (OSError, RuntimeError) as exc:     # a write that failed, a worker that died
        detail = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        _print_error(f"sweep into {args.out} stopped: {detail}; the rows written so far are "
                     "kept: fix the cause and run the same command with --resume")
        return EXIT_FAILED
    except KeyboardInterrupt:
        from .sweep import read_sweep
        try:
            n = len(read_sweep(out))
        except (OSError, ParameterError):
            n = 0
        print(f"{PROG}: interrupted: {n} points are in {out}; run the same command with "
              "--resume to finish", file=sys.stderr)
        return 130
    plots, note = [], None
    if plot_dir is not None:
        from .plotting import sweep_figures
        plots, note = sweep_figures(table, p, plot_dir, args.fmt)
    failed = table.failed
    if args.json:
        doc = {"out": str(out), "grid": table.grid, "method": args.method,
               "n_points": len(table), "n_converged": len(table) - len(failed),
               "n_failed": len(failed), "n_resumed": table.n_resumed,
               "n_computed": table.n_computed, "all_converged": not failed,
               "elapsed_s": table.elapsed_s, "workers": table.workers,
               "backend": table.backend, "sweep_id": table.sweep_id,
               "plots": [str(f) for f in plots], "plot_note": note, "rows": list(table)}
        print_json(doc, p)
        return EXIT_OK if not failed else EXIT_FAILED
    shape = " x ".join(f"{len(v)} {k}" for k, v in table.grid.items())
    rate = table.n_computed / table.elapsed_s if table.elapsed_s > 0 else math.nan
    rows = [("points", f"{len(table)} ({shape})"),
            ("converged", f"{len(table) - len(failed)}" + (f", {len(failed)} NOT" if failed
                                                            else " (all)")),
            ("computed", (f"{table.n_computed} in {table.elapsed_s:.3g} s ({rate:.4g} points/s, "
                          f"{table.workers} {'dask thread' if table.backend == 'dask' else 'worker'}"
                          f"{'s' if table.workers != 1 else ''})" if table.n_computed else
                          "none (every point was in the CSV)")
             + (f"; {table.n_resumed} kept from the CSV" if table.n_resumed else "")),
            ("out", str(out))]
    conv = [r for r in table if r["converged"]]
    if conv:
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
        rows.append(("first failure", f"index {r['index']} ({at}): {r['message']}"))
    print_summary(rows)
    return EXIT_OK if not failed else EXIT_FAILED


# -- entry point -----------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``linear-engine`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    from .stroke import IntegrationError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # --help (0) or a usage error (2, already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ParameterError as exc:
        _print_error(str(exc))
        return EXIT_BAD_INPUT
    except IntegrationError as exc:
        _print_error(str(exc))
        return EXIT_FAILED
    except OSError as exc:             # e.g. a disk that fills up while writing
        _print_error(f"{exc.filename or 'output'}: {exc.strerror or exc}")
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
