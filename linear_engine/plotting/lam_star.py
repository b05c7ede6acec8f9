"""``lam*(x_m)``: the three readings of Eq. 3 against the half-stroke, with the bound."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..comparison import PAPER_LAM
from .style import COLORS, COLUMN_IN, DASHES, new_figure, save, styled

_LABELS = {"eq3, x0 = -x_s": r"Eq. 3 as printed, $x_0 = -x_s$",
           "eq3, x0 = 0": r"Eq. 3 as printed, $x_0 = 0$",
           "bdc": r"$p_l$ at $x = +x_s$, $x_0 = -x_s$"}


@styled
def lam_star_figure(curves: dict, path, fmt: str | None = None) -> Path:
    """``lam*(x_m)``: the printed Eq. 3 (x0 = -x_s and x0 = 0) and the p_l_at = +x_s reading.

    Marks the bound ``sqrt(p_l/p_r)`` of the printed Eq. 3, the paper's
    1.461 and the two presets' ``x_m``; the top axis is the compression
    ratio ``(x_m + x_s) / (x_m - x_s)``.

    Parameters
    ----------
    curves : dict
        From :func:`linear_engine.reference.lam_star_curves`.
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.
    """
    fig = new_figure(COLUMN_IN, 3.0)
    ax = fig.subplots()
    xm_mm = curves["x_m"] * 1e3
    keys = list(curves["lam"])
    for i, key in enumerate(keys):
        ax.plot(xm_mm, curves["lam"][key], color=COLORS[i], ls=DASHES[i],
                label=_LABELS.get(key, key))
    bound = curves["lam_bound"]
    ax.axhline(bound, color="0.3", lw=0.8, ls=(0, (5, 2)))
    ax.annotate(rf"bound $\sqrt{{p_l/p_r}}$ = {bound:.4f}", (xm_mm[-1], bound),
                ha="right", va="top", fontsize=7, color="0.3", xytext=(0, -2),
                textcoords="offset points")
    ax.axhline(PAPER_LAM, color=COLORS[4], lw=0.8, ls=":")
    ax.annotate(f"paper: {PAPER_LAM}", (xm_mm[-1], PAPER_LAM), ha="right", va="bottom",
                fontsize=7, color="0.2", xytext=(0, 1), textcoords="offset points")
    for (key, (x_m, lam)), mk in zip(curves["presets"].items(), "os"):
        ax.plot(x_m * 1e3, lam, marker=mk, color=COLORS[keys.index(key)], ls="none", ms=5,
                mfc="white", zorder=5)
    ax.plot([], [], marker="o", color="0.3", ls="none", mfc="white",
            label="presets paper-eq3, paper-bdc")
    x_s_mm = curves["x_s"] * 1e3
    top_lam = max(np.nanmax(v) for v in curves["lam"].values())
    ax.set_xlim(x_s_mm, xm_mm[-1])
    ax.set_ylim(0.0, max(1.62, 1.08 * top_lam))
    ax.set_xlabel(r"maximum half-stroke $x_m$ (mm)")
    ax.set_ylabel(r"$\lambda^*$ with $x_{max} = x_s$ (–)")
    ax.legend(loc="lower right")

    def to_cr(xm):
        xm = np.asarray(xm, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (xm + x_s_mm) / np.maximum(xm - x_s_mm, 1e-9)

    def from_cr(cr):
        cr = np.asarray(cr, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return x_s_mm * (cr + 1) / np.maximum(cr - 1, 1e-9)

    top = ax.secondary_xaxis("top", functions=(to_cr, from_cr))
    top.set_xticks([10, 5, 4, 3, 2.5])
    top.set_xticklabels(["10", "5", "4", "3", "2.5"])
    top.set_xlabel(r"compression ratio $(x_m + x_s)/(x_m - x_s)$")
    return save(fig, path, fmt)
