"""Wall time of a full solve by every method and of one x_max evaluation,
as ratios to the SciPy baseline, and the process's peak memory.

    python benchmarks/speed.py [--quick] [--out DIR] [--repeats R] [--methods newton,...]

Full solve: ``le.solve(p, method, lam0, tol=1e-12)`` from ``lam0 = 1`` and
``2`` (``scipy`` brackets and ``analytic`` is closed form: both ignore
``lam0`` and run once); ``tol = 1e-12`` m puts ``|lam - lam*| <= 1e-10``
for every method, which is checked and printed. ``collocation`` runs with its
defaults (which solve a second, refined mesh for the error estimate) and,
as an extra row, without that estimate. The baseline is method ``scipy``
(solve_ivp DOP853 with an event, brentq).

One evaluation, at ``lam = lam*``: ``le.simulate`` with ``dx_max/dlam``, the
same with the warm start ``t_guess`` that solvers pass, the same with
``SimOptions(sensitivities=False)`` (the cost of x_max alone), and the
closed form; the baseline is
``x_max_scipy`` (one DOP853 event solve, no derivative).

Timing: after a warm-up (every task twice: CasADi functions built, caches
warm), ``R`` interleaved rounds in one process, round-robin over the tasks
with the order rotated each round, so that drift and order effects fall on
every task alike. Reported: median, min and max per task; ratio = median /
median of the baseline (and the median of the per-round ratios, in JSON).

Also the process (CPU) time of the same calls and its ratio ("cpu x
scipy"): on a machine shared with other jobs it is inflated less than wall
time by waiting for a core (a long call is preempted more often).

Targets (printed PASS/MISS, never asserted, on the wall-time ratios):
Newton's full solve <= 0.1 x the SciPy baseline; one x_max with derivative
<= 0.3 x one SciPy event solve; Newton <= 5 simulations from lam0 = 1 and 2.

Writes ``speed.json`` into ``--out``.
"""
from __future__ import annotations

import functools
import gc
import resource
import statistics
import sys
import time


import _common as C
import linear_engine as le
from linear_engine.solvers.scipy_baseline import x_max_scipy

LAM_GOAL = 1e-10          # |lam - lam*| every full solve must reach
TARGET_SOLVE = 0.1        # Newton full solve / scipy full solve
TARGET_EVAL = 0.3         # simulate (with derivative) / x_max_scipy
TARGET_NSIM = 5           # Newton strokes from lam0 = 1 and 2


def simulate_no_sens(p, lam):
    return le.simulate(p, lam, options=NO_SENS)


NO_SENS = le.SimOptions(sensitivities=False)


# -- timing -----------------------------------------------------------------------------
def round_robin(tasks: dict, repeats: int, warmup: int = 2, cpu: dict | None = None) -> dict:
    """Seconds per call of each task over ``repeats`` interleaved, rotated rounds.

    ``cpu``: a dict that receives the process (CPU) seconds of the same calls,
    which a machine shared with other jobs inflates less than wall time.
    """
    for _ in range(warmup):
        for f in tasks.values():
            f()
    names = list(tasks)
    times = {k: [] for k in names}
    if cpu is not None:
        cpu.update({k: [] for k in names})
    for r in range(repeats):
        gc.collect()
        k0 = r % len(names)
        for k in names[k0:] + names[:k0]:
            f = tasks[k]
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
            if cpu is not None:
                cpu[k].append(time.process_time() - c0)
    return times


def stats(times: list, base: list, cpu: list | None = None, cpu_base: list | None = None) -> dict:
    med, bmed = statistics.median(times), statistics.median(base)
    rounds = [t / b for t, b in zip(times, base)]
    out = {"median_s": med, "min_s": min(times), "max_s": max(times), "n": len(times),
           "ratio": med / bmed, "ratio_paired_median": statistics.median(rounds),
           "ratio_round_min": min(rounds), "ratio_round_max": max(rounds)}
    if cpu:
        out.update(cpu_median_s=statistics.median(cpu),
                   cpu_ratio=statistics.median(cpu) / statistics.median(cpu_base))
    return out


