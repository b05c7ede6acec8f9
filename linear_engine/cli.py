"""The ``linear-engine`` command.

Every subcommand takes the shared options of :func:`_common_parser`
(``--preset``, ``--params``, ``--set``, ``--json``) and is one function
``cmd_<name>(args) -> int`` plus one entry in :func:`build_parser`.

Exit codes: 0 success; 1 a computation that did not succeed (a solver that
did not converge, a failed integration); 2 bad input. Errors are one line on
stderr, ``linear-engine: error: <key> = <value>: <rule>``, never a traceback.

Every option that writes (``--out``, ``--plot``) is checked by :func:`check_output`
before anything runs, and an option that the chosen mode of a command would not
use (``--format`` without ``--plot``, the cycle's ``--free`` with the stroke, ...)
is refused rather than ignored. ``linear-engine --version`` prints the version; a
bare ``linear-engine`` is a usage error whose line lists the commands.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any, Callable, NoReturn, Sequence

from .io import FORMATS, check_folder, jsonable
from .params import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError, read_toml
from .sweeps.store import one_line as _one_line

__all__ = ["main", "build_parser", "load_params", "parse_set_items"]

PROG = "linear-engine"
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


# -- argument parsing --------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        _print_error(message)
        raise SystemExit(EXIT_BAD_INPUT)


def _print_error(message: str) -> None:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)


class _Given(argparse.Action):
    """``store`` that also records its ``dest`` in ``namespace.given``.

    A value typed on the command line can then be told from the default, so
    that an option the chosen mode does not use is refused, not ignored.
    """

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        setattr(namespace, "given", set(getattr(namespace, "given", ())) | {self.dest})


def _given(args: argparse.Namespace, dest: str) -> bool:
    """Whether the option of ``dest`` was on the command line (a :class:`_Given` option)."""
    return dest in getattr(args, "given", ())


def _common_parser(preset_default: str | None = DEFAULT_PRESET) -> argparse.ArgumentParser:
    """The options every subcommand shares (a parent parser).

    ``preset_default=None`` (for ``reproduce``) means every preset.
    """
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("parameters and output")
    g.add_argument("--preset", default=preset_default, metavar="NAME", action=_Given,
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
                                            "the kickback bore scale lam = b_r / b_l.",
                     epilog=f"'{PROG} COMMAND --help' shows the options of a command.")
    from . import __version__
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                        help="print the version and exit")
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

    def solver_args(sp, lam0_help, lam0_default=None):
        sp.add_argument("--lam0", default=lam0_default, metavar="L", help=lam0_help)
        sp.add_argument("--tol", default=None, metavar="T",
                        help="tolerance on |x_max - x_s|, m (default 1e-12)")

    sp = sub.add_parser("solve", parents=[common], help="find lam with x_max(lam) = x_s",
                        description="Find the bore scale lam whose stroke turns at x_s.")
    sp.add_argument("--method", default="newton", metavar="M",
                    help="one of " + ", ".join(_methods()) + " (default newton)")
    solver_args(sp, "start value of lam (default 1.0, or the nearer of lam_min, lam_max "
                    "when 1.0 lies outside them)")
    sp.add_argument("--option", dest="options", action="append", default=[],
                    metavar="KEY=VALUE", help="an option of the method (repeatable), "
                                              "e.g. max_iter=20, s0=0.25, n_mesh=80")
    sp.set_defaults(func=cmd_solve)

    sp = sub.add_parser("compare", parents=[common], help="every method side by side",
                        description="Run every method from the same lam0 and tabulate them "
                                    "with the closed-form reference. With --problem cycle: "
                                    "every design method of the periodic cycle.")
    solver_args(sp, "start value of lam for every method (default as for solve; cycle: "
                    "estimated)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also write the convergence figure DIR/convergence.<format>")
    format_arg(sp, "format of --plot (default png)")
    _problem_args(sp)
    # -- compare --collection (solver study; see _cmd_compare_collection) --
    sp.add_argument("--collection", nargs="?", const="all", metavar="TAG",
                    help="every method over the solver-study collection (or its cases with "
                         "TAG); --plot DIR writes the performance and data profiles")
    # -- end compare --collection --
    sp.set_defaults(func=cmd_compare)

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
    _problem_args(sp)
    sp.add_argument("--method", default="newton", metavar="M",
                    help="one of " + ", ".join(_methods()) + " (default newton); cycle: one "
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
    _cycle_parser(sub, common)
    _sensitivity_parser(sub, common)
    _optimize_parser(sub, common)
    _optimal_load_parser(sub, common)
    # each command and its one-line help, for the error of a bare `linear-engine`
    parser.commands = [(a.dest, a.help) for a in sub._choices_actions]
    return parser


def _problem_args(sp) -> None:
    """``--problem`` and the cycle's ``--free``, ``--x-l``, ``--x-r``, ``--start``
    (sweep and compare)."""
    sp.add_argument("--problem", default="stroke", metavar="P",
                    help="stroke (lam* of the stroke from rest, default) or cycle (the periodic "
                         "cycle's design: lam and the --free key with turning points "
                         "--x-l/--x-r)")
    sp.add_argument("--free", default=None, metavar="KEY",
                    help="the cycle's second unknown (default c_e; --problem cycle)")
    sp.add_argument("--x-l", dest="x_l", default=None, metavar="X",
                    help="the cycle's left turning point, m (default -x_s)")
    sp.add_argument("--x-r", dest="x_r", default=None, metavar="X",
                    help="the cycle's right turning point, m (default +x_s)")
    sp.add_argument("--start", default=None, metavar="V",
                    help="the cycle's start of the free key (default: estimated from the "
                         "energy invariant; a sweep's other points start from a neighbour)")


#: Why each of the cycle's options means nothing to the stroke (its error's reason).
_CYCLE_ONLY = {"--free": "the stroke has one unknown, lam",
               "--start": "the stroke has one unknown, lam",
               "--x-l": "the stroke starts from rest at x0: --set x0=X",
               "--x-r": "the stroke's target is x_s: --set x_s=X"}


def _refuse_cycle_options(args, flags: Sequence[str]) -> None:
    """The cycle's ``flags`` (None when not given) refused with ``--problem stroke``."""
    if args.problem != "stroke":
        return
    for flag in flags:
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None:
            raise ParameterError(flag, value, f"applies to --problem cycle only, not to "
                                 f"--problem stroke ({_CYCLE_ONLY[flag]})")


