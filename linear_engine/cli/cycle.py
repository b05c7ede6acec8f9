"""The periodic cycle's commands: ``cycle`` (a design or ``--operating-point``) and
``compare --problem cycle``."""
from __future__ import annotations

import argparse
import math

from ..params import EngineParams, ParameterError
from .common import EXIT_FAILED, EXIT_OK, plot_dir_arg
from .inputs import load_params, parse_optional, sim_options
from .outputs import plot_folder, print_json, print_summary, print_table, writable_folder

__all__ = ["add_cycle_parser", "cmd_cycle", "cmd_compare_cycle"]


def add_cycle_parser(sub, common) -> None:
    """The ``cycle`` subcommand's options."""
    sp = sub.add_parser("cycle", parents=[common],
                        help="the periodic cycle (power + return stroke)",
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
    plot_dir_arg(sp, "also write DIR/cycle.<format>: x(t), v(t), phase portrait, p-V")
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
    from ..cycle_solvers import DEFAULT_CYCLE_TOL, operating_point, solve_cycle

    p = load_params(args)
    tol = parse_optional("tol", args.tol)
    tol = DEFAULT_CYCLE_TOL if tol is None else tol
    plot_dir = plot_folder(args)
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
        from ..plotting import cycle_figure
        plot_file = cycle_figure(r, q, writable_folder("--plot", plot_dir) / "cycle", args.fmt)
    if args.json:
        print_json(r.to_dict(), q, plot=plot_file)
    else:
        print_summary(_cycle_rows(r, q))
        if plot_file is not None:
            print(f"cycle figure: {plot_file}")
    return EXIT_OK if r.converged else EXIT_FAILED


def cmd_compare_cycle(args: argparse.Namespace) -> int:
    """``linear-engine compare --problem cycle``: every cycle design method side by side."""
    from ..cycle_comparison import compare_cycle
    from ..cycle_solvers import DEFAULT_CYCLE_TOL
    from ..plotting.sweep_maps import PARAM_UNITS

    p = load_params(args)
    tol = parse_optional("tol", args.tol)
    free = "c_e" if args.free is None else args.free
    plot_dir = plot_folder(args)
    c = compare_cycle(p, free=free, x_l=parse_optional("x_l", args.x_l),
                      x_r=parse_optional("x_r", args.x_r), lam0=parse_optional("lam0", args.lam0),
                      start=parse_optional("start", args.start),
                      tol=DEFAULT_CYCLE_TOL if tol is None else tol, options=sim_options(args))
    plot_file = None
    if plot_dir is not None:
        from ..plotting.cycle_convergence import cycle_convergence_figure
        plot_file = cycle_convergence_figure(c, plot_dir / "cycle_convergence", args.fmt)
    code = EXIT_OK if c.all_converged else EXIT_FAILED
    if args.json:
        print_json(c.to_dict(), p, plot=plot_file)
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
    print_table(rows)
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
