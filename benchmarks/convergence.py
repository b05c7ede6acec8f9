"""Convergence of every method: |lam_j - lam*| and |x_max - x_s| per iterate
and per stroke simulated, and the empirical order of convergence.

    python benchmarks/convergence.py [--quick] [--out DIR]

For each method of ``le.METHODS`` (``analytic`` is listed but not iterated:
it is one closed-form evaluation), from ``lam0 = 1`` and ``2``, on the cases
of ``_common.cases``: paper-eq3, paper-bdc, a non-symmetric case and a
generator-load case (``c_e = 40 N s/m``; its ``lam*`` comes from a tight
SciPy solve, the closed form needs ``c_e = 0``). Every solve uses
``tol = 1e-12`` m, the library's default.

Order of convergence. From consecutive errors ``e_j = |lam_j - lam*|``: the
least-squares slope ``q`` of ``log e_{j+1}`` against ``log e_j`` over the
pairs where both errors lie in the asymptotic range
``[max(1e-11, 10 e_final), 1e-2]`` (above it the iteration is not yet
asymptotic; below it the error is the accuracy of the strokes or of the
discretization, not of the iteration). Pairs of both starts are pooled per
case (the constant of ``e_{j+1} = C e_j^q`` is the same there) and over all
cases per method. For the heuristic the steps cycle (Eq. 7's secant step,
then Eq. 8's repeated step, which jumps back across the root), so its fit is
on the running-best error ``min_{k<=j} e_k``. A second estimate, the
R-order ``q_R = exp(slope of ln(-ln e_j) against j)`` (the factor by which
the number of correct digits grows per iterate, over the same range, one
intercept per run when pooled), is the one that measures the heuristic's
order per evaluation: its running best has plateaus (pairs ``e, e``), which
pull the pair slope below 1.

Every iterate of heuristic, newton, ipopt, shooting and scipy costs one
stroke (shooting: one sensitivity integration; scipy: one solve_ivp event
solve), so the order per iterate is also the order per simulation;
``n_sim_at`` is the number of strokes integrated up to each iterate
(shooting integrates one stroke first for its guess of T; scipy's strokes
are counted by wrapping its ``_integrate``). Collocation's iterates are IPOPT
iterations on the discretized stroke, which integrate nothing: its
``|x_max - x_s|`` is simulated afterwards at each iterate (not counted), and
its order is also given against its own limit (the discrete root).

Writes ``convergence.json``, ``convergence_iterations.png`` and
``convergence_nsim.png`` into ``--out``.
"""
from __future__ import annotations

import contextlib
import math
import sys
import time

import numpy as np

import _common as C
import linear_engine as le
from linear_engine.solvers import scipy_baseline

#: The asymptotic range of the order fit (errors in lam, dimensionless; in x_max, m, scaled below).
FIT_LO, FIT_HI = 1e-11, 1e-2
#: Errors below this multiple of the final error are at the accuracy floor.
FLOOR_FACTOR = 10.0
#: Errors of exactly 0 are drawn at this value on the log axes.
PLOT_FLOOR = 1e-16

ITERATED = tuple(m for m in le.METHODS if m != "analytic")
NOTES = {
    "heuristic": "paper's Eqs. 6-8; fit on the running-best error (its steps cycle)",
    "newton": "safeguarded Newton, derivative from the sensitivity equations",
    "ipopt": "IPOPT feasibility problem on x_max(lam) (L-BFGS Hessian)",
    "shooting": "free-time single shooting on (lam, T), casadi rootfinder",
    "collocation": "Radau collocation + IPOPT; iterates are IPOPT iterations (no strokes)",
    "scipy": "solve_ivp DOP853 + event, brentq on [lam_min, lam_max] (lam0 unused)",
    "analytic": "closed form: one evaluation, no iteration (c_e = 0 only)",
}


# -- order of convergence -------------------------------------------------------
def running_best(e):
    return np.minimum.accumulate(np.asarray(e, dtype=float)).tolist()


