"""Throughput of a design-map sweep, points per second: serial and with worker processes,
batched (the default) and per point (``batch=False``).

    python benchmarks/sweep_throughput.py [--quick] [--out DIR] [--repeats R] [--casadi-map]

The sweep: ``le.sweep`` over ``q_in x x_m`` = 40 x 25 = 1000 points (10..30 J,
24..40 mm) on paper-eq3 with a generator load ``c_e = 40 N s/m``, method
``newton`` at ``tol = 1e-12`` m, each point warm-started from its
neighbours. Every run is the whole sweep as a user runs it: the CSV written
and fsync'd row by row into ``--out``, the process pool started (and its
workers' CasADi functions built) inside the timing. ``serial`` is
``workers=1`` (in this process), ``workers=2`` two processes; each both
batched (the default: each process solves its points in waves of
``le.solve_many`` along ``x_m``) and per point (``batch=False``: one
``le.solve`` a point, the same warm starts -- the serial loop of ``le.solve``
the batched sweep is measured against). The four settings are run
interleaved, round-robin in a rotating order, so that a change of the
machine's load affects all alike. ``--quick``: 10 x 5 points, one repeat.

Reported: median (min, max) wall time over ``R`` repeats (default 3), points
per second, the speed-up, strokes integrated per point, and the largest
``|lam_parallel - lam_serial|`` (the warm-start neighbours differ at chunk
edges, so the two agree to what ``tol`` on ``x_max`` allows, not bitwise).

``--casadi-map`` also times the alternative to the local backend's worker
processes (``linear_engine.sweeps.backends``): ``casadi.Function.map(n,
"thread", 2)`` over a ``rootfinder`` of free-time shooting built from CasADi
alone (the library's methods call back into Python, which holds the GIL, so
only such a pure-CasADi formulation can use threads; it also gives up the
choice of method), on the same grid, serial map and 2 threads. Compare its
points/s with the ``workers=2`` row: that comparison is why sweeps use
processes.

The cycle: ``le.sweep(problem="cycle")`` (the design problem, free key ``c_e``,
``tol = 1e-12`` m) over ``q_in x x_m`` = 32 x 8 = 256 points of the same
ranges on paper-eq3 (``--quick``: 8 x 4), serial, batched (waves of
``le.solve_cycle_many``) and per point (one ``le.solve_cycle`` a point, the
same warm starts), interleaved; reported as above, with cycles per point and
the largest relative differences of ``lam`` and ``c_e`` between the two.

Targets (printed PASS/MISS, never asserted): the whole 1000-point sweep in
at most 30 s with 2 workers on a 2-core machine; the batched serial sweep at
least 5x the points per second of the per-point serial sweep (issue 12).

Writes ``sweep_throughput.json`` into ``--out``.
"""
from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _common as C
import linear_engine as le
from linear_engine.sweeps import backends

TARGET_S = 30.0           # the whole 1000-point sweep, 2 workers
TARGET_BATCH = 5.0        # batched serial sweep / per-point serial sweep, points per second
C_E = 40.0


def grid(quick: bool) -> dict:
    n_q, n_x = (10, 5) if quick else (40, 25)
    return {"q_in": np.linspace(10.0, 30.0, n_q).tolist(),
            "x_m": np.linspace(0.024, 0.040, n_x).tolist()}


def timed_sweep(p, g, workers, folder: Path, batch: bool = True):
    with tempfile.TemporaryDirectory(dir=folder) as d:
        t0 = time.perf_counter()
        table = le.sweep(p, g, workers=workers, out=Path(d) / "sweep.csv", batch=batch)
        elapsed = time.perf_counter() - t0
    return elapsed, table


def summarize(times, table, n):
    med = statistics.median(times)
    return {"median_s": med, "min_s": min(times), "max_s": max(times), "repeats": len(times),
            "points_per_s": n / med, "workers": table.workers,
            "n_sim_per_point": float(np.mean([r["n_sim"] for r in table])),
            "all_converged": table.all_converged, "n_failed": len(table.failed)}


