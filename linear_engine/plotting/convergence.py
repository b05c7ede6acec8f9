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
    fig = new_figure(DOUBLE_IN, 2.9)
    ax_x, ax_l = fig.subplots(1, 2, sharex=True)
    floor_x = 4 * np.finfo(float).eps * p.x_s
    floor_l = 4 * np.finfo(float).eps * (abs(lam_ref) if math.isfinite(lam_ref) else 1.0)
    clipped = {"x": False, "l": False}
    for i, r in enumerate(results):
        lam = np.array([h.lam for h in r.history], dtype=float)
        xm = np.array([h.x_max for h in r.history], dtype=float)
        if lam.size == 0:
            lam, xm = np.array([r.lam]), np.array([r.x_max])
        elif lam[-1] == r.lam and math.isfinite(r.x_max):
            xm[-1] = r.x_max       # solve's re-check with simulate, not the method's own view
        k = np.arange(lam.size)
        style = dict(color=COLORS[i % 7], marker=MARKERS[i % 7], ls=DASHES[i % 7],
                     label=r.method + ("" if r.converged else " (not converged)"))
        ex, el = np.abs(xm - p.x_s), np.abs(lam - lam_ref)
        clipped["x"] |= bool(np.any(ex <= floor_x))
        ax_x.semilogy(k, np.maximum(ex, floor_x), **style)
        if math.isfinite(lam_ref):
            clipped["l"] |= bool(np.any(el <= floor_l))
            ax_l.semilogy(k, np.maximum(el, floor_l), **style)
    ax_x.axhline(comparison.tol, color="0.3", lw=0.8, ls=(0, (4, 2)))
    # At the left, above the line: the methods are still far from tol there.
    ax_x.annotate(f"tol = {comparison.tol:g} m", (0.0, comparison.tol),
                  xycoords=("axes fraction", "data"), ha="left", va="bottom", fontsize=7,
                  color="0.3", xytext=(2, 1), textcoords="offset points")
    for ax, floor, key in ((ax_x, floor_x, "x"), (ax_l, floor_l, "l")):
        if clipped[key]:
            ax.axhline(floor, color="0.6", lw=0.6)
            ax.annotate("round-off (0 drawn here)", (0.0, floor),
                        xycoords=("axes fraction", "data"), ha="left", va="bottom",
                        fontsize=7, color="0.45", xytext=(2, 1), textcoords="offset points")
        ax.set_xlabel("iteration")
        ax.xaxis.get_major_locator().set_params(integer=True)
    ax_x.set_ylabel(r"$|x_{max} - x_s|$ (m)")
    ax_l.set_ylabel(r"$|\lambda - \lambda_{ref}|$ (–)")
    panel_label(ax_x, "(a) turning-point error")
    panel_label(ax_l, f"(b) bore-scale error; ref = {ref_label}")
    # Below the panels, so that no line is hidden behind it.
    handles, labels = ax_x.get_legend_handles_labels()
    one_row = sum(len(lab) + 6 for lab in labels) <= 110       # characters that fit in 7 in
    fig.legend(handles, labels, loc="outside lower center",
               ncols=len(labels) if one_row else math.ceil(len(labels) / 2))
    fig.suptitle(rf"every method from $\lambda_0$ = {comparison.lam0:g}, "
                 rf"$x_s$ = {p.x_s * 1e3:g} mm", fontsize=8)
    return save(fig, path, fmt)
