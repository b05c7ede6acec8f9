"""The solver study over the collection: performance and data profiles,
work-precision diagrams, empirical orders, failures by cause, and AD against
finite differences.

    python benchmarks/study.py [--quick] [--out DIR]

Every method of ``le.study.STUDY_METHODS`` runs with ``solve``'s defaults
(its re-check schedule: ``|x_max - x_s| <= tol`` by simulating, repeated at
10x tighter integrator tolerances when tol < 1000 rtol x_m; each method's
default options; ``lam0 = 1``; default ``SimOptions`` for every method's
strokes, newton-fd's too). A run is *solved* when it converged and the collection's
reference confirms ``|x_max(lam) - x_s| <= 10 tol`` (``le.study``).

* Profiles at ``tol = 1e-12`` m (the library's default) over every case:
  performance profiles on wall time (the smaller of ``REPEATS`` interleaved
  runs) and on strokes (``n_sim``: ipopt counts its callback's strokes, scipy
  its solve_ivp calls, collocation integrates none while it iterates and is
  left out of the stroke profiles), and the data profile.
* Work-precision: tol swept over ``1e-4 ... 1e-13`` m on up to four cases of
  each family; medians of final ``|lam - lam*|``, time and strokes.
* Orders: the computational order ``q = log(e_{k+1}/e_k) / log(e_k/e_{k-1})``
  of the last triple of iterates with ``e = |lam_k - lam*|`` in
  ``[FLOOR, 0.2]`` per run, over every case from ``lam0 = 1, 2, lam*/2,
  2.5 lam*`` (clipped into the bounds); median and spread per method. The
  heuristic's steps cycle (Eq. 8 repeats a step), so its order is the
  R-order of its running-best error (``growth_order`` of convergence.py).
* AD vs FD: the forward difference's relative error against the sensitivity
  derivative at ``lam*`` over steps ``1e-1 ... 1e-14`` on three cases; newton
  vs newton-fd (the textbook ``sqrt(eps)`` step; the step ``1e-6``; strokes
  without sensitivities) at tol 1e-10 and 1e-13 over every case.

Writes ``study.json`` and the figures into ``--out`` (default
``benchmarks/out/study``).
"""
from __future__ import annotations

import math
import statistics
import sys
import time

import numpy as np

import _common as C
import linear_engine as le
from convergence import fit_order, growth_order, running_best
from linear_engine import collection, study
from linear_engine import study_figures as F

REPEATS = 2
TOL = 1e-12
WP_TOLS = tuple(10.0 ** -k for k in range(4, 14))
#: Errors below this are the strokes' accuracy, not the iteration's.
FLOOR = 1e-10
TOP = 0.5
#: Extra starts of halley, in units of lam*: far enough for >= 3 iterates above FLOOR.
HALLEY_STARTS = (0.3, 0.4, 0.5, 0.6, 1.8, 2.5, 3.0)
#: The estimate to compare with theory: a triple's COC fluctuates where the steps
#: alternate: the secant's e+ ~ C e e- uses the least-squares slope of log e_k+1 on log e_k
#: over the run; illinois (a halved end every few steps: its order is per cycle) and the
#: heuristic (repeated steps, plateaus in its running best) use the R-order.
COMPARE = {"heuristic": "r_order", "secant": "ls", "illinois": "r_order"}
THEORY = {"heuristic": "~1.34", "newton": "2", "newton-fd": "2 (1 near the FD floor)",
          "secant": "1.618", "illinois": "1.442", "halley": "3", "ipopt": "~2 (exact Jacobian)",
          "shooting": "2 (Newton in lam, T)", "scipy": "~1.6-1.8 (brentq)"}
FAMILIES = {
    "symmetric": lambda c: "symmetric" in c.tags and "no-load" in c.tags and len(c.tags) == 2 + ("bdc" in c.tags),
    "non-symmetric": lambda c: "non-symmetric" in c.tags and "no-load" in c.tags and
    not {"near-flat", "near-head"} & set(c.tags),
    "load": lambda c: "load" in c.tags and "n-near-1" not in c.tags,
    "hard": lambda c: bool({"near-flat", "near-head", "high-cr", "n-near-1"} & set(c.tags))
    and "load" not in c.tags,
}
FD_CASES = ("eq3", "eq3-load-40", "eq3-near-head-b")
HARD = ("eq3-near-flat-a", "eq3-near-head-b", "eq3-cr40", "eq3-n1.01")


