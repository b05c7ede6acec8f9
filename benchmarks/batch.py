"""Batched strokes and the batched Newton against their loops of single calls.

    python benchmarks/batch.py [--quick] [--out DIR] [--repeats R]

1. ``le.simulate_many`` on N = 64 points against 64 ``le.simulate`` calls, in
   interleaved rounds: (a) paper-eq3 with ``c_e = 40 N s/m``, 64 ``lam`` in
   [0.9, 1.2]; (b) 64 parameter sets of the load map below at ``lam = 1``;
   (c) paper-eq3 (no load), 64 ``lam`` in [0.9, 1.2]. Reported: median (min,
   max) per call, the ratio, and the largest ``|x_max|`` difference between
   the two, with each one's largest error against a stroke at 100x tighter
   integrator tolerances (the reference).
2. The batched Newton ``le.solve_many`` against a serial loop of ``le.solve``
   (newton, ``tol = 1e-12`` m) over the load map of
   ``benchmarks/sweep_throughput.py``: paper-eq3 with ``c_e = 40 N s/m``,
   ``q_in x x_m`` = 40 x 25 = 1000 points (10..30 J, 24..40 mm). Both use the
   sweep's warm starts: point (i, j) (x_m index j varies fastest) starts from
   (i, j-1) extrapolated linearly through (i, j-2), else from (i-1, j)
   (through (i-2, j)), else ``lam0 = 1``. The loop solves the points in that
   order; the batch solves one x_m column (the 40 q_in values) per call,
   column after column, so every point has the same neighbour to start from,
   and passes each point's neighbour's ``t_turn`` as its ``t_guess`` (the
   first column, which has no solved neighbour in the batch, starts from
   ``lam0 = 1``). ``--workers 2`` also times the batch in 2 processes (the
   columns split by q_in halves), pool start-up included. Reported: wall
   time, points per second, the speed-up, strokes per point, that every
   point converged, and ``max |lam_batch - lam_serial|`` against what
   ``tol`` allows (``2 tol / |dx_max/dlam|``).

Timing: a warm-up (CasADi functions built), then ``R`` interleaved rounds
(default 5 for strokes, 3 for the map; quick: 2 and 1 on a 10 x 5 map);
median, min and max of the wall time per task, and the median process (CPU)
time and its ratio (this process's only: not the worker processes').

Targets (printed PASS/MISS, never asserted): ``simulate_many`` at N = 64
``<= 0.25 x`` 64 ``simulate`` calls with the same ``x_max`` to 1e-13 m; the
batched Newton ``>= 5 x`` the points per second of the serial loop.

Writes ``batch.json`` into ``--out``.
"""
from __future__ import annotations

import concurrent.futures as cf
import math
import statistics
import sys
import time

import numpy as np

import _common as C
import linear_engine as le
from speed import round_robin

C_E = 40.0
N_POINTS = 64
TARGET_MANY = 0.25        # simulate_many / 64 simulate
TARGET_SAME = 1e-13       # m, |x_max(simulate_many) - x_max(simulate)|
TARGET_SOLVE = 5.0        # batched Newton points/s over the serial loop's


def load_params() -> le.EngineParams:
    return le.EngineParams.from_preset("paper-eq3").replace(c_e=C_E)


def grid(quick: bool) -> tuple[np.ndarray, np.ndarray]:
    n_q, n_x = (10, 5) if quick else (40, 25)
    return np.linspace(10.0, 30.0, n_q), np.linspace(0.024, 0.040, n_x)


def summary(times: list, base: list, cpu: list, cpu_base: list) -> dict:
    med = statistics.median(times)
    return {"median_s": med, "min_s": min(times), "max_s": max(times), "n": len(times),
            "ratio": med / statistics.median(base), "cpu_median_s": statistics.median(cpu),
            "cpu_ratio": statistics.median(cpu) / statistics.median(cpu_base)}