def _window(e, lo, hi, floor_factor):
    """Lower and upper bound of the asymptotic range of one error sequence."""
    last = e[-1] if e and e[-1] is not None and math.isfinite(e[-1]) else 0.0
    return max(lo, floor_factor * last), hi


def fit_order(seqs, lo=FIT_LO, hi=FIT_HI, floor_factor=FLOOR_FACTOR) -> dict:
    """Least-squares slope of log e_{j+1} vs log e_j over the pairs inside the range, pooled."""
    xs, ys = [], []
    for e in seqs:
        if not e:
            continue
        low, high = _window(e, lo, hi, floor_factor)
        for a, b in zip(e[:-1], e[1:]):
            if a is None or b is None:
                continue
            if low <= a <= high and low <= b <= high:
                xs.append(math.log10(a))
                ys.append(math.log10(b))
    if len(xs) < 2 or np.ptp(xs) == 0.0:
        return {"order": None, "n_pairs": len(xs), "log10_C": None}
    slope, icpt = np.polyfit(xs, ys, 1)
    return {"order": float(slope), "n_pairs": len(xs), "log10_C": float(icpt)}


def growth_order(seqs, lo=FIT_LO, hi=FIT_HI, floor_factor=FLOOR_FACTOR) -> dict:
    """R-order: exp(slope of ln(-ln e_j) against j), the growth factor of the correct digits
    per iterate, over the in-range errors; pooled with one intercept per sequence."""
    dx, dy, n_pts, n_seq = [], [], 0, 0
    for e in seqs:
        if not e:
            continue
        low, high = _window(e, lo, hi, floor_factor)
        pts = [(j, math.log(-math.log(v))) for j, v in enumerate(e)
               if v is not None and low <= v <= high]
        if len(pts) < 2:
            continue
        j, y = np.array(pts).T
        dx += list(j - j.mean())
        dy += list(y - y.mean())
        n_pts += len(pts)
        n_seq += 1
    dx, dy = np.array(dx), np.array(dy)
    if n_pts - n_seq < 2 or not np.any(dx):
        return {"order": None, "n_points": n_pts}
    return {"order": float(math.exp(dx @ dy / (dx @ dx))), "n_points": n_pts}


def distinct(seqs):
    """The sequences without repeats (scipy ignores lam0: both starts give the same run)."""
    out, seen = [], set()
    for e in seqs:
        key = tuple(e)
        if key not in seen:
            seen.add(key)
            out.append(e)
    return out


# -- one run -----------------------------------------------------------------------
@contextlib.contextmanager
def count_scipy_strokes():
    """Record the solve_ivp calls of each x_max the scipy method evaluates, in order."""
    calls: list[int] = []
    orig = scipy_baseline._integrate

    def wrapped(p, lam, rtol, atol):
        out = orig(p, lam, rtol, atol)
        calls.append(out[2])
        return out

    scipy_baseline._integrate = wrapped
    try:
        yield calls
    finally:
        scipy_baseline._integrate = orig


def n_sim_at(method, p, r, scipy_calls):
    """Strokes integrated up to and including each iterate (None for collocation)."""
    if method == "collocation":
        return None
    if method == "scipy":
        return np.cumsum(scipy_calls[:len(r.history)]).tolist()
    # A flat-branch iterate (x_max = x0) integrates nothing.
    cost = [0 if h.x_max == p.x0 else 1 for h in r.history]
    start = 1 if method == "shooting" else 0       # the stroke that guesses T
    return (start + np.cumsum(cost)).tolist()