# -- the alternative: CasADi map with threads ----------------------------------------------
def casadi_map(p, g, threads: int = 2) -> dict:
    """Shooting on (lam, T) for every point with one mapped CasADi rootfinder."""
    import casadi as ca

    from linear_engine import cvodes, model
    from linear_engine import stroke as sim
    from linear_engine.solvers.shooting import scaled_ode
    P, pvec = model.symbolic_params()
    lam, T = ca.SX.sym("lam"), ca.SX.sym("T")
    y = ca.SX.sym("y", 2)
    dyn = scaled_ode(P, y, lam, T)
    integ = ca.integrator("I", "cvodes", {"x": y, "p": ca.vertcat(lam, T, pvec), "ode": dyn},
                          0.0, [1.0], cvodes.options(le.SimOptions()))
    keys = le.EngineParams.keys()
    u, pv, t_g = ca.MX.sym("u", 2), ca.MX.sym("pv", len(keys)), ca.MX.sym("Tg")
    k = dict(zip(keys, ca.vertsplit(pv)))
    t_m = u[1] * t_g
    yf = integ(x0=ca.vertcat(k["x0"] / k["x_m"], 0), p=ca.vertcat(u[0], t_m, pv))["xf"]
    xf, vf = k["x_m"] * yf[0], k["x_m"] * yf[1] / t_m
    v_scale = (k["x_s"] - k["x0"]) / t_g
    res = ca.Function("g", [u, ca.vertcat(pv, t_g)],
                      [ca.vertcat((xf - k["x_s"]) / k["x_s"], vf / v_scale)])
    rf = ca.rootfinder("rf", "newton", res, {"abstol": 1e-12 / 0.0225, "max_iter": 50,
                                             "error_on_fail": False})
    pts = [p.replace(q_in=q, x_m=xm) for q in g["q_in"] for xm in g["x_m"]]
    n = len(pts)
    u0 = np.ones((2, n))
    # Start T from the library's quadrature estimate of the stroke time at lam = 1.
    par = np.array([list(q.resolved().values()) + [sim._t_estimate(q, 1.0)]
                    for q in pts]).T
    out = {}
    for name, f in (("serial", rf.map(n, "serial")), (f"thread x{threads}",
                                                      rf.map(n, "thread", threads))):
        t0 = time.perf_counter()
        sol = np.array(f(u0, par))
        dt = time.perf_counter() - t0
        out[name] = {"seconds": dt, "points_per_s": n / dt, "lam": sol[0].tolist()}
    # The re-check of every point (as solve does): the first turning point at x_s within tol.
    lam = np.array(out["serial"]["lam"])
    ok = 0
    for i, q in enumerate(pts):
        try:
            ok += bool(q.lam_min <= lam[i] <= q.lam_max
                       and abs(le.simulate(q, float(lam[i])).x_max - q.x_s) <= 1e-10)
        except (le.IntegrationError, le.ParameterError):
            pass
    for r in out.values():
        r["n_converged"] = ok
        r["same_as_serial"] = bool(np.array_equal(r.pop("lam"), lam, equal_nan=True))
    return out


def cycle_grid(quick: bool) -> dict:
    n_q, n_x = (8, 4) if quick else (32, 8)
    return {"q_in": np.linspace(10.0, 30.0, n_q).tolist(),
            "x_m": np.linspace(0.024, 0.040, n_x).tolist()}