# -- 1. simulate_many against simulate ------------------------------------------------------
def stroke_sets(quick: bool) -> dict:
    p = load_params()
    lams = np.linspace(0.9, 1.2, N_POINTS)
    qs, xms = grid(False)
    pts = [p.replace(q_in=q, x_m=xm) for q in qs for xm in xms]
    pick = np.linspace(0, len(pts) - 1, N_POINTS).round().astype(int)
    sets = {"paper-eq3 c_e=40, 64 lam in [0.9, 1.2]": ([p] * N_POINTS, list(lams)),
            "64 parameter sets of the load map, lam = 1": ([pts[i] for i in pick],
                                                            [1.0] * N_POINTS)}
    if not quick:
        q = le.EngineParams.from_preset("paper-eq3")
        sets["paper-eq3 (no load), 64 lam in [0.9, 1.2]"] = ([q] * N_POINTS, list(lams))
    return sets


def bench_strokes(quick: bool, repeats: int) -> dict:
    tight = le.SimOptions(rtol=1e-14, atol=1e-16)
    out = {}
    for name, (ps, lams) in stroke_sets(quick).items():
        tasks = {"64 x simulate": lambda: [le.simulate(p, lam) for p, lam in zip(ps, lams)],
                 "simulate_many (N = 64)": lambda: le.simulate_many(ps, lams)}
        cpu: dict = {}
        times = round_robin(tasks, repeats, cpu=cpu)
        one, many = tasks["64 x simulate"](), tasks["simulate_many (N = 64)"]()
        ref = [le.simulate(p, lam, options=tight) for p, lam in zip(ps, lams)]
        diff = max(abs(a.x_max - b.x_max) for a, b in zip(many, one))
        out[name] = {
            "n": N_POINTS,
            "simulate": summary(times["64 x simulate"], times["64 x simulate"],
                                cpu["64 x simulate"], cpu["64 x simulate"]),
            "simulate_many": summary(times["simulate_many (N = 64)"], times["64 x simulate"],
                                     cpu["simulate_many (N = 64)"], cpu["64 x simulate"]),
            "max_x_max_diff": diff,
            "max_t_turn_rel_diff": max(abs(a.t_turn / b.t_turn - 1) for a, b in zip(many, one)),
            "max_dx_max_dlam_rel_diff": max(abs(a.dx_max_dlam / b.dx_max_dlam - 1)
                                            for a, b in zip(many, one)),
            "max_energy_diff_J": max(abs(a.energy_out - b.energy_out) for a, b in zip(many, one)),
            "simulate_error_vs_tight": max(abs(a.x_max - r.x_max) for a, r in zip(one, ref)),
            "simulate_many_error_vs_tight": max(abs(a.x_max - r.x_max) for a, r in zip(many, ref)),
            "cvodes_calls": {"simulate": sum(s.n_integrations for s in one),
                             "simulate_many_per_point": sum(s.n_integrations for s in many)}}
    return out


# -- 2. the batched Newton against the serial loop ---------------------------------------------
def warm_start(lam: dict, i: int, j: int) -> tuple[float, tuple | None]:
    """The sweep's start of point (i, j) and the neighbour it comes from."""
    for one, two in (((i, j - 1), (i, j - 2)), ((i - 1, j), (i - 2, j))):
        if one in lam:
            return (2 * lam[one] - lam[two] if two in lam else lam[one]), one
    return 1.0, None


def clip(p, lam0):
    return min(max(lam0, p.lam_min), p.lam_max)


def serial_loop(p, qs, xms) -> dict:
    lam, rows = {}, {}
    for i, q in enumerate(qs):
        for j, xm in enumerate(xms):
            pp = p.replace(q_in=q, x_m=xm)
            r = le.solve(pp, "newton", lam0=clip(pp, warm_start(lam, i, j)[0]), tol=C.TOL)
            rows[i, j] = r
            if r.converged:
                lam[i, j] = r.lam
    return rows


def batched(p, qs, xms, offset: int = 0) -> dict:
    """One x_m column per solve_many call (``offset``: index of qs[0] in the whole map)."""
    lam, t_turn, rows = {}, {}, {}
    for j, xm in enumerate(xms):
        ps = [p.replace(q_in=q, x_m=xm) for q in qs]
        starts = [warm_start(lam, i, j) for i in range(len(qs))]
        if j == 0:
            starts = [(1.0, None)] * len(qs)        # the column's neighbours are in this batch
        lam0s = [clip(pp, s) for pp, (s, _) in zip(ps, starts)]
        guesses = [t_turn.get(nb) if nb else None for _, nb in starts]
        for i, r in enumerate(le.solve_many(ps, lam0s, C.TOL, t_guesses=guesses)):
            rows[i + offset, j] = r
            if isinstance(r, le.SolveResult) and r.converged:
                lam[i, j], t_turn[i, j] = r.lam, r.t_turn
    return rows


