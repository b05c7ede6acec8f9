"""The studies: ``compare --collection`` (the solver study) and ``reproduce`` (the paper)."""
from __future__ import annotations

import argparse
import json

from ..io import jsonable
from ..params import ParameterError
from .common import EXIT_FAILED, EXIT_OK, common_parser, format_arg, given
from .inputs import parse_set_items, solver_inputs
from .outputs import check_output, plot_folder, writable_folder

__all__ = ["add_reproduce_parser", "cmd_compare_collection", "cmd_reproduce"]


def cmd_compare_collection(args: argparse.Namespace) -> int:
    """``linear-engine compare --collection [TAG]``: every method over the collection.

    Exit 0 when the study ran (failures are its results, in the table), 2 on bad input.
    """
    from .. import collection
    from ..solvers import DEFAULT_TOL
    from ..study import run_study

    if given(args, "preset") or args.params or args.set_items or args.sim_items:
        raise ParameterError("--collection", args.collection, "does not combine with "
                             "--preset, --params, --set or --sim (every case carries its "
                             "parameters)")
    lam0, tol = solver_inputs(args)
    lam0 = 1.0 if lam0 is None else lam0          # the study starts every case there (clipped)
    tag = None if args.collection == "all" else args.collection
    cases = collection.cases(tag)
    plot_dir = plot_folder(args)
    res = run_study(cases, tol=DEFAULT_TOL if tol is None else tol, lam0=lam0,
                    progress=not args.json)
    plots = []
    if plot_dir is not None:
        from ..plotting import profile_figures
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


def add_reproduce_parser(sub) -> None:
    """The ``reproduce`` subcommand's options (its ``--preset`` defaults to every preset)."""
    sp = sub.add_parser("reproduce", parents=[common_parser(preset_default=None)],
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


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``linear-engine reproduce --out DIR``: the paper's figures and report.md."""
    from ..reproduction import reproduce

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
