"""Figures of the solver study: performance and data profiles, work-precision
diagrams, and the finite-difference error against the step (3.5 in wide, 8 pt).

Every function writes one file (see :mod:`linear_engine.plotting` for paths
and formats) and returns its path.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .plotting import _new_figure, _plain_log_ticks, _save, _styled
from .study import NOT_STROKE_BASED, StudyResult, data_profile, performance_profile

__all__ = ["profile_figures", "performance_figure", "data_profile_figure",
           "work_precision_figure", "fd_error_figure", "style_of"]

COLUMN_IN = 3.5
# Ten methods: colour, marker and dash each, so that lines stay apart in grey too.
_STYLES = {
    "heuristic": ("#000000", "o", "-"),
    "newton": ("#0072B2", "s", "-"),
    "newton-fd": ("#56B4E9", "s", "--"),
    "secant": ("#009E73", "^", "-"),
    "illinois": ("#E69F00", "v", "--"),
    "halley": ("#D55E00", "D", "-"),
    "ipopt": ("#CC79A7", "x", "-."),
    "shooting": ("#999999", "+", ":"),
    "collocation": ("#882255", "*", ":"),
    "scipy": ("#117733", "p", "-."),
    "analytic": ("#444444", ".", ":"),
}


def style_of(method: str) -> dict:
    """Line keywords of ``method`` (colour, marker, dash)."""
    c, m, d = _STYLES.get(method, ("#333333", "o", "-"))
    return {"color": c, "marker": m, "linestyle": d}


def _legend(ax, *handles, **kw):
    """The legend below the axes, clear of the lines (ten methods)."""
    kw.setdefault("fontsize", 6.5)
    ax.legend(*handles, ncol=4, handlelength=2.0, columnspacing=0.8, labelspacing=0.25,
              loc="upper center", bbox_to_anchor=(0.5, -0.2), **kw)


@_styled
def performance_figure(study: StudyResult, key: str, path, fmt: str | None = None) -> Path:
    """Dolan-More profile on ``key`` (``"time_s"`` or ``"n_sim"``)."""
    metric = study.metric(key)
    taus, rho = performance_profile(metric)
    fig = _new_figure(COLUMN_IN, 3.4)
    ax = fig.add_subplot()
    for m, r in rho.items():
        st = style_of(m)
        ax.step(taus, r, where="post", label=m, color=st["color"], linestyle=st["linestyle"])
    ax.set_xscale("log", base=2)
    ax.set_xlim(1, taus[-1])
    ax.set_ylim(0, 1.02)
    what = "wall time" if key == "time_s" else "strokes simulated"
    ax.set_xlabel(f"tau: within a factor tau of the best ({what})")
    ax.set_ylabel("fraction of problems")
    ax.set_title(f"performance profile, {what}, tol = {study.tol:g} m "
                 f"({len(study.cases)} cases)", loc="left")
    _legend(ax)
    return _save(fig, path, fmt)


@_styled
def data_profile_figure(study: StudyResult, path, fmt: str | None = None) -> Path:
    """Fraction of problems solved within a budget of strokes (stroke-based methods)."""
    metric = study.metric("n_sim")
    finite = np.concatenate([v[np.isfinite(v)] for v in metric.values()] + [np.array([1.0])])
    budgets = np.arange(0, int(finite.max()) + 2)
    b, frac = data_profile(metric, budgets)
    fig = _new_figure(COLUMN_IN, 3.4)
    ax = fig.add_subplot()
    for m, f in frac.items():
        st = style_of(m)
        ax.step(b, f, where="post", label=m, color=st["color"], linestyle=st["linestyle"])
    ax.set_xlim(0, b[-1])
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("budget: strokes simulated (re-check included)")
    ax.set_ylabel("fraction of problems solved")
    ax.set_title(f"data profile, tol = {study.tol:g} m ({len(study.cases)} cases)", loc="left")
    _legend(ax)
    return _save(fig, path, fmt)


def profile_figures(study: StudyResult, folder, fmt: str = "png") -> list:
    """The performance profiles (time, strokes) and the data profile into ``folder``."""
    folder = Path(folder)
    return [performance_figure(study, "time_s", folder / "profile_time", fmt),
            performance_figure(study, "n_sim", folder / "profile_strokes", fmt),
            data_profile_figure(study, folder / "data_profile", fmt)]


@_styled
def work_precision_figure(points: dict, family: str, path, fmt: str | None = None) -> Path:
    """Final ``|lam - lam*|`` against wall time (top) and strokes (bottom).

    ``points``: ``{method: [(tol, median error, median time s, median strokes), ...]}``
    with medians over the family's cases, one point per tolerance.
    """
    fig = _new_figure(COLUMN_IN, 5.0)
    top, bottom = fig.subplots(2, 1)
    for m, pts in points.items():
        pts = [q for q in pts if np.isfinite(q[1])]
        if not pts:
            continue
        tol, err, t, n = (np.array(v, dtype=float) for v in zip(*pts))
        err = np.maximum(err, 1e-16)
        st = style_of(m)
        top.plot(1e3 * t, err, label=m, markersize=3, linewidth=0.9, **st)
        if m not in NOT_STROKE_BASED:
            bottom.plot(n, err, label=m, markersize=3, linewidth=0.9, **st)
    for ax in (top, bottom):
        ax.set_yscale("log")
        ax.set_ylabel("final |lam - lam*| (-)")
    top.set_xscale("log")
    _plain_log_ticks(top.xaxis)
    top.set_xlabel("wall time per solve (ms)")
    bottom.set_xlabel("strokes simulated per solve")
    top.set_title(f"work-precision: {family} cases (medians)", loc="left")
    _legend(bottom, *top.get_legend_handles_labels(), fontsize=6)
    return _save(fig, path, fmt)


@_styled
def fd_error_figure(curves: dict, default_step: float, path, fmt: str | None = None) -> Path:
    """Relative error of the forward-difference ``dx_max/dlam`` against the AD one, over steps.

    ``curves``: ``{case name: (steps, relative errors)}``.
    """
    fig = _new_figure(COLUMN_IN, 2.8)
    ax = fig.add_subplot()
    names = list(curves)
    for i, name in enumerate(names):
        h, e = curves[name]
        st = style_of(("newton", "halley", "secant", "ipopt")[i % 4])
        ax.loglog(h, np.maximum(e, 1e-17), label=name, markersize=3, linewidth=0.9, **st)
    ax.axvline(default_step, color="0.4", linewidth=0.7, linestyle=":")
    ax.text(default_step * 1.3, 0.5, "sqrt(eps)", transform=ax.get_xaxis_transform(), fontsize=6,
            color="0.3")
    ax.set_xlabel("relative step h / max(1, lam) (-)")
    ax.set_ylabel("|FD - AD| / |AD| of dx_max/dlam (-)")
    ax.set_title("forward difference vs sensitivity derivative", loc="left")
    ax.legend(loc="upper center", fontsize=6)
    return _save(fig, path, fmt)


def family_points(records: Sequence, methods: Sequence[str]) -> dict:
    """Work-precision points from records over several tols: medians per (method, tol)."""
    out = {}
    for m in methods:
        pts = []
        for tol in sorted({r.tol for r in records}, reverse=True):
            rs = [r for r in records if r.method == m and r.tol == tol and r.solved]
            if rs:
                pts.append((tol, float(np.median([r.lam_error for r in rs])),
                            float(np.median([r.time_s for r in rs])),
                            float(np.median([r.n_sim for r in rs]))))
        out[m] = pts
    return out