def _check_problem(args) -> bool:
    """Whether ``args`` ask for the cycle; the cycle's flags refused with the stroke."""
    if args.problem not in ("stroke", "cycle"):
        raise ParameterError("--problem", args.problem, "must be one of stroke, cycle")
    _refuse_cycle_options(args, ("--free", "--x-l", "--x-r", "--start"))
    return args.problem == "cycle"


def _check_combinations(args: argparse.Namespace) -> None:
    """Options that only some mode of a command uses, refused in the others.

    Every command with ``--plot`` uses ``--format`` only with it (reproduce,
    without ``--plot``, always writes its figures).
    """
    if hasattr(args, "plot") and args.plot is None and _given(args, "fmt"):
        raise ParameterError("--format", args.fmt, "needs --plot: without --plot no figure is "
                             "written")


def format_arg(sp, help_text, default="png"):
    """The ``--format png|pdf|svg`` option of a figure-writing subcommand.

    Recorded as given (:class:`_Given`): without ``--plot`` it is refused
    (:func:`_check_combinations`).
    """
    sp.add_argument("--format", dest="fmt", default=default, choices=FORMATS, action=_Given,
                    help=help_text)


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


def parse_optional(key: str, text: str | None) -> float | None:
    """:func:`parse_float` of an option that may be absent (None stays None)."""
    return None if text is None else parse_float(key, text)


def split_item(flag: str, item: str, example: str) -> tuple[str, str]:
    """``"KEY=VALUE"`` -> ``(KEY, VALUE)``, or a ParameterError naming ``flag``."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ParameterError(flag, item, f"must have the form KEY=VALUE, e.g. {example}")
    return key.strip(), text.strip()


def parse_set_items(items: Sequence[str]) -> dict[str, Any]:
    """``["KEY=VALUE", ...]`` -> ``{KEY: float(VALUE)}``; later items win.

    The value of a key that is not a parameter stays text: the library's
    check of the keys (``EngineParams.replace``) names it with the valid ones.

    Raises
    ------
    ParameterError
        On an item without ``=`` or without a key, or a value that is not a number.
    """
    valid = EngineParams.keys()
    out: dict[str, Any] = {}
    for item in items:
        key, text = split_item("--set", item, "x_m=0.03")
        out[key] = parse_float(key, text) if key in valid else text
    return out


def load_params(args: argparse.Namespace) -> EngineParams:
    """The parameters of ``args``: preset, then ``--params`` file, then ``--set`` items.

    All ``--set`` items are applied in one ``replace``, so the rules see the
    final set (``--set x_s=0.03 --set x_m=0.04`` works in either order).
    Where each key that was not set comes from (the preset, the file) is kept
    in ``args.origins`` for :func:`main`'s error line.
    """
    changes = parse_set_items(args.set_items)
    args.origins = {k: f"the preset {args.preset}" for k in EngineParams.keys()}
    p = EngineParams.from_preset(args.preset)
    if args.params is not None:
        items = read_toml(args.params)
        args.origins.update((k, f"the file {args.params}") for k in items)
        for k in changes:
            args.origins.pop(k, None)
        p = EngineParams.from_dict(items, base=p)
    for k in changes:
        args.origins.pop(k, None)
    return p.replace(**changes) if changes else p


def _with_origin(exc: ParameterError, args: argparse.Namespace) -> str:
    """The library's error, plus where its value came from when the user did not type it."""
    origin = getattr(args, "origins", {}).get(exc.key)
    if origin is None:
        return str(exc)
    return (f"{exc} ({exc.key} = {exc.value!r} came from {origin}, not from the command "
            f"line: set it with --set {exc.key}=VALUE)")


