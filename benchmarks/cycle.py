"""The periodic cycle: design solve time and n_sim of every cycle method against the
SciPy baseline, and the operating point by Newton against marching.

    python benchmarks/cycle.py [--quick] [--out DIR] [--repeats R]

Design: ``le.solve_cycle(p, free="c_e", method=M, tol=1e-12)`` from the default
start on both presets and two non-symmetric cases (targets off +-x_s, a
kickback head and exponent of its own, friction of both kinds). The baseline
is method ``scipy`` (scipy.optimize.root "hybr" with a finite-difference
Jacobian on two solve_ivp DOP853 event strokes). The methods' answers are
checked against each other (|lam| and |c_e| differences printed).

Operating point: paper-bdc at its design ``(lam, c_e)``, started 1 mm off
``x_L = -x_s``, by ``newton`` and by ``march`` (cycle after cycle), both to
a dead-centre accuracy of 1e-10 m: the drift tolerance is
``1e-10 (1 - mu)`` m, since the distance to the fixed point is about
``drift / (1 - mu)``; the accuracy reached is checked against the design's
``x_L`` and printed.

Timing: a warm-up, then ``R`` interleaved rounds in one process with the
order rotated each round (``speed.round_robin``); median, min and max per
task and ratio = median / median of the baseline, with the min and max of
the per-round ratios as its spread.

Targets (printed PASS/MISS, never asserted): newton's design solve <= 0.15 x
scipy's; the operating point by newton >= 20 x faster than march.

Writes ``cycle.json`` into ``--out``.
"""
from __future__ import annotations

import functools
import sys

import _common as C
import linear_engine as le
from speed import round_robin, stats

TOL = 1e-12             # design: tolerance on the turning points, m
ACCURACY = 1e-10        # operating point: distance to the fixed point, m
TARGET_DESIGN = 0.15    # newton / scipy
TARGET_OPERATING = 20.0  # march / newton


def cycle_cases(quick: bool) -> dict:
    eq3, bdc = le.EngineParams.from_preset("paper-eq3"), le.EngineParams.from_preset("paper-bdc")
    out = {"paper-eq3": (eq3, -eq3.x_s, eq3.x_s), "paper-bdc": (bdc, -bdc.x_s, bdc.x_s)}
    if not quick:
        out["eq3 asymmetric, f_f=30, c_f=5"] = (eq3.replace(f_f=30.0, c_f=5.0), -0.0205, 0.0215)
        out["bdc x_mr=0.03 n_r=1.4, f_f=15, c_f=8"] = (
            bdc.replace(x_mr=0.030, n_r=1.4, p_r_at=-0.02, f_f=15.0, c_f=8.0), -0.0222, 0.0212)
    return out


def bench_design(cases: dict, repeats: int) -> dict:
    out = {}
    for name, (p, x_l, x_r) in cases.items():
        tasks = {m: functools.partial(le.solve_cycle, p, x_l=x_l, x_r=x_r, method=m, tol=TOL)
                 for m in ("scipy",) + tuple(k for k in le.CYCLE_METHODS if k != "scipy")}
        res = {m: f() for m, f in tasks.items()}
        times = round_robin(tasks, repeats, warmup=1)
        base = times["scipy"]
        ref = res["scipy"]
        out[name] = {m: {"lam": r.lam, "c_e": r.free_value, "converged": r.converged,
                         "iterations": r.iterations, "n_sim": r.n_sim,
                         "lam_diff_vs_scipy": abs(r.lam - ref.lam),
                         "c_e_rel_diff_vs_scipy": abs(r.free_value - ref.free_value) / ref.free_value,
                         **stats(times[m], base)}
                     for m, r in res.items()}
    return out


