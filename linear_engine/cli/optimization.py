"""The design's derivatives and optima: ``sensitivity``, ``optimize`` and ``optimal-load``."""
from __future__ import annotations

import argparse
import math

from ..params import EngineParams, ParameterError
from .common import EXIT_FAILED, EXIT_OK, plot_dir_arg, print_error, refuse_cycle_options, \
    target_args
from .inputs import load_params, parse_float, parse_optional, sim_options, split_item
from .outputs import plot_folder, print_json, print_summary, writable_folder

__all__ = ["add_optimization_parsers", "cmd_sensitivity", "cmd_optimize", "cmd_optimal_load"]


def _cycle_target_args(sp) -> None:
    """The cycle's ``--free`` and its turning points (sensitivity and optimize)."""
    sp.add_argument("--free", default=None, metavar="KEY",
                    help="the cycle's free key (default c_e; --problem cycle)")
    target_args(sp)


def add_optimization_parsers(sub, common) -> None:
    """The ``sensitivity``, ``optimize`` and ``optimal-load`` subcommands' options."""
    sp = sub.add_parser("sensitivity", parents=[common],
                        help="derivatives of the solved outputs w.r.t. every key",
                        description="Design sensitivities by the implicit function theorem at "
                                    "the solution: d output / d key and the elasticities "
                                    "(d output / d key)(key / output).")
    sp.add_argument("--problem", default="stroke", choices=("stroke", "cycle"),
                    help="the stroke (lam with x_max = x_s) or the cycle's design (default stroke)")
    _cycle_target_args(sp)
    sp.add_argument("--outputs", default=None, metavar="A,B",
                    help="outputs to differentiate, comma-separated (default lam,t_turn for "
                         "the stroke; lam,<free>,frequency,power,efficiency for the cycle)")
    plot_dir_arg(sp, "also write DIR/tornado_<output>.<format>: the elasticities")
    sp.set_defaults(func=cmd_sensitivity)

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
    _cycle_target_args(sp)
    sp.add_argument("--method", default="ipopt", choices=("ipopt", "slsqp"),
                    help="ipopt (exact first derivatives; default) or slsqp (finite differences)")
    plot_dir_arg(sp, "also write DIR/history.<format> and DIR/cycle.<format> (the optimum)")
    sp.set_defaults(func=cmd_optimize)

    sp = sub.add_parser("optimal-load", parents=[common],
                        help="the generator force that maximizes the cycle's power",
                        description="Optimal control of the generator force u(t) (u v >= 0, "
                                    "|u| <= u_max) over the periodic cycle by direct "
                                    "collocation, against the passive load c_e v.")
    sp.add_argument("--u-max", dest="u_max", required=True, metavar="N",
                    help="bound of the generator force, N")
    target_args(sp)
    sp.add_argument("--n-intervals", dest="n_intervals", default="40", metavar="N",
                    help="collocation intervals per stroke, a multiple of 4 (default 40)")
    sp.add_argument("--gains", default=None, metavar="U1,U2,...",
                    help="also the power gain at these force bounds, N (comma-separated)")
    plot_dir_arg(sp, "also write DIR/optimal_load.<format>: force vs time and position")
    sp.set_defaults(func=cmd_optimal_load)


def cmd_sensitivity(args: argparse.Namespace) -> int:
    """``linear-engine sensitivity``: derivatives and elasticities of the solved outputs."""
    from ..sensitivities import sensitivity

    refuse_cycle_options(args, ("--free", "--x-l", "--x-r"))
    p = load_params(args)
    outputs = None if args.outputs is None else [o.strip() for o in args.outputs.split(",")]
    plot_dir = plot_folder(args)
    try:
        s = sensitivity(p, args.problem, outputs, free="c_e" if args.free is None else args.free,
                        x_l=parse_optional("x_l", args.x_l),
                        x_r=parse_optional("x_r", args.x_r), options=sim_options(args))
    except ParameterError as exc:
        if exc.key == "p":          # the solve at which to differentiate did not converge
            print_error(exc.rule)
            return EXIT_FAILED
        raise
    files = []
    if plot_dir is not None:
        from ..plotting import tornado_figures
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
    from ..optimization import optimize

    refuse_cycle_options(args, ("--free", "--x-l", "--x-r"))
    p = load_params(args)
    if not args.vary:
        raise ParameterError("--vary", None, "give at least one KEY=LO:HI")
    vary = dict(_parse_vary(t) for t in args.vary)
    cons = dict(_parse_constraint(t) for t in args.constraint)
    start = {}
    for item in args.start:
        key, value = split_item("--start", item, "x_m=0.03")
        start[key.strip()] = parse_float(f"--start {key}", value)
    plot_dir = plot_folder(args)
    r = optimize(p, maximize=args.maximize, minimize=args.minimize, vary=vary, constraints=cons,
                 problem=args.problem, free="c_e" if args.free is None else args.free,
                 x_l=parse_optional("x_l", args.x_l), x_r=parse_optional("x_r", args.x_r),
                 start=start or None, method=args.method, options=sim_options(args))
    files = []
    if plot_dir is not None and r.history:
        from ..plotting import history_figure
        plot_dir = writable_folder("--plot", plot_dir)
        files.append(history_figure(r, plot_dir / "history", args.fmt))
        if r.problem == "cycle" and r.check is not None and r.check.t.size >= 3:
            from ..plotting import cycle_figure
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


def cmd_optimal_load(args: argparse.Namespace) -> int:
    """``linear-engine optimal-load``: the optimal generator force and its power gain."""
    from ..cycle_solvers import solve_cycle
    from ..optimal_control import check_u_max, optimal_load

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
    plot_dir = plot_folder(args)
    passive = solve_cycle(p, free="c_e", x_l=x_l, x_r=x_r)
    if not passive.converged:
        print_error(f"no passive design holds this stroke: {passive.message}")
        return EXIT_FAILED
    r = optimal_load(p, u_max, x_l=x_l, x_r=x_r, n_intervals=int(n), passive=passive)
    curve = [optimal_load(p, g, x_l=x_l, x_r=x_r, n_intervals=int(n), passive=passive)
             for g in gains]
    plot_file = None
    if plot_dir is not None and r.converged:
        from ..plotting import optimal_load_figure
        plot_file = optimal_load_figure(r, writable_folder("--plot", plot_dir) / "optimal_load",
                                        args.fmt, passive=passive,
                                        curve=[c for c in curve if c.converged] or None)
    if args.json:
        doc = r.to_dict()
        doc["gains"] = [{"u_max": c.u_max, "power": c.power, "gain": c.gain,
                         "error_estimate": c.error_estimate, "converged": c.converged}
                        for c in curve]
        print_json(doc, p, plot=plot_file)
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