def _half(args):
    p, qs, xms, offset = args
    return batched(p, qs, xms, offset)


def batched_workers(p, qs, xms, workers: int) -> dict:
    halves = np.array_split(np.arange(len(qs)), workers)
    with cf.ProcessPoolExecutor(workers) as ex:
        parts = ex.map(_half, [(p, qs[h], xms, int(h[0])) for h in halves])
        rows = {}
        for part in parts:
            rows.update(part)
    return rows


def bench_map(quick: bool, repeats: int, workers: int | None) -> dict:
    p = load_params()
    qs, xms = grid(quick)
    n = len(qs) * len(xms)
    tasks = {"serial loop of le.solve": lambda: serial_loop(p, qs, xms),
             "le.solve_many, column by column": lambda: batched(p, qs, xms)}
    if workers:
        tasks[f"le.solve_many, {workers} processes"] = \
            lambda: batched_workers(p, qs, xms, workers)
    results = {}
    times = {k: [] for k in tasks}
    cpu = {k: [] for k in tasks}
    for f in list(tasks.values())[:2]:
        f()                                 # warm-up: every CasADi function built
    for r in range(repeats):
        names = list(tasks)[r % len(tasks):] + list(tasks)[:r % len(tasks)]
        for k in names:
            c0, t0 = time.process_time(), time.perf_counter()
            results[k] = tasks[k]()
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)     # this process only (not the workers')
    base = times["serial loop of le.solve"]
    ser = results["serial loop of le.solve"]
    out = {"n_points": n, "grid": {"q_in": qs.tolist(), "x_m": xms.tolist()}, "runs": {}}
    for k, rows in results.items():
        conv = [isinstance(r, le.SolveResult) and r.converged for r in rows.values()]
        diffs, within = [], True
        for key, r in rows.items():
            a = ser[key]
            if r.converged and a.converged:
                d = abs(r.lam - a.lam)
                diffs.append(d)
                if d > 1e-13:
                    slope = abs(le.simulate(p.replace(q_in=qs[key[0]], x_m=xms[key[1]]),
                                            r.lam).dx_max_dlam)
                    within &= d <= 2 * C.TOL / slope + 1e-13
        s = summary(times[k], base, cpu[k], cpu["serial loop of le.solve"])
        out["runs"][k] = {**s, "points_per_s": n / s["median_s"],
                          "speedup": statistics.median(base) / s["median_s"],
                          # the workers' CPU time is not this process's: no CPU ratio there
                          "cpu_speedup": None if "processes" in k else 1.0 / s["cpu_ratio"],
                          "n_sim_per_point": float(np.mean([r.n_sim for r in rows.values()])),
                          "n_batched": sum(bool(r.info.get("batched")) for r in rows.values()),
                          "all_converged": all(conv), "n_failed": conv.count(False),
                          "max_lam_diff_vs_serial": max(diffs) if diffs else math.nan,
                          "lam_diff_within_tol": bool(within)}
    return out


def ms(s):
    return f"{1e3 * s:9.2f}"


