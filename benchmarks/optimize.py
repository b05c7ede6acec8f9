"""Design optimization: IPOPT with exact first derivatives against SciPy SLSQP with
finite-difference gradients, on the same cycle problems (two varied keys each).

    python benchmarks/optimize.py [--quick] [--out DIR] [--repeats R]

Problems (paper-eq3, maximize power, free c_e, turning points -+x_s):

1. vary x_m in [0.024, 0.05], m_s in [1, 5]; p_peak_l <= 1e7 Pa (the issue's example);
2. vary x_m in [0.024, 0.05], q_in in [10, 40]; p_peak_l <= 4e6 Pa;
3. (scaling, not in the target) four varied keys x_m, m_s, b_l, q_in with p_peak_l <= 1e7 Pa
   and v_peak <= 8 m/s.

Tasks: ``le.optimize(..., method="ipopt")`` (the default "events" formulation: each
point simulated to its turning points, the Jacobian from forward sensitivities
through both strokes; SR1 limited-memory Hessian), the "durations" formulation
(stroke durations as unknowns too), and the baseline ``method="slsqp"`` (SciPy
SLSQP, forward differences of plain simulations, step 1e-6). The same start, the
same re-check. ``n_sim`` counts cycles simulated, ``n_jac`` the Jacobian evaluations
(sensitivities integrated along a cycle; SLSQP's finite differences are in ``n_sim``). Each task's optimum is compared with SLSQP's (objective, keys).

Timing: a warm-up, then ``R`` interleaved rounds with the order rotated each round;
median, min and max per task and ratio = median / SLSQP's median, with the min and
max of the per-round ratios as its spread.

Target (printed PASS/MISS, never asserted): IPOPT <= 0.3 x SLSQP's time.

Writes ``optimize.json`` into ``--out``.
"""
from __future__ import annotations

import functools

import _common as C
import linear_engine as le
from speed import round_robin, stats

TARGET = 0.3

PROBLEMS = {
    "x_m, m_s; p_peak_l <= 1e7": dict(maximize="power", vary={"x_m": (0.024, 0.05),
                                                               "m_s": (1.0, 5.0)},
                                      constraints={"p_peak_l": ("<=", 1e7)}),
    "x_m, q_in; p_peak_l <= 4e6": dict(maximize="power", vary={"x_m": (0.024, 0.05),
                                                                "q_in": (10.0, 40.0)},
                                       constraints={"p_peak_l": ("<=", 4e6)}),
    # scaling: four varied keys (finite differences cost n + 1 cycles a gradient)
    "4 keys; p_peak_l <= 1e7, v_peak <= 8": dict(
        maximize="power", vary={"x_m": (0.024, 0.05), "m_s": (1.0, 5.0), "b_l": (0.03, 0.06),
                                "q_in": (10.0, 40.0)},
        constraints={"p_peak_l": ("<=", 1e7), "v_peak": ("<=", 8.0)}),
}
TARGETED = tuple(PROBLEMS)[:2]      # the target is on two varied keys


def main(argv=None) -> int:
    ap = C.parser(__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None, help="timed rounds (default 5; quick 1)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (1 if args.quick else 5)
    m = C.machine()
    print(C.machine_line(m))
    p = le.EngineParams.from_preset("paper-eq3")
    problems = dict(list(PROBLEMS.items())[:1]) if args.quick else PROBLEMS
    out = {}
    for name, prob in problems.items():
        tasks = {"slsqp": functools.partial(le.optimize, p, method="slsqp", progress=False,
                                            **prob),
                 "ipopt": functools.partial(le.optimize, p, progress=False, **prob),
                 "ipopt[durations]": functools.partial(le.optimize, p, progress=False,
                                                       formulation="durations", **prob)}
        res = {k: f() for k, f in tasks.items()}
        times = round_robin(tasks, repeats, warmup=1)
        base, ref = times["slsqp"], res["slsqp"]
        out[name] = {k: {"converged": r.converged, "objective": r.objective, "varied": r.varied,
                         "binding": list(r.binding), "iterations": r.iterations,
                         "n_sim": r.n_sim, "n_jacobian": r.n_jacobian,
                         "objective_rel_diff_vs_slsqp": abs(r.objective - ref.objective)
                         / abs(ref.objective),
                         "keys_rel_diff_vs_slsqp": max(abs(r.varied[q] - ref.varied[q])
                                                       / abs(ref.varied[q]) for q in r.varied),
                         **stats(times[k], base)}
                     for k, r in res.items()}
    print(f"\nmaximize power on paper-eq3 (free c_e), {repeats} interleaved rounds; "
          "ratio = median time / SLSQP's [min-max of the per-round ratios]")
    head = ("problem", "method", "power W", "varied", "binding", "|dP|/P vs slsqp",
            "|dkey|/key", "iter", "n_sim", "n_jac", "median s", "ratio")
    rows = [head]
    for name, runs in out.items():
        for k, r in runs.items():
            rows.append((name, k, f"{r['objective']:.10g}",
                         ", ".join(f"{q}={v:.8g}" for q, v in r["varied"].items()),
                         " ".join(r["binding"]), C.fmt_e(r["objective_rel_diff_vs_slsqp"]),
                         C.fmt_e(r["keys_rel_diff_vs_slsqp"]), str(r["iterations"]),
                         str(r["n_sim"]), str(r["n_jacobian"]), f"{r['median_s']:.3f}",
                         f"{r['ratio']:.3f} [{r['ratio_round_min']:.3f}-"
                         f"{r['ratio_round_max']:.3f}]"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    worst = max(runs["ipopt"]["ratio"] for name, runs in out.items() if name in TARGETED)
    print(f"target ipopt <= {TARGET} x slsqp (two varied keys): worst problem {worst:.3f} -> "
          f"{'PASS' if worst <= TARGET else 'MISS'}")
    agree = all(r["converged"] and r["objective_rel_diff_vs_slsqp"] <= 1e-7
                for runs in out.values() for r in runs.values())
    path = C.write_json(args.out, "optimize.json", {
        "benchmark": "optimize", "quick": args.quick, "repeats": repeats, "machine": m,
        "target": TARGET, "problems": out, "agree": agree})
    print(f"wrote {path}")
    return 0 if agree else 1


if __name__ == "__main__":
    raise SystemExit(main())