def cycle_sweeps(quick: bool, reps: int) -> dict:
    """The cycle sweep batched and per point, serial, interleaved."""
    p = le.EngineParams.from_preset("paper-eq3")
    g = cycle_grid(quick)
    n = math.prod(len(v) for v in g.values())
    le.solve_cycle(p)
    times, tables = {True: [], False: []}, {}
    for r in range(reps):
        for batch in ((True, False) if r % 2 == 0 else (False, True)):
            t0 = time.perf_counter()
            tables[batch] = le.sweep(p, g, problem="cycle", workers=1, batch=batch, tol=C.TOL)
            times[batch].append(time.perf_counter() - t0)
    ratios = [b / a for a, b in zip(times[True], times[False])]
    rel = lambda k: max(abs(a[k] - b[k]) / abs(b[k]) for a, b in zip(tables[True], tables[False])
                        if a["converged"] and b["converged"])
    same = [(a["converged"], a["cause"]) for a in tables[True]] == \
        [(b["converged"], b["cause"]) for b in tables[False]]
    out = {"grid": g, "n_points": n, "free": "c_e",
           "runs": {name: summarize(times[b], tables[b], n)
                    for name, b in (("batched", True), ("per point", False))},
           "speedup": {"median": statistics.median(ratios), "min": min(ratios),
                       "max": max(ratios)},
           "max_rel_diff_lam": rel("lam"), "max_rel_diff_c_e": rel("c_e"),
           "same_converged_and_cause": same}
    print(f"\nCycle sweep: {n} points (q_in {len(g['q_in'])} x x_m {len(g['x_m'])}) on "
          f"paper-eq3, design with free c_e, newton, tol {C.TOL:g} m, serial; median of {reps}")
    print(f"  {'run':<22}{'median s':>10}{'min':>8}{'max':>8}{'points/s':>10}"
          f"{'cycles/pt':>12}  converged")
    for name, r in out["runs"].items():
        print(f"  {name:<22}{r['median_s']:>10.2f}{r['min_s']:>8.2f}{r['max_s']:>8.2f}"
              f"{r['points_per_s']:>10.1f}{r['n_sim_per_point']:>12.3f}  "
              f"{'all' if r['all_converged'] else str(r['n_failed']) + ' NOT'}")
    sp = out["speedup"]
    print(f"  batched / per point: {sp['median']:.2f}x (rounds {sp['min']:.2f}-{sp['max']:.2f}x);"
          f" max relative difference lam {out['max_rel_diff_lam']:.1e}, c_e "
          f"{out['max_rel_diff_c_e']:.1e}; same converged/cause: {'yes' if same else 'NO'}")
    return out


