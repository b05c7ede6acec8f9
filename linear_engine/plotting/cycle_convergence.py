"""How every design method of a :class:`~linear_engine.cycle_comparison.CycleComparison`
converges."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .convergence import error_panels
from .style import save, styled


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
    series = []
    for r in results:
        hist = list(r.history)
        lam = np.array([h.lam for h in hist] or [r.lam], dtype=float)
        res = np.array([max(abs(h.x_r - c.x_r), abs(h.x_l_next - h.x_l)) for h in hist]
                       or [math.nan], dtype=float)
        final = max(abs(v) for v in r.residual)
        if lam[-1] == r.lam and math.isfinite(final):
            res[-1] = final                 # the re-check, not the method's own view
        else:                               # the answer was not an iterate: add it
            lam, res = np.append(lam, r.lam), np.append(res, final)
        el = np.abs(lam / lam_ref - 1.0) if math.isfinite(lam_ref) else np.full(lam.size, np.nan)
        series.append((r.method, r.converged, res, el))
    fig = error_panels(series, c.tol, 4 * np.finfo(float).eps * abs(c.x_r - c.x_l),
                       4 * np.finfo(float).eps, r"$\max(|x_R - x_r|, |x_L' - x_L|)$ (m)",
                       r"$|\lambda / \lambda_{ref} - 1|$ (–)", "(a) turning-point residual",
                       f"(b) bore-scale error; ref = {ref_label}", tol_at_right=True)
    fig.suptitle(rf"periodic cycle: every design method, $\lambda$ and {c.free} free, "
                 rf"$x_L$ = {c.x_l * 1e3:g} mm, $x_R$ = {c.x_r * 1e3:g} mm", fontsize=8)
    return save(fig, path, fmt)