# -- the two benchmarks ---------------------------------------------------------------
def solve_tasks(p, methods, starts):
    """(name -> zero-argument callable, name -> (method, lam0, options))."""
    spec = {}
    for m in methods:
        if m == "analytic" and p.c_e > 0:
            continue
        for lam0 in (starts if m not in ("scipy", "analytic") else starts[:1]):
            spec[f"{m}@{lam0:g}" if m not in ("scipy", "analytic") else m] = (m, lam0, {})
            if m == "collocation":
                spec[f"collocation[no error estimate]@{lam0:g}"] = (m, lam0, {"estimate_error": False})
    tasks = {k: functools.partial(le.solve, p, m, lam0=lam0, tol=C.TOL, **o)
             for k, (m, lam0, o) in spec.items()}
    return tasks, spec


def bench_solves(p, lam_star, methods, starts, repeats):
    tasks, spec = solve_tasks(p, methods, starts)
    checks = {}
    for k, f in tasks.items():
        r = f()
        checks[k] = {"lam": r.lam, "lam_error": abs(r.lam - lam_star), "converged": r.converged,
                     "n_sim": r.n_sim, "iterations": r.iterations,
                     "meets_goal": bool(abs(r.lam - lam_star) <= LAM_GOAL and r.converged)}
    cpu: dict = {}
    times = round_robin(tasks, repeats, cpu=cpu)
    base = times["scipy"]
    return {k: {"method": spec[k][0], "lam0": spec[k][1], "options": spec[k][2],
                **checks[k], **stats(times[k], base, cpu[k], cpu["scipy"])} for k in tasks}


def bench_evals(p, lam, repeats):
    ref = le.simulate(p, lam)
    tasks = {"x_max_scipy (no derivative)": lambda: x_max_scipy(p, lam),
             "simulate (with derivative)": lambda: le.simulate(p, lam),
             "simulate, warm t_guess (as in solvers)":
                 lambda: le.simulate(p, lam, t_guess=ref.t_turn),
             "simulate without sensitivities": lambda: simulate_no_sens(p, lam)}
    if p.c_e == 0:
        tasks["closed form reference.x_max"] = lambda: le.reference.x_max(p, lam)
    values = {"x_max_scipy (no derivative)": x_max_scipy(p, lam)[0],
              "simulate (with derivative)": ref.x_max,
              "simulate, warm t_guess (as in solvers)": le.simulate(p, lam, t_guess=ref.t_turn).x_max,
              "simulate without sensitivities": simulate_no_sens(p, lam).x_max}
    if p.c_e == 0:
        values["closed form reference.x_max"] = le.reference.x_max(p, lam)
    cpu: dict = {}
    times = round_robin(tasks, repeats, cpu=cpu)
    base = "x_max_scipy (no derivative)"
    return {k: {"x_max": values[k], "x_max_minus_simulate": values[k] - ref.x_max,
                **stats(times[k], times[base], cpu[k], cpu[base])} for k in tasks}, \
        ref.n_integrations


def newton_sims(p) -> dict:
    return {lam0: le.solve(p, "newton", lam0=lam0, tol=C.TOL).n_sim for lam0 in C.STARTS}


# -- main ----------------------------------------------------------------------------------
def ms(s):
    return f"{1e3 * s:8.2f}"