def run_one(case, p, ref, method, lam0):
    lam_star = ref["lam_star"]
    with count_scipy_strokes() as calls:
        r = le.solve(p, method, lam0=lam0, tol=C.TOL)
    lam_err = [abs(h.lam - lam_star) for h in r.history]
    if method == "collocation":
        # Its iterates are not strokes (the last x_max is the collocated x(T) = x_s by
        # construction): simulate each after the first (which was) now, not counted.
        xs = [h.x_max if j == 0 else le.simulate(p, h.lam).x_max
              for j, h in enumerate(r.history)]
        x_source = "simulated afterwards at each IPOPT iterate (not counted in n_sim)"
    else:
        xs = [h.x_max for h in r.history]
        x_source = ("x(T) of the shooting iterate (T an unknown)" if method == "shooting"
                    else "the method's own x_max")
    x_err = [abs(x - p.x_s) for x in xs]
    fit_e = running_best(lam_err) if method == "heuristic" else lam_err
    fit_x = running_best(x_err) if method == "heuristic" else x_err
    rec = {"case": case, "method": method, "lam0": lam0, "converged": r.converged,
           "iterations": r.iterations, "n_sim": r.n_sim, "time_s": r.time_s,
           "lam": r.lam, "final_lam_error": abs(r.lam - lam_star),
           "final_x_error": abs(r.x_max - p.x_s), "message": r.message,
           "lam_iterates": [h.lam for h in r.history], "lam_error": lam_err,
           "x_error": x_err, "x_error_source": x_source,
           "n_sim_at": n_sim_at(method, p, r, calls),
           "fit_on": "running best" if method == "heuristic" else "errors",
           "order": fit_order([fit_e]), "order_R": growth_order([fit_e]),
           # |x_max - x_s| ~ |dx_max/dlam| |lam - lam*|: the same range, in m, scaled by x_s.
           "order_x": fit_order([[v / p.x_s for v in fit_x]])}
    if method == "collocation":
        own = [abs(h.lam - r.lam) for h in r.history][:-1]
        rec["lam_error_vs_own_limit"] = own
        rec["order_vs_own_limit"] = fit_order([own], floor_factor=0.0)
    return rec


def analytic_row(case, p, ref):
    if p.c_e > 0:
        return {"case": case, "method": "analytic", "lam0": None, "converged": False,
                "skipped": "the closed form needs c_e = 0"}
    r = le.solve(p, "analytic")
    return {"case": case, "method": "analytic", "lam0": None, "converged": r.converged,
            "iterations": r.iterations, "n_sim": r.n_sim, "time_s": r.time_s, "lam": r.lam,
            "final_lam_error": abs(r.lam - ref["lam_star"]),
            "final_x_error": abs(r.x_max - p.x_s), "skipped": None,
            "note": "one closed-form evaluation (n_sim: solve's re-check by simulate)"}