def by_name():
    return {c.name: c for c in collection.cases()}


def profiles(cases, methods, out, repeats):
    """The study at TOL, ``repeats`` times interleaved; the smaller time per run."""
    runs = [study.run_study(cases, methods, tol=TOL) for _ in range(repeats)]
    best = []
    for recs in zip(*(r.records for r in runs)):
        assert len({(r.case, r.method, r.n_sim, r.solved) for r in recs}) == 1, recs
        best.append(min(recs, key=lambda r: r.time_s))
    res = study.StudyResult(tuple(best), runs[0].methods, runs[0].cases, TOL)
    spread = {}
    for m in methods:
        ratio = [max(a.time_s, b.time_s) / min(a.time_s, b.time_s)
                 for a, b in zip(runs[0].of(m), runs[-1].of(m))]
        spread[m] = statistics.median(ratio)
    figs = F.profile_figures(res, out, "png")
    return res, spread, figs


def headline(res):
    out = {}
    for key in ("n_sim", "time_s"):
        taus, rho = study.performance_profile(res.metric(key), taus=[1.0, 2.0])
        win = {m: float(r[0]) for m, r in rho.items()}
        two = {m: float(r[1]) for m, r in rho.items()}
        best = max(win, key=win.get)
        out[key] = {"best": best, "fraction_best": win[best], "rho_1": win, "rho_2": two}
    return out


def work_precision(families, methods, out):
    points, figs, failures = {}, {}, {}
    for fam, cases in families.items():
        recs = []
        for tol in WP_TOLS:
            r = study.run_study(cases, methods, tol=tol)
            recs += r.records
            for rec in r.records:
                if not rec.solved:
                    key = f"{rec.method} @ {tol:.0e}"
                    failures.setdefault(key, {}).setdefault(rec.cause, 0)
                    failures[key][rec.cause] += 1
        points[fam] = F.family_points(recs, methods)
        figs[fam] = str(F.work_precision_figure(points[fam], fam, out / f"wp_{fam}", "png"))
    return points, figs, failures


def coc(e):
    """The computational order of the last triple of errors inside [FLOOR, TOP], or None."""
    e = [v for v in e if v is not None]
    best = None
    for k in range(1, len(e) - 1):
        a, b, c = e[k - 1], e[k], e[k + 1]
        if FLOOR <= c < b < a <= TOP:
            best = math.log(c / b) / math.log(b / a)
    return best


def orders(cases, methods):
    """Per method: the computational order (COC) and the R-order of every run, and their
    median and spread; the R-order is the one to compare with theory for the methods whose
    steps alternate (heuristic, secant, illinois), the COC for the others."""
    per = {m: [] for m in methods}
    for case in cases:
        p, ls = case.params, case.lam_star
        for m in methods:
            if m in ("collocation", "analytic"):
                continue
            factors = HALLEY_STARTS if m == "halley" else (0.5, 2.5)
            starts = sorted({min(max(s, p.lam_min), p.lam_max)
                             for s in (1.0, 2.0) + tuple(f * ls for f in factors)})
            for lam0 in (starts[:1] if m == "scipy" else starts):     # scipy ignores lam0
                r = le.solve(p, m, lam0=lam0, tol=TOL)
                if not r.converged:
                    continue
                e = [abs(h.lam - ls) for h in r.history]
                fit = running_best(e) if m == "heuristic" else e
                q_r = growth_order([fit], lo=FLOOR, hi=TOP, floor_factor=0)["order"]
                q_ls = fit_order([fit], lo=FLOOR, hi=TOP, floor_factor=0)["order"]
                above = sum(FLOOR <= v <= TOP for v in e)
                per[m].append({"case": case.name, "lam0": lam0, "coc": coc(e), "ls": q_ls, "r_order": q_r,
                               "above_floor": above})
    table = {}
    for m, rows in per.items():
        if not rows:
            continue
        if m == "halley":       # only runs with >= 3 iterates above the accuracy floor
            rows = [r for r in rows if r["above_floor"] >= 3]
        entry = {"theory": THEORY.get(m, "-"), "compare": COMPARE.get(m, "coc")}
        for key in ("coc", "ls", "r_order"):
            qs = [r[key] for r in rows if r[key] is not None]
            entry[key] = {"runs": len(qs)} if not qs else {
                "runs": len(qs), "median": float(np.median(qs)),
                "q25": float(np.percentile(qs, 25)), "q75": float(np.percentile(qs, 75)),
                "min": float(min(qs)), "max": float(max(qs))}
        table[m] = entry
    return table, per