def main(argv=None) -> int:
    ap = C.parser(__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None,
                    help="rounds of full solves (default 20, quick 3); one evaluation gets 5x")
    ap.add_argument("--methods", default=None,
                    help="comma-separated methods to time (default all; scipy, the baseline, "
                         "and newton, of the targets, are always timed)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    all_cases = C.cases(False)
    cases = {"paper-eq3": all_cases["paper-eq3"]} if args.quick else all_cases
    reps = args.repeats or (3 if args.quick else 20)
    reps_eval = 5 * reps
    methods = le.METHODS if not args.methods else \
        tuple(m for m in le.METHODS if m in args.methods.split(",") or m in ("scipy", "newton"))
    m = C.machine()
    print(f"Speed: median (min-max) wall time in ms, {reps} interleaved rounds for full solves, "
          f"{reps_eval} for one evaluation, after a warm-up")
    print(C.machine_line(m))
    results, evals, nsim, n_int = {}, {}, {}, {}
    for case, p in cases.items():
        ref = C.reference_root(p)
        lam_star = ref["lam_star"]
        print(f"\n{case}: {C.case_note(case)}; lam* = {lam_star:.13f} ({ref['source']})")
        res = bench_solves(p, lam_star, methods, C.STARTS, reps)
        results[case] = res
        print(f"  full solve, tol = {C.TOL:g} m              median (   min -    max)   x scipy"
              f"  cpu x scipy  n_sim  |lam - lam*|  <= {LAM_GOAL:g}")
        for k, r in res.items():
            print(f"  {k:<40}{ms(r['median_s'])} ({ms(r['min_s'])} - {ms(r['max_s'])})"
                  f"{r['ratio']:>9.3f}{r['cpu_ratio']:>13.3f}{r['n_sim']:>7}{r['lam_error']:>14.1e}  "
                  f"{'yes' if r['meets_goal'] else 'NO'}")
        ev, n_int[case] = bench_evals(p, lam_star, reps_eval)
        evals[case] = ev
        print(f"  one evaluation at lam*                     median (   min -    max)   x scipy"
              f"  cpu x scipy  x_max - simulate's")
        for k, r in ev.items():
            print(f"  {k:<40}{ms(r['median_s'])} ({ms(r['min_s'])} - {ms(r['max_s'])})"
                  f"{r['ratio']:>9.3f}{r['cpu_ratio']:>13.3f}  {r['x_max_minus_simulate']:+.1e} m")
        print(f"  (simulate: {n_int[case]} CVODES calls per stroke at lam*: grid pass + "
              "Newton on the turning time)")
    for case, p in all_cases.items():
        nsim[case] = newton_sims(p)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss   # KiB on Linux
    peak_mib = peak / 1024.0 if sys.platform != "darwin" else peak / 2 ** 20

    # Targets, read from the measurements above.
    targets = []

    def target(name, goal, rows):
        ok = all(r["pass"] for r in rows)
        targets.append({"target": name, "goal": goal, "status": "PASS" if ok else "MISS",
                        "rows": rows})

    target(f"Newton full solve <= {TARGET_SOLVE:g} x SciPy baseline", TARGET_SOLVE,
           [{"case": c, "lam0": lam0, "value": results[c][f"newton@{lam0:g}"]["ratio"],
             "pass": results[c][f"newton@{lam0:g}"]["ratio"] <= TARGET_SOLVE}
            for c in results for lam0 in C.STARTS])
    target(f"one x_max with derivative <= {TARGET_EVAL:g} x one SciPy event solve", TARGET_EVAL,
           [{"case": c, "value": evals[c]["simulate (with derivative)"]["ratio"],
             "pass": evals[c]["simulate (with derivative)"]["ratio"] <= TARGET_EVAL}
            for c in evals])
    target("Newton <= 5 simulations from lam0 = 1 and 2", TARGET_NSIM,
           [{"case": c, "lam0": lam0, "value": n, "pass": n <= TARGET_NSIM}
            for c in nsim for lam0, n in nsim[c].items()])
    print("\nTargets:")
    for t in targets:
        detail = ", ".join(
            r["case"] + (f" lam0={r['lam0']:g}" if "lam0" in r else "") + f": {r['value']:.3g}"
            + ("" if r["pass"] else " (miss)") for r in t["rows"])
        print(f"  {t['status']:<5} {t['target']}: {detail}")
    goal_ok = all(r["meets_goal"] for res in results.values() for r in res.values())
    print(f"\nEvery full solve reached |lam - lam*| <= {LAM_GOAL:g}: {'yes' if goal_ok else 'NO'}")
    print(f"peak memory (ru_maxrss): {peak_mib:.1f} MiB")
    doc = {"benchmark": "speed", "quick": args.quick, "tol": C.TOL, "lam_goal": LAM_GOAL,
           "repeats": {"full_solve": reps, "one_evaluation": reps_eval, "warmup": 2},
           "machine": m, "methods": list(methods),
           "cases": {c: {"params": p.to_dict(), "note": C.case_note(c)} for c, p in cases.items()},
           "full_solve": results, "one_evaluation": evals,
           "simulate_cvodes_calls": n_int, "newton_n_sim": nsim, "targets": targets,
           "all_meet_lam_goal": goal_ok, "peak_memory_mib": peak_mib,
           "elapsed_s": time.perf_counter() - t_start}
    path = C.write_json(args.out, "speed.json", doc)
    print(f"wrote {path} ({doc['elapsed_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