def main(argv=None) -> int:
    ap = C.parser(__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None,
                    help="rounds (default 5 for strokes and 3 for the map; quick 2 and 1)")
    ap.add_argument("--workers", type=int, default=None,
                    help="also time the batched map in this many processes")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    reps_strokes = args.repeats or (2 if args.quick else 5)
    reps_map = args.repeats or (1 if args.quick else 3)
    m = C.machine()
    print(f"Batched strokes and Newton: median (min-max) wall time, interleaved rounds "
          f"({reps_strokes} for strokes, {reps_map} for the map), after a warm-up")
    print(C.machine_line(m))
    strokes = bench_strokes(args.quick, reps_strokes)
    print(f"\n1. {N_POINTS} strokes: simulate_many against {N_POINTS} simulate calls"
          "                 ms per call (min - max)   ratio  cpu ratio")
    for name, r in strokes.items():
        print(f"  {name}")
        for k in ("simulate", "simulate_many"):
            t = r[k]
            print(f"    {k:<18}{ms(t['median_s'])} ({ms(t['min_s'])} - {ms(t['max_s'])})"
                  f"{t['ratio']:>8.3f}{t['cpu_ratio']:>11.3f}")
        print(f"    max |x_max diff| {r['max_x_max_diff']:.1e} m (errors against 100x tighter "
              f"tolerances: simulate {r['simulate_error_vs_tight']:.1e} m, simulate_many "
              f"{r['simulate_many_error_vs_tight']:.1e} m); t_turn {r['max_t_turn_rel_diff']:.1e}"
              f" rel, dx_max/dlam {r['max_dx_max_dlam_rel_diff']:.1e} rel, energy "
              f"{r['max_energy_diff_J']:.1e} J")
    mp = bench_map(args.quick, reps_map, args.workers)
    print(f"\n2. {mp['n_points']}-point load map (q_in x x_m, c_e = {C_E:g} N s/m), newton, tol "
          f"{C.TOL:g} m, warm starts")
    print(f"  {'run':<36}{'median s':>9}{'min':>8}{'max':>8}{'points/s':>10}{'speed-up':>10}"
          f"{'cpu speed-up':>14}{'strokes/pt':>12}  converged  max |lam - lam_serial|")
    for k, r in mp["runs"].items():
        cpu = "-" if r["cpu_speedup"] is None else f"{r['cpu_speedup']:.2f}"
        print(f"  {k:<36}{r['median_s']:>9.2f}{r['min_s']:>8.2f}{r['max_s']:>8.2f}"
              f"{r['points_per_s']:>10.1f}{r['speedup']:>10.2f}{cpu:>14}"
              f"{r['n_sim_per_point']:>12.2f}  "
              f"{'all' if r['all_converged'] else str(r['n_failed']) + ' NOT':<9}  "
              f"{r['max_lam_diff_vs_serial']:.1e}"
              f"{'' if r['lam_diff_within_tol'] else ' (beyond 2 tol/|dx_max/dlam|)'}")
    targets = []
    rows = [{"set": k, "value": r["simulate_many"]["ratio"], "same": r["max_x_max_diff"],
             "pass": r["simulate_many"]["ratio"] <= TARGET_MANY
             and r["max_x_max_diff"] <= TARGET_SAME} for k, r in strokes.items()]
    targets.append({"target": f"simulate_many at N = {N_POINTS} <= {TARGET_MANY:g} x "
                    f"{N_POINTS} simulate calls, same x_max to {TARGET_SAME:g} m",
                    "rows": rows, "status": "PASS" if all(r["pass"] for r in rows) else "MISS"})
    sp = mp["runs"]["le.solve_many, column by column"]["speedup"]
    targets.append({"target": f"batched Newton >= {TARGET_SOLVE:g} x the points/s of the serial "
                    "loop (one process)", "value": sp, "extrapolated": args.quick,
                    "status": "PASS" if sp >= TARGET_SOLVE else "MISS"})
    print("\nTargets:")
    for t in targets:
        detail = ", ".join(f"{r['value']:.3f} ({r['same']:.1e} m)" + ("" if r["pass"] else
                           " (miss)") for r in t["rows"]) if "rows" in t else f"{t['value']:.2f}x"
        print(f"  {t['status']:<5} {t['target']}: {detail}")
    doc = {"benchmark": "batch", "quick": args.quick, "machine": m, "tol": C.TOL,
           "repeats": {"strokes": reps_strokes, "map": reps_map}, "params": load_params().to_dict(),
           "strokes": strokes, "map": mp, "targets": targets,
           "all_converged": all(r["all_converged"] for r in mp["runs"].values()),
           "elapsed_s": time.perf_counter() - t_start}
    path = C.write_json(args.out, "batch.json", doc)
    print(f"wrote {path} ({doc['elapsed_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
