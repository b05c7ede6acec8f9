"""How every design method of a :class:`~linear_engine.cycle_comparison.CycleComparison`
converges."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .style import COLORS, DASHES, DOUBLE_IN, MARKERS, new_figure, panel_label, save, styled


@styled
def cycle_convergence_figure(comparison, path, fmt: str | None = None) -> Path:
    """The residual and the error in ``lam`` against iteration, one line per method (log).

    Parameters
    ----------
    comparison : CycleComparison
        From :func:`linear_engine.cycle_comparison.compare_cycle`.
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.

    Notes
    -----
    Panel (a): ``max(|x_R - x_r|, |x_L' - x_L|)`` of each iterate in the
    method's history, the last point replaced by ``solve_cycle``'s re-check.
    Panel (b): ``|lam / lam_ref - 1|`` with the closed-form reference where it
    exists, else the ``lam`` of the converged method with the smallest
    residual. Values at or below round-off are drawn on the round-off line.
    """
    c = comparison
    results = c.results
    lam_ref, ref_label = c.lam_ref, r"$\lambda^*$ (closed form)"
    if not math.isfinite(lam_ref):
        done = [r for r in results if r.converged]
        if done:
            best = min(done, key=lambda r: max(abs(v) for v in r.residual))
            lam_ref, ref_label = best.lam, rf"$\lambda$ of {best.method}"
    fig = new_figure(DOUBLE_IN, 2.9)
    ax_x, ax_l = fig.subplots(1, 2, sharex=True)
    floor_x = 4 * np.finfo(float).eps * abs(c.x_r - c.x_l)
    floor_l = 4 * np.finfo(float).eps
    clipped = {"x": False, "l": False}
    for i, r in enumerate(results):
        hist = list(r.history)
        lam = np.array([h.lam for h in hist] or [r.lam], dtype=float)
        res = np.array([max(abs(h.x_r - c.x_r), abs(h.x_l_next - h.x_l)) for h in hist]
                       or [math.nan], dtype=float)
        final = max(abs(v) for v in r.residual)
        if lam[-1] == r.lam and math.isfinite(final):
            res[-1] = final                 # the re-check, not the method's own view
        else:                               # the answer was not an iterate: add it
            lam, res = np.append(lam, r.lam), np.append(res, final)
        k = np.arange(lam.size)
        style = dict(color=COLORS[i % 7], marker=MARKERS[i % 7], ls=DASHES[i % 7],
                     label=r.method + ("" if r.converged else " (not converged)"))
        el = np.abs(lam / lam_ref - 1.0) if math.isfinite(lam_ref) else np.full(lam.size, np.nan)
        clipped["x"] |= bool(np.any(res <= floor_x))
        ax_x.semilogy(k, np.maximum(res, floor_x), **style)
        if math.isfinite(lam_ref):
            clipped["l"] |= bool(np.any(el <= floor_l))
            ax_l.semilogy(k, np.maximum(el, floor_l), **style)
    ax_x.axhline(c.tol, color="0.3", lw=0.8, ls=(0, (4, 2)))
    ax_x.annotate(f"tol = {c.tol:g} m", (1.0, c.tol), xycoords=("axes fraction", "data"),
                  ha="right", va="bottom", fontsize=7, color="0.3", xytext=(-2, 1),
                  textcoords="offset points")
    for ax, floor, key in ((ax_x, floor_x, "x"), (ax_l, floor_l, "l")):
        if clipped[key]:
            ax.axhline(floor, color="0.6", lw=0.6)
            ax.annotate("round-off (0 drawn here)", (1.0, floor),
                        xycoords=("axes fraction", "data"), ha="right", va="bottom",
                        fontsize=7, color="0.45", xytext=(-2, 1), textcoords="offset points")
        ax.set_xlabel("iteration")
        ax.xaxis.get_major_locator().set_params(integer=True)
    ax_x.set_ylabel(r"$\max(|x_R - x_r|, |x_L' - x_L|)$ (m)")
    ax_l.set_ylabel(r"$|\lambda / \lambda_{ref} - 1|$ (–)")
    panel_label(ax_x, "(a) turning-point residual")
    panel_label(ax_l, f"(b) bore-scale error; ref = {ref_label}")
    handles, labels = ax_x.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    fig.suptitle(rf"periodic cycle: every design method, $\lambda$ and {c.free} free, "
                 rf"$x_L$ = {c.x_l * 1e3:g} mm, $x_R$ = {c.x_r * 1e3:g} mm", fontsize=8)
    return save(fig, path, fmt)