def check_output(option: str, value: str | os.PathLike, *, folder: bool) -> Path:
    """The path of an option that writes (``--out``, ``--plot``), checked; creates nothing.

    One rule for every such option of every command: the folder that is to
    hold the output must exist. For a FILE (``sweep --out``, ``simulate
    --plot``) that is its folder; for a DIR (``--plot DIR``, ``reproduce --out
    DIR``) it is DIR's parent: DIR itself is created when the output is written,
    as ``mkdir DIR`` would, never with missing parents, so that a mistyped path
    is refused instead of becoming a tree of new folders.

    Parameters
    ----------
    option : str
        The option, as the error names it (e.g. ``"--out"``).
    value : str or Path
        The path as given.
    folder : bool
        True when ``value`` names a folder to write into, False for a file.

    Returns
    -------
    Path
        ``value`` as a Path.

    Raises
    ------
    ParameterError
        Naming ``option`` and ``value``: a file where a folder should be, a
        folder that cannot be written (:func:`linear_engine.io.check_folder`), or
        a folder that does not exist.
    """
    text = os.fspath(value)
    path = Path(text)
    # check_folder first: a file on the way or a read-only folder is the real cause
    if folder:
        check_folder(option, path)
    else:
        check_folder(option, path.parent, text)
    if not path.parent.is_dir():
        made = f"; {option} makes the folder {path.name!r} in an existing one, not its parents" \
            if folder else ""
        raise ParameterError(option, text, f"the folder {os.fspath(path.parent)!r} does not "
                             f"exist: create it first{made}")
    return path


def writable_folder(key: str, folder: str | os.PathLike, value: str | None = None) -> Path:
    """:func:`linear_engine.io.check_folder`, then the folder is created (for writers that
    do not make it): call it when the output is written, after :func:`check_output`."""
    path = check_folder(key, folder, value)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(key, str(folder) if value is None else value,
                             f"must be a writable folder ({exc.strerror or exc})") from None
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
    plot_file = None
    if args.plot is not None:
        from .io import figure_path
        try:
            plot_file, fmt = figure_path(args.plot, args.fmt)
        except ParameterError as exc:      # the library's rule, under the option's name
            raise ParameterError({"path": "--plot", "format": "--format"}.get(exc.key, exc.key),
                                 exc.value, exc.rule) from None
        check_output("--plot", args.plot, folder=False)
    s = simulate(p, lam, options=sim_options(args))
    if plot_file is not None:
        from .plotting import stroke_figure
        plot_file = stroke_figure(s, p, plot_file, fmt)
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
        # the net force at x0 falls with lam and f_f and grows with q_in: one advice holds
        ("moves", "yes" if s.moves else "no (net force at x0 <= 0: x_max = x0; lower lam or "
                                        "f_f, or raise q_in)"),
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


def _solver_inputs(args) -> tuple[float | None, float | None]:
    """``--lam0`` and ``--tol`` as numbers (None where not given: the library's defaults)."""
    rule = "must be a finite number > 0"
    lam0 = None if args.lam0 is None else parse_float("lam0", args.lam0, rule)
    tol = None if args.tol is None else parse_float("tol", args.tol, rule)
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
            ("cause", r.cause.value),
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

    if _check_problem(args):
        if getattr(args, "collection", None) is not None:
            raise ParameterError("--collection", args.collection, "applies to --problem "
                                 "stroke only (the solver study is of the stroke)")
        return _cmd_compare_cycle(args)
    if getattr(args, "collection", None) is not None:      # compare --collection
        return _cmd_compare_collection(args)
    p = load_params(args)
    lam0, tol = _solver_inputs(args)
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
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
    print(f"preset {args.preset}: lam with x_max(lam) = x_s = {p.x_s} m, from lam0 = {c.lam0:g}, "
          f"tol = {c.tol:g} m")
    head = ("method", "lam", "|lam - lam*|", "|x_max - x_s| m", "iter", "n_sim", "time ms",
            "cause")
    rows = [head]
    for r in c.results:
        err = f"{abs(r.lam - ref):.1e}" if math.isfinite(ref) and math.isfinite(r.lam) else "-"
        rows.append((r.method, f"{r.lam:.12f}", err, f"{abs(r.residual):.1e}", str(r.iterations),
                     str(r.n_sim), f"{r.time_s * 1e3:.1f}", r.cause.value))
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

    if _given(args, "preset") or args.params or args.set_items or args.sim_items:
        raise ParameterError("--collection", args.collection, "does not combine with "
                             "--preset, --params, --set or --sim (every case carries its "
                             "parameters)")
    lam0, tol = _solver_inputs(args)
    lam0 = 1.0 if lam0 is None else lam0          # the study starts every case there (clipped)
    tag = None if args.collection == "all" else args.collection
    cases = collection.cases(tag)
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
    res = run_study(cases, tol=DEFAULT_TOL if tol is None else tol, lam0=lam0,
                    progress=not args.json)
    plots = []
    if plot_dir is not None:
        from .plotting import profile_figures
        plots = profile_figures(res, writable_folder("--plot", plot_dir), args.fmt)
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

    if args.sim_items:
        raise ParameterError("--sim", " ".join(args.sim_items), "does not apply to reproduce "
                             "(the paper's numbers are computed with the default integrator "
                             "options)")
    out = check_output("--out", args.out, folder=True)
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
    from .sweeps.problems import problem_of
    from .sweeps.runner import check_sweep      # the checks sweep() runs first, without writing
    check_sweep(p, grid, method, workers, out, resume, backend, scheduler,
                problem_of(problem, free, x_l, x_r), solve_options, batch)


