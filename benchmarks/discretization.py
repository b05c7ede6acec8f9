"""Collocation's error in lam against mesh size and degree, and its observed order.

    python benchmarks/discretization.py [--quick] [--out DIR]

``le.solve(p, "collocation", n_mesh=N, degree=d, scheme=s,
estimate_error=False, mesh="uniform")`` (one uniform mesh: the orders are
uniform-mesh facts; the default mesh is graded) for ``N`` in 5, 10, 15, 20, 30, 40, 60, 80 and ``d``
in 2, 3, 4,
Radau IIA (the default scheme; expected order ``2d - 1``) and
Gauss-Legendre (expected ``2d``), against the closed-form ``lam*``. The
cases are off the symmetry of the presets, where a time-symmetric scheme is
exact at any mesh (docs/numerics.md): the non-symmetric case of the
convergence benchmark (paper-eq3 with x0=-0.015, x_s=0.02, p_r_at=0.005,
q_in=12.0) and paper-eq3 with ``x0 = 0``.

Observed order: the least-squares slope of ``-log e`` against ``log N`` over
``N >= 15`` and ``e >= 5e-12``. Below ``N = 15`` the error is not yet
asymptotic (Radau ``d = 4`` changes sign between ``N = 8`` and ``10``, so
its ``N = 10`` error is accidentally small); below 5e-12 it is the floor of
the NLP solve (scaled tolerance 1e-12; the error in ``lam`` settles at
+-2e-13 to 8e-13, changing sign). Local orders
``log(e_a / e_b) / log(b / a)`` between consecutive meshes are reported
too; the signed errors are in the JSON.

Quick mode: the non-symmetric case, Radau, ``d`` in 2, 3 and ``N`` in 5, 10, 20
(fit over ``N >= 10``).
Writes ``discretization.json`` and ``discretization.png`` into ``--out``.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

import _common as C
import linear_engine as le

FLOOR = 5e-12
N_MIN_FIT = 15


def cases(quick: bool) -> dict:
    eq3 = le.EngineParams.from_preset("paper-eq3")
    out = {"non-symmetric": C.cases(False)["non-symmetric"]}
    if not quick:
        out["paper-eq3, x0 = 0"] = eq3.replace(x0=0.0)
    return out


def expected_order(scheme: str, degree: int) -> int:
    return 2 * degree - 1 if scheme == "radau" else 2 * degree


def observed_order(ns, errs, n_min=N_MIN_FIT) -> dict:
    pts = [(n, e) for n, e in zip(ns, errs) if n >= n_min and e is not None and e >= FLOOR]
    local = [math.log(a / b) / math.log(m / n) if a and b and a >= FLOOR and b >= FLOOR else None
             for n, m, a, b in zip(ns[:-1], ns[1:], errs[:-1], errs[1:])]
    if len(pts) < 2:
        return {"order": None, "n_points": len(pts), "local": local}
    n, e = np.array(pts).T
    slope = np.polyfit(np.log(n), np.log(e), 1)[0]
    return {"order": float(-slope), "n_points": len(pts), "local": local}


def figure(doc, path):
    plt = C.pyplot()
    names = list(doc["cases"])
    fig, axes = plt.subplots(1, len(names), figsize=(max(7.0, 5.2 * len(names)), 4.4), squeeze=False,
                             sharey=True, layout="constrained")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for col, case in enumerate(names):
        ax = axes[0, col]
        for i, s in enumerate(doc["series"][case]):
            ns = np.array(s["n_mesh"], dtype=float)
            e = np.array([max(v, 1e-16) for v in s["lam_error"]])
            style = "-" if s["scheme"] == "radau" else "--"
            c = colors[(s["degree"] - 2) % len(colors)]
            q = s["observed"]["order"]
            ax.loglog(ns, e, style, marker="o" if s["scheme"] == "radau" else "s", color=c, ms=4,
                      label=f"{s['scheme']} d={s['degree']}: {q:.2f} (expected {s['expected']})"
                      if q is not None else f"{s['scheme']} d={s['degree']}")
        ax.axhline(FLOOR, color="0.6", ls=":", lw=0.8)
        ax.set_xticks(doc["n_mesh"], [str(n) for n in doc["n_mesh"]])
        ax.xaxis.set_minor_locator(plt.NullLocator())
        ax.set_xlabel("mesh intervals n_mesh")
        ax.set_title(f"{case}: lam* = {doc['cases'][case]['lam_star']:.10f}", fontsize=9)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7, title="scheme, degree: observed order", title_fontsize=7)
    axes[0, 0].set_ylabel(r"$|\lambda_{colloc} - \lambda^*|$ (–)")
    fig.suptitle("Collocation discretization error in lam (dotted: the floor below which the "
                 "fit skips points)", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    t_start = time.perf_counter()
    meshes = (5, 10, 20) if args.quick else (5, 10, 15, 20, 30, 40, 60, 80)
    degrees = (2, 3) if args.quick else (2, 3, 4)
    schemes = ("radau",) if args.quick else ("radau", "legendre")
    n_min = 10 if args.quick else N_MIN_FIT     # quick: too few meshes for n >= 15
    doc = {"benchmark": "discretization", "quick": args.quick, "machine": C.machine(),
           "n_mesh": list(meshes), "degrees": list(degrees), "schemes": list(schemes),
           "fit": {"floor": FLOOR, "n_mesh_min": n_min,
                   "rule": "LS slope of -log e vs log n_mesh over n_mesh >= n_mesh_min, e >= floor"},
           "cases": {}, "series": {}}
    print("Collocation: |lam - lam*| against n_mesh (estimate_error=False, lam0 = 1); observed "
          f"order = LS slope over n_mesh >= {n_min}, errors >= {FLOOR:g}")
    all_ok = True
    for case, p in cases(args.quick).items():
        lam_star = float(le.reference.lam_star(p))
        doc["cases"][case] = {"params": p.to_dict(), "lam_star": lam_star,
                              "source": "closed form"}
        doc["series"][case] = []
        print(f"\n{case}: lam* = {lam_star:.13f} (closed form)")
        print(f"  {'scheme':<9}{'d':>2}" + "".join(f"{'n=' + str(n):>9}" for n in meshes)
              + f"{'order':>7}{'expect':>7}  local orders between consecutive meshes")
        for scheme in schemes:
            for d in degrees:
                errs, signed, statuses, times = [], [], [], []
                for n in meshes:
                    t0 = time.perf_counter()
                    r = le.solve(p, "collocation", lam0=1.0, tol=1.0, n_mesh=n, degree=d,
                                 scheme=scheme, estimate_error=False, mesh="uniform")
                    times.append(time.perf_counter() - t0)
                    status = r.info.get("ipopt_status", "unknown")
                    ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
                    all_ok &= ok
                    statuses.append(status)
                    signed.append(r.lam - lam_star if ok else math.nan)
                    errs.append(abs(r.lam - lam_star) if ok else None)
                obs = observed_order(meshes, errs, n_min)
                exp = expected_order(scheme, d)
                doc["series"][case].append({"scheme": scheme, "degree": d, "n_mesh": list(meshes),
                                            "lam_error": errs, "lam_minus_lam_star": signed,
                                            "ipopt_status": statuses, "time_s": times,
                                            "observed": obs, "expected": exp})
                loc = " ".join("-" if v is None else f"{v:.1f}" for v in obs["local"])
                q = f"{obs['order']:.2f}" if obs["order"] is not None else "-"
                print(f"  {scheme:<9}{d:>2}" + "".join(f"{C.fmt_e(e):>9}" for e in errs)
                      + f"{q:>7}{exp:>7}  {loc}")
    fig = figure(doc, args.out / "discretization.png")
    doc["figure"] = str(fig)
    doc["all_solved"] = all_ok
    doc["elapsed_s"] = time.perf_counter() - t_start
    path = C.write_json(args.out, "discretization.json", doc)
    print(f"\nwrote {path}, {fig} ({doc['elapsed_s']:.1f} s)")
    if not all_ok:
        print("some collocation NLPs were not solved (error shown as -)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
