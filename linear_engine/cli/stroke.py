"""The stroke's commands: ``simulate``, ``solve`` and ``compare``.

``compare`` hands ``--problem cycle`` to :func:`linear_engine.cli.cycle.cmd_compare_cycle`
and ``--collection`` to :func:`linear_engine.cli.studies.cmd_compare_collection`.
"""
from __future__ import annotations

import argparse
import math

from ..params import EngineParams, ParameterError
from .common import EXIT_FAILED, EXIT_OK, check_problem, format_arg, methods, plot_dir_arg, \
    problem_args, solver_args
from .cycle import cmd_compare_cycle
from .inputs import load_params, parse_float, parse_options, sim_options, solver_inputs
from .outputs import check_output, plot_folder, print_json, print_summary, print_table
from .studies import cmd_compare_collection

__all__ = ["add_stroke_parsers", "cmd_simulate", "cmd_solve", "cmd_compare"]


def add_stroke_parsers(sub, common) -> None:
    """The ``simulate``, ``solve`` and ``compare`` subcommands' options."""
    sp = sub.add_parser("simulate", parents=[common], help="integrate one stroke at a given lam",
                        description="Integrate one left-to-right stroke from rest at x0 to its "
                                    "first turning point.")
    sp.add_argument("--lam", required=True, metavar="L",
                    help="bore scale lam = b_r / b_l (a finite number > 0)")
    sp.add_argument("--plot", metavar="FILE",
                    help="also draw the stroke (x(t), v(t), v(x), pressures and forces) to FILE")
    format_arg(sp, "format of --plot (default: from the suffix of FILE, else png)", None)
    sp.set_defaults(func=cmd_simulate)

    sp = sub.add_parser("solve", parents=[common], help="find lam with x_max(lam) = x_s",
                        description="Find the bore scale lam whose stroke turns at x_s.")
    sp.add_argument("--method", default="newton", metavar="M",
                    help="one of " + ", ".join(methods()) + " (default newton)")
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
    plot_dir_arg(sp, "also write the convergence figure DIR/convergence.<format>")
    problem_args(sp)
    sp.add_argument("--collection", nargs="?", const="all", metavar="TAG",
                    help="every method over the solver-study collection (or its cases with "
                         "TAG); --plot DIR writes the performance and data profiles")
    sp.set_defaults(func=cmd_compare)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``linear-engine simulate --lam L``: one stroke."""
    from ..stroke import simulate

    p = load_params(args)
    lam = parse_float("lam", args.lam, "must be a finite number > 0")
    plot_file = None
    if args.plot is not None:
        from ..io import figure_path
        try:
            plot_file, fmt = figure_path(args.plot, args.fmt)
        except ParameterError as exc:      # the library's rule, under the option's name
            raise ParameterError({"path": "--plot", "format": "--format"}.get(exc.key, exc.key),
                                 exc.value, exc.rule) from None
        check_output("--plot", args.plot, folder=False)
    s = simulate(p, lam, options=sim_options(args))
    if plot_file is not None:
        from ..plotting import stroke_figure
        plot_file = stroke_figure(s, p, plot_file, fmt)
    if args.json:
        print_json(s.to_dict(), p, plot=plot_file)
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
    from ..solvers import DEFAULT_TOL, solve

    p = load_params(args)
    lam0, tol = solver_inputs(args)
    r = solve(p, args.method, lam0=lam0, tol=DEFAULT_TOL if tol is None else tol,
              sim_options=sim_options(args),
              **parse_options(args.options))
    if args.json:
        print_json(r.to_dict(), p)
    else:
        print_summary(_solve_rows(r, p))
    return EXIT_OK if r.converged else EXIT_FAILED


def cmd_compare(args: argparse.Namespace) -> int:
    """``linear-engine compare``: every method from the same lam0."""
    from ..comparison import PAPER_LAM, compare
    from ..solvers import DEFAULT_TOL

    if check_problem(args):
        if getattr(args, "collection", None) is not None:
            raise ParameterError("--collection", args.collection, "applies to --problem "
                                 "stroke only (the solver study is of the stroke)")
        return cmd_compare_cycle(args)
    if getattr(args, "collection", None) is not None:      # compare --collection
        return cmd_compare_collection(args)
    p = load_params(args)
    lam0, tol = solver_inputs(args)
    plot_dir = plot_folder(args)
    c = compare(p, lam0=lam0, tol=DEFAULT_TOL if tol is None else tol,
                sim_options=sim_options(args))
    plot_file = None
    if plot_dir is not None:
        from ..plotting import convergence_figure
        plot_file = convergence_figure(c, p, plot_dir / "convergence", args.fmt)
    if args.json:
        print_json(c.to_dict(), p, plot=plot_file)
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
    print_table(rows)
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
