"""How every method of a :class:`~linear_engine.comparison.Comparison` converges."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..comparison import Comparison
from ..params import EngineParams
from .style import COLORS, DASHES, DOUBLE_IN, MARKERS, new_figure, panel_label, save, styled


@styled
def convergence_figure(comparison: Comparison, p: EngineParams, path, fmt: str | None = None
                       ) -> Path:
    """|x_max - x_s| and |lam - lam_ref| against iteration, one line per method (log scale).

    Parameters
    ----------
    comparison : Comparison
        From :func:`linear_engine.comparison.compare`.
    p : EngineParams
        The parameters it was run on (for ``x_s``).
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.

    Notes
    -----
    Iterate 0 is each method's start; ``x_max`` is what each method's history
    holds (nan, so not drawn, where a method has none, e.g. collocation's
    inner iterates), except at the final iterate, where it is ``solve``'s
    re-check with :func:`~linear_engine.stroke.simulate`, so that a method
    that believes it hit ``x_s`` exactly is shown at its true error. Where
    the closed form does not apply (``c_e > 0``) the reference ``lam`` is
    that of the converged method with the smallest residual. Values at or
    below double round-off are drawn on the round-off line (a log axis
    cannot show 0).
    """
    results = comparison.results
    lam_ref, ref_label = comparison.lam_ref, r"$\lambda^*$ (closed form)"
    if not math.isfinite(lam_ref):
        done = [r for r in results if r.converged]
        if done:
            best = min(done, key=lambda r: abs(r.residual))
            lam_ref, ref_label = best.lam, rf"$\lambda$ of {best.method}"
    series = []
    for r in results:
        lam = np.array([h.lam for h in r.history], dtype=float)
        xm = np.array([h.x_max for h in r.history], dtype=float)
        if lam.size == 0:
            lam, xm = np.array([r.lam]), np.array([r.x_max])
        elif lam[-1] == r.lam and math.isfinite(r.x_max):
            xm[-1] = r.x_max       # solve's re-check with simulate, not the method's own view
        series.append((r.method, r.converged, np.abs(xm - p.x_s), np.abs(lam - lam_ref)))
    fig = error_panels(series, comparison.tol, 4 * np.finfo(float).eps * p.x_s,
                       4 * np.finfo(float).eps * (abs(lam_ref) if math.isfinite(lam_ref) else 1.0),
                       r"$|x_{max} - x_s|$ (m)", r"$|\lambda - \lambda_{ref}|$ (–)",
                       "(a) turning-point error", f"(b) bore-scale error; ref = {ref_label}",
                       tol_at_right=False)
    fig.suptitle(rf"every method from $\lambda_0$ = {comparison.lam0:g}, "
                 rf"$x_s$ = {p.x_s * 1e3:g} mm", fontsize=8)
    return save(fig, path, fmt)


def error_panels(series, tol: float, floor_x: float, floor_l: float, x_label: str,
                 l_label: str, x_title: str, l_title: str, tol_at_right: bool):
    """Two log panels against iteration: (a) a residual with the line ``tol``, (b) the error
    in ``lam``; one styled line per ``(method, converged, residuals, lam_errors)`` of
    ``series``. Values at or below a panel's floor (round-off) are drawn on it, marked.
    Returns the figure (two columns wide, the legend below the panels)."""
    fig = new_figure(DOUBLE_IN, 2.9)
    ax_x, ax_l = fig.subplots(1, 2, sharex=True)
    clipped = {"x": False, "l": False}
    for i, (method, converged, ex, el) in enumerate(series):
        k = np.arange(len(ex))
        j = i // 7                  # past seven methods: the colours again, other marks
        style = dict(color=COLORS[i % 7], marker=MARKERS[(i + j) % 7], ls=DASHES[(i + 2 * j) % 7],
                     label=method + ("" if converged else " (not converged)"))
        clipped["x"] |= bool(np.any(ex <= floor_x))
        ax_x.semilogy(k, np.maximum(ex, floor_x), **style)
        if np.any(np.isfinite(el)):
            clipped["l"] |= bool(np.any(el <= floor_l))
            ax_l.semilogy(k, np.maximum(el, floor_l), **style)
    # Where the methods are still far from tol: at the left for the stroke's
    # methods, at the right for the cycle's.
    side = dict(ha="right", xytext=(-2, 1)) if tol_at_right else dict(ha="left", xytext=(2, 1))
    ax_x.axhline(tol, color="0.3", lw=0.8, ls=(0, (4, 2)))
    ax_x.annotate(f"tol = {tol:g} m", (float(tol_at_right), tol),
                  xycoords=("axes fraction", "data"), va="bottom", fontsize=7, color="0.3",
                  textcoords="offset points", **side)
    for ax, floor, key in ((ax_x, floor_x, "x"), (ax_l, floor_l, "l")):
        if clipped[key]:
            ax.axhline(floor, color="0.6", lw=0.6)
            ax.annotate("round-off (0 drawn here)", (float(tol_at_right), floor),
                        xycoords=("axes fraction", "data"), va="bottom", fontsize=7,
                        color="0.45", textcoords="offset points", **side)
        ax.set_xlabel("iteration")
        ax.xaxis.get_major_locator().set_params(integer=True)
    ax_x.set_ylabel(x_label)
    ax_l.set_ylabel(l_label)
    panel_label(ax_x, x_title)
    panel_label(ax_l, l_title)
    # Below the panels, so that no line is hidden behind it.
    handles, labels = ax_x.get_legend_handles_labels()
    one_row = sum(len(lab) + 6 for lab in labels) <= 110       # characters that fit in 7 in
    fig.legend(handles, labels, loc="outside lower center",
               ncols=len(labels) if one_row else math.ceil(len(labels) / 2))
    return fig