def main(argv=None) -> int:
    ap = C.parser(__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None, help="runs per setting (default 3, quick 1)")
    ap.add_argument("--casadi-map", action="store_true",
                    help="also time casadi Function.map with threads (~25 s at full size)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    reps = args.repeats or (1 if args.quick else 3)
    p = le.EngineParams.from_preset("paper-eq3").replace(c_e=C_E)
    g = grid(args.quick)
    n = math.prod(len(v) for v in g.values())
    args.out.mkdir(parents=True, exist_ok=True)
    m = C.machine()
    start_method = backends.mp_context().get_start_method()
    print(f"Sweep throughput: {n} points (q_in {len(g['q_in'])} x x_m {len(g['x_m'])}) on "
          f"paper-eq3 with c_e = {C_E:g} N s/m, newton, tol {C.TOL:g} m; median of {reps}")
    print(C.machine_line(m) + f"; pool start method {start_method}")
    le.solve(p)                            # CasADi functions built once, outside the timing
    settings = {"serial": (1, True), "workers=2": (2, True),
                "serial, per point": (1, False), "workers=2, per point": (2, False)}
    names = list(settings)
    times = {k: [] for k in names}
    tables = {}
    for r in range(reps):                  # interleaved: each round all four, order rotated
        for name in names[r % 4:] + names[:r % 4]:
            dt, tables[name] = timed_sweep(p, g, *settings[name][:1], args.out,
                                           batch=settings[name][1])
            times[name].append(dt)
    every = {k: summarize(times[k], tables[k], n) for k in names}
    runs = {k: every[k] for k in ("serial", "workers=2")}
    per_point = {k: every[k] for k in names[2:]}
    ratios = [b / a for a, b in zip(times["serial"], times["serial, per point"])]
    batch_speedup = {"median": statistics.median(ratios), "min": min(ratios),
                     "max": max(ratios),
                     "of_medians": every["serial, per point"]["median_s"]
                     / every["serial"]["median_s"]}
    ser, par = tables["serial"], tables["workers=2"]
    diffs = [abs(a["lam"] - b["lam"]) for a, b in zip(ser, par)]
    # What tol on x_max allows: |d lam| <= 2 tol / |dx_max/dlam| at each point.
    def allowed(a):
        q = p.replace(q_in=a["q_in"], x_m=a["x_m"])
        return 2 * C.TOL / abs(le.simulate(q, a["lam"]).dx_max_dlam) + 1e-13
    within = all(d <= allowed(a) for a, d in zip(ser, diffs) if d > 1e-13)
    one = tables["serial, per point"]       # batched against per point, same warm starts
    b_diffs = [abs(a["lam"] - b["lam"]) for a, b in zip(ser, one)]
    b_within = all(d <= allowed(a) for a, d in zip(one, b_diffs) if d > 1e-13) and \
        [(a["converged"], a["cause"]) for a in ser] == [(b["converged"], b["cause"]) for b in one]
    within = within and b_within
    speedup = runs["serial"]["median_s"] / runs["workers=2"]["median_s"]
    print(f"\n  {'run':<22}{'median s':>10}{'min':>8}{'max':>8}{'points/s':>10}"
          f"{'strokes/pt':>12}  converged")
    for name, r in every.items():
        print(f"  {name:<22}{r['median_s']:>10.2f}{r['min_s']:>8.2f}{r['max_s']:>8.2f}"
              f"{r['points_per_s']:>10.1f}{r['n_sim_per_point']:>12.3f}  "
              f"{'all' if r['all_converged'] else str(r['n_failed']) + ' NOT'}")
    print(f"  speed-up with 2 workers: {speedup:.2f}x; max |lam_2 - lam_1| = {max(diffs):.1e} "
          f"(median {statistics.median(diffs):.1e}); within 2 tol / |dx_max/dlam|: "
          f"{'yes' if within else 'NO'}")
    print(f"  batched / per point, serial: {batch_speedup['median']:.2f}x (rounds "
          f"{batch_speedup['min']:.2f}-{batch_speedup['max']:.2f}x); 2 workers: "
          f"{per_point['workers=2, per point']['median_s'] / runs['workers=2']['median_s']:.2f}x;"
          f" max |lam_batched - lam_per_point| = {max(b_diffs):.1e}, same converged/cause "
          f"and within 2 tol / |dx_max/dlam|: {'yes' if b_within else 'NO'}")
    cycle = cycle_sweeps(args.quick, reps)
    cm = None
    if args.casadi_map:
        cm = casadi_map(p, g)
        print("\n  casadi Function.map of a shooting rootfinder (the alternative to processes):")
        for name, r in cm.items():
            print(f"  {name:<12}{r['seconds']:>10.2f} s{r['points_per_s']:>10.1f} points/s  "
                  f"{r['n_converged']} of {n} at x_s within 1e-10 m (checked with simulate)")
    scale = 1000 / n                       # quick: extrapolated to 1000 points
    goal = runs["workers=2"]["median_s"] * scale
    status = "PASS" if goal <= TARGET_S else "MISS"
    note = "" if n == 1000 else f" (extrapolated from {n} points)"
    print(f"\nTarget: {status} the 1000-point sweep with 2 workers in <= {TARGET_S:g} s: "
          f"{goal:.1f} s{note}")
    b_status = "PASS" if batch_speedup["median"] >= TARGET_BATCH else "MISS"
    print(f"Target: {b_status} batched serial sweep >= {TARGET_BATCH:g}x the per-point serial "
          f"sweep: {batch_speedup['median']:.2f}x")
    doc = {"benchmark": "sweep_throughput", "quick": args.quick, "machine": m,
           "start_method": start_method, "params": p.to_dict(), "grid": g, "n_points": n,
           "method": "newton", "tol": C.TOL, "runs": runs, "speedup": speedup,
           "max_lam_diff": max(diffs), "median_lam_diff": statistics.median(diffs),
           "lam_diff_within_tol": within, "per_point_runs": per_point,
           "batch_speedup": batch_speedup, "max_lam_diff_batched": max(b_diffs),
           "batch_target": {"target": f"batched serial sweep >= {TARGET_BATCH:g}x per point",
                            "value": batch_speedup["median"], "status": b_status},
           "all_converged": all(r["all_converged"] for r in every.values()),
           "casadi_map": cm, "cycle": cycle,
           "targets": [{"target": f"1000-point sweep with 2 workers <= {TARGET_S:g} s",
                        "value_s": goal, "extrapolated": n != 1000, "status": status}],
           "elapsed_s": time.perf_counter() - t_start}
    path = C.write_json(args.out, "sweep_throughput.json", doc)
    print(f"wrote {path} ({doc['elapsed_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