def bench_operating(repeats: int) -> dict:
    bdc = le.EngineParams.from_preset("paper-bdc")
    d = le.solve_cycle(bdc, tol=TOL)
    p = bdc.replace(c_e=d.free_value)
    tol = ACCURACY * (1 - d.mu)
    start = d.x_l + 1e-3
    tasks = {"march": functools.partial(le.operating_point, p, d.lam, x_l0=start,
                                        method="march", tol=tol, progress=False),
             "newton": functools.partial(le.operating_point, p, d.lam, x_l0=start, tol=tol)}
    res = {m: f() for m, f in tasks.items()}
    times = round_robin(tasks, repeats, warmup=1)
    base = times["newton"]
    return {"lam": d.lam, "c_e": d.free_value, "mu": d.mu, "x_star": d.x_l, "tol_drift": tol,
            "start": start,
            "runs": {m: {"x_l": r.x_l, "error_m": abs(r.x_l - d.x_l), "converged": r.converged,
                         "iterations": r.iterations, "n_sim": r.n_sim, "mu": r.mu,
                         **stats(times[m], base)}
                     for m, r in res.items()}}


def main(argv=None) -> int:
    ap = C.parser(__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None, help="timed rounds (default 5; quick 2)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (2 if args.quick else 5)
    m = C.machine()
    print(C.machine_line(m))
    design = bench_design(cycle_cases(args.quick), repeats)
    print(f"\ndesign solve (free c_e, tol {TOL:g} m), {repeats} interleaved rounds; "
          "ratio = median time / scipy's [min-max of the per-round ratios]")
    head = ("case", "method", "lam", "c_e N s/m", "|dlam| vs scipy", "|dc_e|/c_e", "iter",
            "n_sim", "median ms", "ratio")
    rows = [head]
    for case, runs in design.items():
        for meth, r in runs.items():
            rows.append((case, meth, f"{r['lam']:.12f}", f"{r['c_e']:.10f}",
                         C.fmt_e(r["lam_diff_vs_scipy"]), C.fmt_e(r["c_e_rel_diff_vs_scipy"]),
                         str(r["iterations"]), str(r["n_sim"]), f"{r['median_s'] * 1e3:.1f}",
                         f"{r['ratio']:.3f} [{r['ratio_round_min']:.3f}-"
                         f"{r['ratio_round_max']:.3f}]"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    worst = max(runs["newton"]["ratio"] for runs in design.values())
    print(f"target newton <= {TARGET_DESIGN} x scipy: worst case {worst:.3f} -> "
          f"{'PASS' if worst <= TARGET_DESIGN else 'MISS'}")

    op = bench_operating(repeats)
    print(f"\noperating point of paper-bdc at its design (lam = {op['lam']:.10f}, c_e = "
          f"{op['c_e']:.8f} N s/m, mu = {op['mu']:.6f}) from x_L = -x_s + 1 mm, to "
          f"{ACCURACY:g} m (drift tol {op['tol_drift']:.3g} m)")
    for meth, r in op["runs"].items():
        print(f"  {meth:6s}: |x_L - x*| = {r['error_m']:.2e} m, {r['iterations']} iterations, "
              f"{r['n_sim']} cycles, median {r['median_s'] * 1e3:.1f} ms "
              f"[{r['min_s'] * 1e3:.1f}-{r['max_s'] * 1e3:.1f}], mu = {r['mu']:.9f}")
    speedup = op["runs"]["march"]["ratio"]
    lo, hi = op["runs"]["march"]["ratio_round_min"], op["runs"]["march"]["ratio_round_max"]
    print(f"march / newton time: {speedup:.1f} [{lo:.1f}-{hi:.1f}] -> target >= "
          f"{TARGET_OPERATING:g}: {'PASS' if speedup >= TARGET_OPERATING else 'MISS'}")
    accurate = all(r["error_m"] <= ACCURACY and r["converged"] for r in op["runs"].values())
    path = C.write_json(args.out, "cycle.json", {
        "benchmark": "cycle", "quick": args.quick, "repeats": repeats, "machine": m,
        "tol": TOL, "accuracy": ACCURACY, "design": design, "operating_point": op,
        "targets": {"design_newton_over_scipy": TARGET_DESIGN, "worst_design_ratio": worst,
                    "operating_march_over_newton": TARGET_OPERATING, "speedup": speedup},
        "all_converged": bool(all(r["converged"] for runs in design.values()
                                  for r in runs.values())),
        "operating_accurate": accurate})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