def cmd_sweep(args: argparse.Namespace) -> int:
    """``linear-engine sweep --grid KEY=START:STOP:NUM ... --out FILE.csv``."""
    import logging

    from .solvers import DEFAULT_TOL
    from .sweeps import parse_grid, read_sweep, sweep

    p = load_params(args)
    grid = parse_grid(args.grid)
    cycle = args.problem == "cycle"
    if args.lam0 is None and not cycle:
        args.lam0 = "1.0"
    lam0 = parse_optional("lam0", args.lam0)
    tol = parse_optional("tol", args.tol)
    problem_args = dict(problem=args.problem, free=args.free, x_l=parse_optional("x_l", args.x_l),
                        x_r=parse_optional("x_r", args.x_r))
    starts = {k: v for k, v in (("lam0", lam0), ("start", parse_optional("start", args.start)))
              if v is not None}
    if tol is not None or not cycle:
        starts["tol"] = DEFAULT_TOL if tol is None else tol
    options = _parse_options(args.options)
    for key in options:
        if key in ("lam0", "tol", "start", "sim_options", *problem_args):
            raise ParameterError("--option", key, "is not a method option: use its own flag "
                                 f"(--{key.replace('_', '-')})")
    workers = _parse_workers(args.workers)
    out = Path(args.out)
    kwargs = dict(method=args.method, workers=workers, out=out, resume=args.resume,
                  backend=args.backend, scheduler=args.scheduler, batch=args.batch,
                  **problem_args, **starts, sim_options=sim_options(args), **options)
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
        _print_error(f"sweep into {args.out} stopped: {detail}; the rows written so far are "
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
        from .plotting import sweep_figures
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
    rows = [("points", f"{len(table)} ({shape})"),
            ("converged", f"{table.n_converged}" + (f", {len(failed)} NOT" if failed
                                                   else " (all)")),
            ("computed", (f"{table.n_computed} in {table.elapsed_s:.3g} s ({rate:.4g} points/s, "
                          f"{table.workers} {'dask thread' if table.backend == 'dask' else 'worker'}"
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


def _cmd_compare_cycle(args: argparse.Namespace) -> int:
    """``linear-engine compare --problem cycle``: every cycle design method side by side."""
    from .cycle_comparison import compare_cycle
    from .cycle_solvers import DEFAULT_CYCLE_TOL
    from .plotting.sweep_maps import PARAM_UNITS

    p = load_params(args)
    tol = parse_optional("tol", args.tol)
    free = "c_e" if args.free is None else args.free
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
    c = compare_cycle(p, free=free, x_l=parse_optional("x_l", args.x_l),
                      x_r=parse_optional("x_r", args.x_r), lam0=parse_optional("lam0", args.lam0),
                      start=parse_optional("start", args.start),
                      tol=DEFAULT_CYCLE_TOL if tol is None else tol, options=sim_options(args))
    plot_file = None
    if plot_dir is not None:
        from .plotting.cycle_convergence import cycle_convergence_figure
        plot_file = cycle_convergence_figure(c, plot_dir / "cycle_convergence", args.fmt)
    code = EXIT_OK if c.all_converged else EXIT_FAILED
    if args.json:
        doc = c.to_dict()
        if plot_file is not None:
            doc["plot"] = str(plot_file)
        print_json(doc, p)
        return code
    unit = PARAM_UNITS.get(free, "")
    print(f"preset {args.preset}: the periodic cycle's lam and {free} with x_L = {c.x_l:g} m, "
          f"x_R = {c.x_r:g} m, tol = {c.tol:g} m")
    head = ("method", "lam", f"{free} {unit}".strip(), "|residual| m", "invariant", "iter",
            "n_sim", "time ms", "cause")
    if c.has_reference:
        head = head[:3] + ("|lam/lam*-1|", f"|{free}/{free}*-1|") + head[3:]
    rows = [head]
    for r in c.results:
        res = max((abs(v) for v in r.residual), default=math.nan)
        value = math.nan if r.free_value is None else r.free_value
        cells = [r.method, f"{r.lam:.12f}", f"{value:.10g}"]
        if c.has_reference:
            cells += [f"{e:.1e}" for e in c.errors(r)]
        cells += [f"{res:.1e}", f"{c.invariant_error(r):.1e}", str(r.iterations), str(r.n_sim),
                  f"{r.time_s * 1e3:.1f}", r.cause]
        rows.append(tuple(cells))
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    for row in rows:
        print("  ".join(cell.rjust(w) if i else cell.ljust(w)
                        for i, (cell, w) in enumerate(zip(row, widths))))
    print("invariant: (E_e + E_cf + 2 f_f (x_R - x_L)) / (q_in (1 - ((x_m + x_L)/(x_m + x_R))"
          "^(n-1))) - 1, exact at periodicity (docs/cycle.md)")
    if c.has_reference:
        print(f"closed-form reference: lam* = {c.lam_ref:.13g}, {free}* = {c.free_ref:.13g} "
              f"{unit} (the invariant and the stroke's lam*, docs/reference.md)")
    spread = c.spread
    if math.isfinite(spread[0]):
        print(f"spread between the converged methods: lam {spread[0]:.1e}, {free} "
              f"{spread[1]:.1e} (relative)")
    for r in c.results:
        if not r.converged:
            print(f"{r.method}: {r.message}")
    if plot_file is not None:
        print(f"convergence figure: {plot_file}")
    return code


def _cycle_sweep_rows(table, conv: Sequence[dict]) -> list[tuple[str, str]]:
    """The summary's ranges over the converged points of a cycle sweep."""
    from .plotting.sweep_maps import PARAM_UNITS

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


# -- cycle ------------------------------------------------------------------------
def _cycle_parser(sub, common) -> None:
    """The ``cycle`` subcommand's options."""
    sp = sub.add_parser("cycle", parents=[common], help="the periodic cycle (power + return stroke)",
                        description="Design: lam and one free key (default c_e) whose periodic "
                                    "cycle turns at x_L and x_R. With --operating-point: where "
                                    "the engine settles at a given lam (unknown x_L).")
    sp.add_argument("--free", default=None, metavar="KEY",
                    help="the design's second unknown (default c_e; not with --operating-point)")
    sp.add_argument("--x-l", dest="x_l", default=None, metavar="X",
                    help="left turning point, m (default -x_s; the start with --operating-point)")
    sp.add_argument("--x-r", dest="x_r", default=None, metavar="X",
                    help="right turning point, m (default +x_s)")
    sp.add_argument("--lam0", default=None, metavar="L",
                    help="start of lam (default: from the strokes' energy balances)")
    sp.add_argument("--start", default=None, metavar="V",
                    help="start of the free key (default its value, or an estimate where 0)")
    sp.add_argument("--operating-point", action="store_true",
                    help="find the operating point at --lam instead of a design")
    sp.add_argument("--lam", default=None, metavar="L", help="bore scale (--operating-point)")
    sp.add_argument("--method", default="newton", metavar="M",
                    help="newton, ipopt, shooting, collocation or scipy; march too with "
                         "--operating-point (default newton)")
    sp.add_argument("--tol", default=None, metavar="T",
                    help="tolerance on the turning points, m (default 1e-12)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also write DIR/cycle.<format>: x(t), v(t), phase portrait, p-V")
    format_arg(sp, "format of --plot (default png)")
    sp.set_defaults(func=cmd_cycle)


def _cycle_rows(r, p: EngineParams) -> list[tuple[str, str]]:
    rows = [("problem", r.problem), ("method", r.method),
            ("converged", "yes" if r.converged else f"NO ({r.cause})"),
            ("lam", f"{r.lam:.12g}")]
    if r.free:
        rows.append((r.free, f"{r.free_value:.12g}"))
    rows += [("x_L, x_R", f"{r.x_l:.9g} m, {r.x_r:.9g} m"),
             ("residual", ", ".join(f"{x:.3g}" for x in r.residual) + f" m (tol {r.tol:g} m)"),
             ("iterations", str(r.iterations)), ("n_sim", f"{r.n_sim} cycles"),
             ("time", f"{r.time_s * 1e3:.1f} ms")]
    if math.isfinite(r.frequency):
        rows += [("t_power, t_return", f"{r.t_power * 1e3:.6g} ms, {r.t_return * 1e3:.6g} ms"),
                 ("frequency", f"{r.frequency:.6g} Hz"),
                 ("energy_out", f"{r.energy_out:.6g} J per cycle"),
                 ("power", f"{r.power:.6g} W"), ("efficiency", f"{r.efficiency:.6g} (E_e / q_in)"),
                 ("friction losses", f"{r.friction_losses:.6g} J per cycle"),
                 ("v_peak (power, return)", f"{r.v_peak_power:.6g}, {r.v_peak_return:.6g} m/s"),
                 ("p_peak_l, p_peak_r", f"{r.p_peak_l:.6g} Pa, {r.p_peak_r:.6g} Pa"),
                 ("compression ratios", f"{r.compression_ratio_l:.6g} (combustion), "
                                        f"{r.compression_ratio_r:.6g} (kickback)"),
                 ("mu", f"{r.mu:.9g} ({'stable' if r.stable else 'UNSTABLE'}: |mu| "
                        f"{'<' if r.stable else '>='} 1)")]
    return rows + [("message", r.message)]


def cmd_cycle(args: argparse.Namespace) -> int:
    """``linear-engine cycle``: the design problem, or ``--operating-point --lam L``."""
    from .cycle_solvers import DEFAULT_CYCLE_TOL, operating_point, solve_cycle

    p = load_params(args)
    tol = parse_optional("tol", args.tol)
    tol = DEFAULT_CYCLE_TOL if tol is None else tol
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
    if args.operating_point:
        if args.lam is None:
            raise ParameterError("--lam", None, "is required with --operating-point")
        for flag, value in (("--free", args.free), ("--x-r", args.x_r), ("--lam0", args.lam0),
                            ("--start", args.start)):
            if value is not None:
                raise ParameterError(flag, value, "applies to the design problem only "
                                     "(not with --operating-point)")
        r = operating_point(p, parse_optional("lam", args.lam),
                            x_l0=parse_optional("x_l0", args.x_l),
                            method=args.method, tol=tol, options=sim_options(args))
        q = p
    else:
        if args.lam is not None:
            raise ParameterError("--lam", args.lam, "needs --operating-point (a design finds lam)")
        r = solve_cycle(p, free="c_e" if args.free is None else args.free,
                        x_l=parse_optional("x_l", args.x_l),
                        x_r=parse_optional("x_r", args.x_r), lam0=parse_optional("lam0", args.lam0),
                        start=parse_optional("start", args.start),
                        method=args.method, tol=tol, options=sim_options(args))
        q = p.replace(**{r.free: r.free_value}) if r.free_value is not None and \
            r.free_value >= 0 else p
    plot_file = None
    if plot_dir is not None and r.t.size >= 3:
        from .plotting import cycle_figure
        plot_file = cycle_figure(r, q, writable_folder("--plot", plot_dir) / "cycle", args.fmt)
    if args.json:
        doc = r.to_dict()
        if plot_file is not None:
            doc["plot"] = str(plot_file)
        print_json(doc, q)
    else:
        print_summary(_cycle_rows(r, q))
        if plot_file is not None:
            print(f"cycle figure: {plot_file}")
    return EXIT_OK if r.converged else EXIT_FAILED


# -- sensitivity --------------------------------------------------------------------
def _target_args(sp) -> None:
    """``--x-l``/``--x-r``: the cycle's turning points (sensitivity, optimize, optimal-load)."""
    sp.add_argument("--x-l", dest="x_l", default=None, metavar="X",
                    help="the cycle's left turning point, m (default -x_s)")
    sp.add_argument("--x-r", dest="x_r", default=None, metavar="X",
                    help="the cycle's right turning point, m (default +x_s)")


def _sensitivity_parser(sub, common) -> None:
    """The ``sensitivity`` subcommand's options."""
    sp = sub.add_parser("sensitivity", parents=[common],
                        help="derivatives of the solved outputs w.r.t. every key",
                        description="Design sensitivities by the implicit function theorem at "
                                    "the solution: d output / d key and the elasticities "
                                    "(d output / d key)(key / output).")
    sp.add_argument("--problem", default="stroke", choices=("stroke", "cycle"),
                    help="the stroke (lam with x_max = x_s) or the cycle's design (default stroke)")
    sp.add_argument("--free", default=None, metavar="KEY",
                    help="the cycle's free key (default c_e; --problem cycle)")
    _target_args(sp)
    sp.add_argument("--outputs", default=None, metavar="A,B",
                    help="outputs to differentiate, comma-separated (default lam,t_turn for "
                         "the stroke; lam,<free>,frequency,power,efficiency for the cycle)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also write DIR/tornado_<output>.<format>: the elasticities")
    format_arg(sp, "format of --plot (default png)")
    sp.set_defaults(func=cmd_sensitivity)


def cmd_sensitivity(args: argparse.Namespace) -> int:
    """``linear-engine sensitivity``: derivatives and elasticities of the solved outputs."""
    from .sensitivities import sensitivity

    _refuse_cycle_options(args, ("--free", "--x-l", "--x-r"))
    p = load_params(args)
    outputs = None if args.outputs is None else [o.strip() for o in args.outputs.split(",")]
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
    try:
        s = sensitivity(p, args.problem, outputs, free="c_e" if args.free is None else args.free,
                        x_l=parse_optional("x_l", args.x_l),
                        x_r=parse_optional("x_r", args.x_r), options=sim_options(args))
    except ParameterError as exc:
        if exc.key == "p":          # the solve at which to differentiate did not converge
            _print_error(exc.rule)
            return EXIT_FAILED
        raise
    files = []
    if plot_dir is not None:
        from .plotting import tornado_figures
        files = tornado_figures(s, writable_folder("--plot", plot_dir), args.fmt)
    if args.json:
        doc = s.to_dict()
        doc["plots"] = [str(f) for f in files]
        print_json(doc, p)
        return EXIT_OK
    print(f"{s.problem} sensitivities" + (f" (free {s.free})" if s.free else "")
          + ": d output / d key and elasticity (d ln output / d ln key)")
    for o in s.outputs:
        print(f"\n{o} = {s.values[o]:.10g}")
        rows = sorted(s.keys, key=lambda k: -abs(s.derivative(o, k) * s.params[k]))
        for k in rows:
            e = s.elasticity(o, k)
            print(f"  {k:<8} d/dkey = {s.derivative(o, k):+.6e}   elasticity = "
                  + (f"{e:+.4f}" if math.isfinite(e) else "- (key = 0)"))
    for f in files:
        print(f"tornado chart: {f}")
    return EXIT_OK


# -- optimize ---------------------------------------------------------------------
def _optimize_parser(sub, common) -> None:
    """The ``optimize`` subcommand's options."""
    sp = sub.add_parser("optimize", parents=[common], help="the design that maximizes an output",
                        description="Parametric design optimization: IPOPT with exact first "
                                    "derivatives through both strokes (or SciPy SLSQP), the "
                                    "periodic cycle (or the stroke) as equality constraints.")
    g = sp.add_mutually_exclusive_group(required=True)
    g.add_argument("--maximize", metavar="OUTPUT", help="output to maximize (e.g. power)")
    g.add_argument("--minimize", metavar="OUTPUT", help="output to minimize")
    sp.add_argument("--vary", action="append", default=[], metavar="KEY=LO:HI",
                    help="a key the design may change, with its bounds (repeatable)")
    sp.add_argument("--constraint", action="append", default=[], metavar="OUT<=V",
                    help="a constraint on an output, e.g. 'p_peak_l<=1e7' (repeatable)")
    sp.add_argument("--start", action="append", default=[], metavar="KEY=VALUE",
                    help="start of a varied key (default its value in the parameter set)")
    sp.add_argument("--problem", default="cycle", choices=("cycle", "stroke"),
                    help="the periodic cycle (default; recommended) or the single stroke")
    sp.add_argument("--free", default=None, metavar="KEY",
                    help="the cycle's free key (default c_e; --problem cycle)")
    _target_args(sp)
    sp.add_argument("--method", default="ipopt", choices=("ipopt", "slsqp"),
                    help="ipopt (exact first derivatives; default) or slsqp (finite differences)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also write DIR/history.<format> and DIR/cycle.<format> (the optimum)")
    format_arg(sp, "format of --plot (default png)")
    sp.set_defaults(func=cmd_optimize)


def _parse_constraint(text: str) -> tuple[str, tuple[str, float]]:
    for op in ("<=", ">="):
        if op in text:
            name, value = text.split(op, 1)
            return name.strip(), (op, parse_float(f"--constraint {name.strip()}", value.strip()))
    raise ParameterError("--constraint", text, "must be OUTPUT<=VALUE or OUTPUT>=VALUE")


def _parse_vary(text: str) -> tuple[str, tuple[float, float]]:
    key, bounds = split_item("--vary", text, "x_m=0.024:0.05")
    parts = bounds.split(":")
    if len(parts) != 2:
        raise ParameterError("--vary", text, "must be KEY=LO:HI, e.g. x_m=0.024:0.05")
    return key.strip(), (parse_float(f"--vary {key} lo", parts[0]),
                         parse_float(f"--vary {key} hi", parts[1]))


def cmd_optimize(args: argparse.Namespace) -> int:
    """``linear-engine optimize``: the optimal design within bounds and constraints."""
    from .optimization import optimize

    _refuse_cycle_options(args, ("--free", "--x-l", "--x-r"))
    p = load_params(args)
    if not args.vary:
        raise ParameterError("--vary", None, "give at least one KEY=LO:HI")
    vary = dict(_parse_vary(t) for t in args.vary)
    cons = dict(_parse_constraint(t) for t in args.constraint)
    start = {}
    for item in args.start:
        key, value = split_item("--start", item, "x_m=0.03")
        start[key.strip()] = parse_float(f"--start {key}", value)
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
    r = optimize(p, maximize=args.maximize, minimize=args.minimize, vary=vary, constraints=cons,
                 problem=args.problem, free="c_e" if args.free is None else args.free,
                 x_l=parse_optional("x_l", args.x_l), x_r=parse_optional("x_r", args.x_r),
                 start=start or None, method=args.method, options=sim_options(args))
    files = []
    if plot_dir is not None and r.history:
        from .plotting import history_figure
        plot_dir = writable_folder("--plot", plot_dir)
        files.append(history_figure(r, plot_dir / "history", args.fmt))
        if r.problem == "cycle" and r.check is not None and r.check.t.size >= 3:
            from .plotting import cycle_figure
            files.append(cycle_figure(r.check, EngineParams.from_dict(r.optimum),
                                      plot_dir / "cycle", args.fmt))
    q = EngineParams.from_dict(r.optimum)
    if args.json:
        doc = r.to_dict()
        doc["plots"] = [str(f) for f in files]
        print_json(doc, q)
    else:
        rows = [("problem", r.problem), ("method", r.method),
                ("converged", "yes" if r.converged else f"NO ({r.cause})"),
                (f"{r.sense}", f"{r.objective_name} = {r.objective:.10g}")]
        rows += [(k, f"{v:.10g}") for k, v in r.varied.items()]
        rows.append(("lam", f"{r.lam:.10g}"))
        if r.free:
            rows.append((r.free, f"{r.optimum[r.free]:.10g}"))
        for name, (op, v, a) in r.constraints.items():
            rows.append((f"{name} {op} {v:g}", f"{a:.8g}"))
        rows.append(("binding", ", ".join(f"{b} (d {r.objective_name}/d bound = "
                                          f"{r.multipliers[b]:.4g})" if b in r.multipliers
                                          else b for b in r.binding) or "none"))
        rows += [("iterations", str(r.iterations)),
                 ("n_sim", f"{r.n_sim} cycles, {r.n_jacobian} Jacobians"),
                 ("time", f"{r.time_s:.3f} s"), ("message", r.message)]
        print_summary(rows)
        for f in files:
            print(f"figure: {f}")
    return EXIT_OK if r.converged else EXIT_FAILED


# -- optimal-load -----------------------------------------------------------------
def _optimal_load_parser(sub, common) -> None:
    """The ``optimal-load`` subcommand's options."""
    sp = sub.add_parser("optimal-load", parents=[common],
                        help="the generator force that maximizes the cycle's power",
                        description="Optimal control of the generator force u(t) (u v >= 0, "
                                    "|u| <= u_max) over the periodic cycle by direct "
                                    "collocation, against the passive load c_e v.")
    sp.add_argument("--u-max", dest="u_max", required=True, metavar="N",
                    help="bound of the generator force, N")
    _target_args(sp)
    sp.add_argument("--n-intervals", dest="n_intervals", default="40", metavar="N",
                    help="collocation intervals per stroke, a multiple of 4 (default 40)")
    sp.add_argument("--gains", default=None, metavar="U1,U2,...",
                    help="also the power gain at these force bounds, N (comma-separated)")
    sp.add_argument("--plot", metavar="DIR",
                    help="also write DIR/optimal_load.<format>: force vs time and position")
    format_arg(sp, "format of --plot (default png)")
    sp.set_defaults(func=cmd_optimal_load)


def cmd_optimal_load(args: argparse.Namespace) -> int:
    """``linear-engine optimal-load``: the optimal generator force and its power gain."""
    from .cycle_solvers import solve_cycle
    from .optimal_control import check_u_max, optimal_load

    if args.sim_items:
        raise ParameterError("--sim", " ".join(args.sim_items), "does not apply to "
                             "optimal-load (the optimal force is found by collocation, not by "
                             "the integrator)")
    p = load_params(args)
    u_max = parse_float("u_max", args.u_max)
    n = parse_float("n_intervals", args.n_intervals)
    if n != int(n):
        raise ParameterError("n_intervals", args.n_intervals, "must be a multiple of 4, >= 8")
    gains = [] if args.gains is None else [parse_float("gains", g) for g in args.gains.split(",")]
    for g in gains:
        if not g > 0:
            raise ParameterError("gains", g, "must be force bounds > 0 (N)")
    x_l, x_r = parse_optional("x_l", args.x_l), parse_optional("x_r", args.x_r)
    # the library's rule, before the passive design is solved
    u_max = check_u_max(p, u_max, x_l)
    gains = [check_u_max(p, g, x_l, key="gains") for g in gains]
    plot_dir = check_output("--plot", args.plot, folder=True) if args.plot is not None else None
    passive = solve_cycle(p, free="c_e", x_l=x_l, x_r=x_r)
    if not passive.converged:
        _print_error(f"no passive design holds this stroke: {passive.message}")
        return EXIT_FAILED
    r = optimal_load(p, u_max, x_l=x_l, x_r=x_r, n_intervals=int(n), passive=passive)
    curve = [optimal_load(p, g, x_l=x_l, x_r=x_r, n_intervals=int(n), passive=passive)
             for g in gains]
    plot_file = None
    if plot_dir is not None and r.converged:
        from .plotting import optimal_load_figure
        plot_file = optimal_load_figure(r, writable_folder("--plot", plot_dir) / "optimal_load",
                                        args.fmt, passive=passive,
                                        curve=[c for c in curve if c.converged] or None)
    if args.json:
        doc = r.to_dict()
        doc["gains"] = [{"u_max": c.u_max, "power": c.power, "gain": c.gain,
                         "error_estimate": c.error_estimate, "converged": c.converged}
                        for c in curve]
        if plot_file is not None:
            doc["plot"] = str(plot_file)
        print_json(doc, p)
    else:
        rows = [("converged", "yes" if r.converged else f"NO ({r.cause})"),
                ("u_max", f"{r.u_max:g} N"), ("lam", f"{r.lam:.10g}"),
                ("t_power, t_return", f"{r.t_power * 1e3:.6g} ms, {r.t_return * 1e3:.6g} ms"),
                ("frequency", f"{r.frequency:.6g} Hz"),
                ("energy_out", f"{r.energy_out:.6g} J per cycle"),
                ("power", f"{r.power:.6g} W (error estimate {r.error_estimate:.2g} W)"),
                ("passive design", f"{r.passive_power:.6g} W (c_e = {r.passive_c_e:.6g} N s/m, "
                                   f"lam = {r.passive_lam:.8g})"),
                ("gain", f"{100 * r.gain:+.3f} %" if math.isfinite(r.gain) else "-")]
        rows += [(f"gain at u_max = {c.u_max:g} N",
                  f"{100 * c.gain:+.3f} % ({c.power:.6g} W)" if c.converged else c.message)
                 for c in curve]
        rows += [("message", r.message)]
        print_summary(rows)
        if plot_file is not None:
            print(f"figure: {plot_file}")
    return EXIT_OK if r.converged else EXIT_FAILED


# -- entry point -----------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``linear-engine`` with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Without arguments: a usage error (exit 2, nothing was asked for) whose one
    line gives the usage and every command with its one-line help.
    """
    from .stroke import IntegrationError

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    if not argv:
        commands = " | ".join(f"{name}: {text}" for name, text in parser.commands)
        _print_error(f"COMMAND is required ({parser.format_usage().strip()}); the commands are "
                     f"{commands}; '{PROG} COMMAND --help' shows the options of one")
        return EXIT_BAD_INPUT
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # --help, --version (0) or a usage error (2, printed)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        _check_combinations(args)
        return func(args)
    except ParameterError as exc:
        _print_error(_with_origin(exc, args))
        return EXIT_BAD_INPUT
    except IntegrationError as exc:
        _print_error(str(exc))
        return EXIT_FAILED
    except OSError as exc:             # e.g. a disk that fills up while writing
        _print_error(f"{exc.filename or 'output'}: {exc.strerror or exc}")
        return EXIT_FAILED
    except ArithmeticError as exc:     # a last resort: the input checks should have caught it
        _print_error(f"arithmetic {type(exc).__name__} ({exc}) with these parameters; "
                     "please report the command line")
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