def fd_curves(cases, out):
    steps = 10.0 ** -np.arange(1, 15, 0.5)
    curves, data = {}, {}
    for name in cases:
        c = by_name()[name]
        p, lam = c.params, c.lam_star
        ad = le.simulate(p, lam).dx_max_dlam
        x0 = le.simulate(p, lam, options=le.SimOptions(sensitivities=False)).x_max
        errs = []
        for h in steps:
            hh = h * max(1.0, lam)
            x1 = le.simulate(p, lam + hh, options=le.SimOptions(sensitivities=False)).x_max
            errs.append(abs((x1 - x0) / hh - ad) / abs(ad))
        curves[name] = (steps, np.array(errs))
        k = int(np.argmin(errs))
        data[name] = {"steps": steps.tolist(), "rel_error": errs, "best_step": float(steps[k]),
                      "best_rel_error": float(errs[k]),
                      "rel_error_at_sqrt_eps": float(np.interp(math.log(1.49e-8),
                                                               np.log(steps[::-1]),
                                                               np.array(errs)[::-1]))}
    fig = F.fd_error_figure(curves, math.sqrt(2.0 ** -52), out / "fd_vs_ad", "png")
    return data, str(fig)


def ad_vs_fd(cases):
    out = {}
    no_sens = le.SimOptions(sensitivities=False)
    variants = (("newton", "newton", {}, None), ("newton-fd", "newton-fd", {}, None),
                ("newton-fd (fd_step 1e-6)", "newton-fd", {"fd_step": 1e-6}, None),
                ("newton-fd, strokes w/o sensitivities", "newton-fd", {}, no_sens))
    for tol in (1e-10, 1e-13):
        for label, m, opts, sim in variants:
            res = study.run_study(cases, (m,), tol=tol, options={m: opts},
                                  sim_options={m: sim} if sim else None)
            rs = res.records
            fails: dict = {}
            for r in rs:
                if not r.solved:
                    fails[r.cause] = fails.get(r.cause, 0) + 1
            ok = [r for r in rs if r.solved]
            out[f"{label} @ {tol:.0e}"] = {
                "solved": len(ok), "n": len(rs),
                "median_strokes": statistics.median([r.n_sim for r in ok]) if ok else None,
                "total_strokes_solved": sum(r.n_sim for r in ok),
                "median_ms": statistics.median([1e3 * r.time_s for r in ok]) if ok else None,
                "failures": fails}
    return out


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    out = args.out if args.out != C.DEFAULT_OUT else C.DEFAULT_OUT / "study"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    names = by_name()
    allc = collection.cases()
    if args.quick:
        cases = tuple(names[n] for n in ("eq3", "bdc", "eq3-asym-a", "eq3-load-40"))
        methods = study.STUDY_METHODS
        families = {"symmetric": cases[:2], "load": cases[3:]}
        order_cases, fd_names, adfd_cases = cases, FD_CASES[:1], cases
        repeats = 1
        global WP_TOLS
        WP_TOLS = (1e-4, 1e-8, 1e-12)
    else:
        cases, methods, repeats = allc, study.STUDY_METHODS, REPEATS
        # up to four cases per family; the load case with n = 1.05 is left out of the
        # sweeps (its scipy solve takes ~30 s a tolerance)
        families = {f: tuple(c for c in allc if rule(c))[:4] for f, rule in FAMILIES.items()}
        # one case of each hard regime rather than the first four (all near-flat/near-head)
        families["hard"] = tuple(names[n] for n in HARD)
        order_cases, fd_names, adfd_cases = allc, FD_CASES, allc
    print(f"Solver study: {len(cases)} cases, methods {', '.join(methods)}.")
    print(C.machine_line(C.machine()))

    res, spread, figs = profiles(cases, methods, out, repeats)
    wrong = [r for r in res.records if r.cause == study.WRONG_ANSWER]
    print(f"\nAt tol = {TOL:g} m (lam0 = 1; time: the smaller of {repeats} interleaved runs; "
          "the spread line: median over cases of the slower / faster of the two runs):")
    print(res.table())
    print("  time spread: " + ", ".join(f"{m} x{s:.2f}" for m, s in spread.items()))
    print(f"  converged but |x_max - x_s| > 10 tol by the reference: {len(wrong)}")
    head = headline(res)
    for key, h in head.items():
        print(f"  profile on {'strokes' if key == 'n_sim' else 'wall time'}: best on "
              f"{h['fraction_best']:.0%} of the problems: {h['best']}; within 2x of the best: "
              + ", ".join(f"{m} {v:.0%}" for m, v in sorted(h["rho_2"].items(), key=lambda kv: -kv[1])))

    points, wp_figs, wp_fail = work_precision(families, methods, out)
    print(f"\nWork-precision over tol = {WP_TOLS[0]:g} ... {WP_TOLS[-1]:g} m, families: "
          + "; ".join(f"{f}: {', '.join(c.name for c in cs)}" for f, cs in families.items()))
    for fam, pts in points.items():
        print(f"  {fam}: median final |lam - lam*| at the tightest tol solved")
        for m, ps in pts.items():
            if ps:
                t, e, s, n = ps[-1]
                print(f"    {m:12s} tol {t:.0e}: {e:.1e}  {1e3 * s:7.1f} ms  {n:4.0f} strokes")
    print("  failures by method @ tol (cause: count): " +
          ("; ".join(f"{k}: {v}" for k, v in sorted(wp_fail.items())) or "none"))

    table, per = orders(order_cases, methods)
    print(f"\nEmpirical order over the collection, e = |lam_k - lam*| in [{FLOOR:g}, {TOP:g}]: "
          "COC = log(e_k+1/e_k)/log(e_k/e_k-1) of each run's last triple; LS = least-squares slope "
          "of log e_k+1 on log e_k per run; R = exp(slope of ln(-ln e_k) vs k) per run "
          "(heuristic: its running best); halley: runs with >= 3 "
          "iterates in range; * = the estimate comparable with theory")

    def cell(d, star):
        if not d.get("runs"):
            return f"{'-':>24s}"
        return (f"{d['median']:5.2f}{'*' if star else ' '}[{d['q25']:.2f}-{d['q75']:.2f}] "
                f"n={d['runs']:<3d}").rjust(24)
    print(f"  {'method':12s}{'theory':>22s}{'COC med [IQR] runs':>24s}"
          f"{'LS med [IQR] runs':>24s}{'R med [IQR] runs':>24s}")
    for m, t in table.items():
        print(f"  {m:12s}{t['theory']:>22s}" +
              "".join(cell(t[k], t["compare"] == k) for k in ("coc", "ls", "r_order")))

    fd, fd_fig = fd_curves(fd_names, out)
    print("\nForward difference vs sensitivity derivative at lam* (relative error):")
    for name, d in fd.items():
        print(f"  {name}: best {d['best_rel_error']:.1e} at step {d['best_step']:.0e}; "
              f"at sqrt(eps) {d['rel_error_at_sqrt_eps']:.1e}")
    adfd = ad_vs_fd(adfd_cases)
    print("newton (AD) vs newton-fd over the collection:")
    for k, v in adfd.items():
        print(f"  {k:44s} solved {v['solved']}/{v['n']}, median strokes {v['median_strokes']}, "
              f"total {v['total_strokes_solved']}, median {v['median_ms']:.1f} ms, "
              f"failures {v['failures'] or '-'}")

    doc = {"benchmark": "study", "quick": args.quick, "tol": TOL, "machine": C.machine(),
           "methods": list(methods), "cases": [c.name for c in cases], "repeats": repeats,
           "study": res.to_dict(), "time_spread": spread, "headline": head,
           "wrong_answers": len(wrong),
           "work_precision": {"tols": list(WP_TOLS), "families":
                              {f: [c.name for c in cs] for f, cs in families.items()},
                              "points": points, "failures": wp_fail},
           "orders": table, "order_runs": per, "fd_vs_ad": fd, "newton_vs_fd": adfd,
           "figures": {"profile_time": str(figs[0]), "profile_strokes": str(figs[1]),
                       "data_profile": str(figs[2]), "fd_vs_ad": fd_fig,
                       **{f"wp_{k}": v for k, v in wp_figs.items()}},
           "elapsed_s": time.perf_counter() - t0}
    path = C.write_json(out, "study.json", doc)
    print(f"\nwrote {path} and {len(doc['figures'])} figures in {out} "
          f"({doc['elapsed_s']:.0f} s)")
    return 0 if not wrong else 1


if __name__ == "__main__":
    sys.exit(main())