# -- figure -----------------------------------------------------------------------------
def figure(runs, cases, refs, path, axis):
    plt = C.pyplot()
    names = list(cases)
    fig, axes = plt.subplots(2, len(names), figsize=(3.6 * len(names), 6.2), squeeze=False,
                             sharey="row", layout="constrained")
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colors = {m: cycle[i % len(cycle)] for i, m in enumerate(ITERATED)}
    # newton and ipopt take the same steps here: draw newton wide and light under the others.
    marks = ("o", "s", "x", "^", "D", "v", "P", "*", "<", ">", "h")
    marker = {m: marks[i % len(marks)] for i, m in enumerate(ITERATED)}
    width = {"newton": 4.0}
    for col, case in enumerate(names):
        for run in runs:
            if run["case"] != case or run["method"] == "analytic":
                continue
            if axis == "nsim":
                if run["n_sim_at"] is None:
                    continue
                xv = run["n_sim_at"]
            else:
                xv = list(range(len(run["lam_error"])))
            style = "-" if run["lam0"] == 1.0 else "--"
            label = run["method"] if run["lam0"] == 1.0 else None
            for row, key in enumerate(("lam_error", "x_error")):
                yv = [max(v, PLOT_FLOOR) for v in run[key]]
                m = run["method"]
                axes[row, col].semilogy(xv, yv, style, marker=marker[m], color=colors[m],
                                        label=label, lw=width.get(m, 1.2), ms=3.5,
                                        alpha=0.45 if m in width else 1.0,
                                        zorder=1 if m in width else 2)
        src = refs[case]["source"]
        axes[0, col].set_title(f"{case}\nlam* = {refs[case]['lam_star']:.10f} ({src.split(' (')[0]})",
                               fontsize=9)
        xlabel = ("strokes simulated (n_sim)" if axis == "nsim"
                  else "iterate j (collocation: IPOPT iteration)")
        axes[1, col].set_xlabel(xlabel)
        for row in range(2):
            axes[row, col].grid(True, which="major", alpha=0.3)
            axes[row, col].axhline(C.TOL if row else 1e-10, color="0.6", lw=0.8, ls=":")
    axes[0, 0].set_ylabel(r"$|\lambda_j - \lambda^*|$ (–)")
    axes[1, 0].set_ylabel(r"$|x_{max}(\lambda_j) - x_s|$ (m)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    what = "strokes simulated" if axis == "nsim" else "iterate"
    extra = "; collocation omitted (it simulates no strokes)" if axis == "nsim" else ""
    fig.suptitle(f"Convergence per {what}: solid lam0 = 1, dashed lam0 = 2; dotted: "
                 f"1e-10 in lam, tol = {C.TOL:g} m in x_max{extra}", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# -- main -----------------------------------------------------------------------------------
def seq(e, n=12):
    return " ".join("0" if v == 0 else f"{v:.0e}" for v in e[:n]) + (" ..." if len(e) > n else "")


def _q(f, key="n_pairs"):
    return f"{f['order']:.2f} ({f[key]})" if f["order"] is not None else f"- ({f[key]})"


def fits(method, runs):
    """The sequences the fits use: the running best for the heuristic, repeats dropped."""
    return distinct([running_best(r["lam_error"]) if method == "heuristic" else r["lam_error"]
                     for r in runs])


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    t_start = time.perf_counter()
    cases = C.cases(args.quick)
    methods = ("heuristic", "newton", "scipy") if args.quick else ITERATED
    starts = C.STARTS
    refs = {name: C.reference_root(p) for name, p in cases.items()}
    runs, pooled = [], {}
    print(f"Convergence to |x_max - x_s| <= tol = {C.TOL:g} m from lam0 = 1 and 2.")
    print(f"  q: least-squares slope of log e_(j+1) vs log e_j, e = |lam_j - lam*| in "
          f"[max({FIT_LO:g}, {FLOOR_FACTOR:g} e_final), {FIT_HI:g}] (n: pairs);")
    print("  q_R: exp(slope of ln(-ln e_j) vs j), the growth of correct digits per iterate "
          "(n: points); heuristic: both on its running-best error.")
    for case, p in cases.items():
        ref = refs[case]
        unc = f", |scipy - newton| = {ref['uncertainty']:.1e}" if ref["source"] != "closed form" else ""
        print(f"\n{case}: {C.case_note(case)}; lam* = {ref['lam_star']:.13f} ({ref['source']}{unc})")
        print(f"  {'method':<12}{'lam0':>5}{'iter':>5}{'n_sim':>6}{'|lam-lam*|':>11}"
              f"{'|x_max-x_s|':>12}{'q (n)':>11}{'q_R (n)':>11}  |lam_j - lam*| per iterate")
        for method in methods:
            case_runs = []
            for lam0 in starts:
                rec = run_one(case, p, ref, method, lam0)
                case_runs.append(rec)
                flag = "" if rec["converged"] else " NOT CONVERGED"
                print(f"  {method:<12}{lam0:>5g}{rec['iterations']:>5}{rec['n_sim']:>6}"
                      f"{rec['final_lam_error']:>11.1e}{rec['final_x_error']:>12.1e}"
                      f"{_q(rec['order']):>11}{_q(rec['order_R'], 'n_points'):>11}"
                      f"  {seq(rec['lam_error'])}{flag}")
            runs += case_runs
            seqs = fits(method, case_runs)
            pooled[(case, method)] = {"order": fit_order(seqs), "order_R": growth_order(seqs),
                                      "fit_on": "running best" if method == "heuristic" else "errors"}
            if method == "collocation":
                pooled[(case, method)]["order_vs_own_limit"] = fit_order(
                    [r["lam_error_vs_own_limit"] for r in case_runs], floor_factor=0.0)
        a = analytic_row(case, p, ref)
        runs.append(a)
        if a["skipped"]:
            print(f"  {'analytic':<12}{'-':>5}  n/a: {a['skipped']}")
        else:
            print(f"  {'analytic':<12}{'-':>5}{a['iterations']:>5}{a['n_sim']:>6}"
                  f"{a['final_lam_error']:>11.1e}{a['final_x_error']:>12.1e}{'-':>11}{'-':>11}"
                  f"  one closed-form evaluation (n_sim: the re-check)")

    overall = {}
    for method in methods:
        mr = [r for r in runs if r["method"] == method]
        seqs = fits(method, mr)
        overall[method] = {"order": fit_order(seqs), "order_R": growth_order(seqs),
                           "n_sim": [r["n_sim"] for r in mr],
                           "iterations": [r["iterations"] for r in mr]}
        if method == "collocation":
            overall[method]["order_vs_own_limit"] = fit_order(
                [r["lam_error_vs_own_limit"] for r in mr], floor_factor=0.0)

    names = list(cases)
    for key, title, nkey in (("order", "q: LS slope of log e_(j+1) vs log e_j (n = pairs)", "n_pairs"),
                             ("order_R", "q_R: growth of correct digits per iterate (n = points)",
                              "n_points")):
        print(f"\nEmpirical order, both starts pooled per case -- {title}:")
        print(f"  {'method':<12}" + "".join(f"{n:>16}" for n in names) + f"{'all cases':>16}"
              + (f"{'n_sim':>9}" if key == "order" else ""))
        for method in methods:
            cells = [_q(pooled[(case, method)][key], nkey) for case in names]
            o = overall[method]
            extra = f"{min(o['n_sim'])}-{max(o['n_sim'])}" if key == "order" else ""
            print(f"  {method:<12}" + "".join(f"{c:>16}" for c in cells)
                  + f"{_q(o[key], nkey):>16}" + (f"{extra:>9}" if key == "order" else ""))
    if "collocation" in methods:
        o = overall["collocation"]["order_vs_own_limit"]
        print(f"  collocation against its own limit (the discrete root), all cases: q = {_q(o)}")
    print("  Each iterate of heuristic/newton/ipopt/shooting/scipy is one stroke: per iterate = "
          "per simulation.\n  docs/numerics.md expects about 2 for newton and shooting and about 1.34 "
          "(per evaluation) for the heuristic.")
    if "heuristic" in methods:
        print("  The heuristic's q on its running best falls below 1: the Eq. 8 step after each "
              "secant step\n  jumps back across the root and leaves the best error unchanged "
              "(pairs e, e); q_R measures its order per evaluation.")

    out = args.out
    figs = {"iterations": str(figure(runs, cases, refs, out / "convergence_iterations.png", "iter")),
            "nsim": str(figure(runs, cases, refs, out / "convergence_nsim.png", "nsim"))}
    all_conv = all(r["converged"] for r in runs if not r.get("skipped"))
    doc = {"benchmark": "convergence", "quick": args.quick, "tol": C.TOL,
           "fit": {"lo": FIT_LO, "hi": FIT_HI, "floor_factor": FLOOR_FACTOR,
                   "order": "LS slope of log10 e_(j+1) vs log10 e_j over pairs with both errors "
                            "in [max(lo, floor_factor * e_final), hi]",
                   "order_R": "exp(slope of ln(-ln e_j) vs j) over the same range, one intercept "
                              "per run",
                   "heuristic": "fitted on the running-best error"},
           "machine": C.machine(), "methods": list(le.METHODS), "iterated": list(methods),
           "notes": NOTES, "starts": list(starts),
           "cases": {n: {"params": p.to_dict(), "note": C.case_note(n), **refs[n]}
                     for n, p in cases.items()},
           "runs": runs,
           "orders": {case: {m: pooled[(case, m)] for m in methods} for case in names},
           "orders_all_cases": overall, "figures": figs, "all_converged": all_conv,
           "elapsed_s": time.perf_counter() - t_start}
    path = C.write_json(out, "convergence.json", doc)
    print(f"\nwrote {path}, {figs['iterations']}, {figs['nsim']} ({doc['elapsed_s']:.1f} s)")
    if not all_conv:
        print("some runs did not converge (see above)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
