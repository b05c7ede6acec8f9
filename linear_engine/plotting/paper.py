"""The paper's figures: Fig. 2 (the heuristic's iterates) and Fig. 3 (the stroke at the optimum)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from ..comparison import PAPER_LAM
from ..params import EngineParams
from ..results import SolveResult
from ..stroke import SimResult
from .style import COLORS, COLUMN_IN, DOUBLE_IN, new_figure, panel_label, save, styled


@styled
def fig2_figure(runs: Sequence[SolveResult], p: EngineParams, path, fmt: str | None = None, *,
                lam_star: float | None = None, title: str | None = None) -> Path:
    """The paper's Fig. 2: max x and bore scale against iteration of its heuristic (Eqs. 6-8).

    One column per run (the paper's (a) from ``lam0 = 1``, (b) from
    ``lam0 = 2``); top row ``x_max`` (mm) with the target ``x_s``, bottom
    row ``lam`` with the closed-form ``lam*`` (when given) and the paper's
    1.461.

    Parameters
    ----------
    runs : sequence of SolveResult
        Heuristic runs, e.g. ``[solve(p, "heuristic", lam0=l0) for l0 in (1, 2)]``.
    p : EngineParams
        The parameters they were run on (for ``x_s``).
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.
    lam_star : float, optional
        The closed-form ``lam*`` (:func:`linear_engine.reference.lam_star`),
        drawn as a line; None (or nan) draws none.
    title : str, optional
        Figure title (e.g. the preset name).
    """
    fig = new_figure(DOUBLE_IN, 3.6)
    axes = fig.subplots(2, len(runs), sharex="col", sharey="row", squeeze=False)
    letters = "abcdefgh"
    for j, r in enumerate(runs):
        ax_x, ax_l = axes[0, j], axes[1, j]
        k = np.arange(len(r.history))
        lam = np.array([h.lam for h in r.history])
        xm = np.array([h.x_max for h in r.history])
        ax_x.axhline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--", label=r"$x_s$")
        ax_x.plot(k, xm * 1e3, color=COLORS[0], marker="o", label=r"max $x$")
        if lam_star is not None and math.isfinite(lam_star):
            ax_l.axhline(lam_star, color="0.35", lw=0.8, ls="--",
                         label=rf"$\lambda^*$ = {lam_star:.4f} (closed form)")
        ax_l.axhline(PAPER_LAM, color=COLORS[1], lw=0.8, ls=":",
                     label=f"paper: {PAPER_LAM}")
        ax_l.plot(k, lam, color=COLORS[2], marker="s", label=r"bore scale $\lambda$")
        panel_label(ax_x, f"({letters[j % len(letters)]}) initial bore scale {r.lam0:g}: "
                          f"{r.iterations} iterations"
                          + ("" if r.converged else ", NOT converged"))
        ax_l.set_xlabel("iteration")
        ax_l.xaxis.get_major_locator().set_params(integer=True)
    axes[0, 0].set_ylabel(r"max $x$ (mm)")
    axes[1, 0].set_ylabel(r"bore scale $\lambda = b_r/b_l$ (–)")
    handles, labels = [], []
    for ax in (axes[0, -1], axes[1, -1]):
        h, lab = ax.get_legend_handles_labels()
        handles += h
        labels += lab
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    if title:
        fig.suptitle(title, fontsize=8)
    return save(fig, path, fmt)


@styled
def fig3_figure(sim: SimResult, p: EngineParams, path, fmt: str | None = None, *,
                title: str | None = None) -> Path:
    """The paper's Fig. 3: position and velocity against time of one stroke.

    Two stacked panels sharing the time axis, 3.5 in wide.

    Parameters
    ----------
    sim : SimResult
        The stroke, e.g. ``simulate(p, lam, options=SimOptions(n_grid=256))``
        at the optimum ``lam`` (a fine output grid draws a smooth curve).
    p : EngineParams
        Its parameters (for ``x_s``).
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.
    title : str, optional
    """
    s = sim
    fig = new_figure(COLUMN_IN, 3.6)
    ax_x, ax_v = fig.subplots(2, 1, sharex=True)
    t = s.t * 1e3
    ax_x.axhline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--", label=r"$x_s$")
    ax_x.plot(t, s.x * 1e3, color=COLORS[0], label="position")
    ax_v.plot(t, s.v, color=COLORS[1], label="velocity")
    for ax in (ax_x, ax_v):
        ax.axvline(s.t_turn * 1e3, color="0.6", lw=0.6)
    ax_x.set_ylabel(r"position $x$ (mm)")
    ax_v.set_ylabel(r"velocity $v$ (m/s)")
    ax_v.set_xlabel(r"time $t$ (ms)")
    ax_x.legend(loc="lower right")
    panel_label(ax_x, rf"$\lambda$ = {s.lam:.6g}: $x_{{max}}$ = {s.x_max * 1e3:.4f} mm "
                      rf"at $t$ = {s.t_turn * 1e3:.3f} ms", bold=False)
    if title:
        fig.suptitle(title, fontsize=8)
    return save(fig, path, fmt)
