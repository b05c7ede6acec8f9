"""One stroke (``simulate --plot``): x(t), v(t), v(x), the pressures and the force terms."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import model
from ..params import EngineParams
from ..stroke import SimResult
from .style import (COLORS, DASHES, DOUBLE_IN, new_figure, panel_label, plain_log_ticks, save,
                    styled)

_TERM_LABELS = {"left": "left gas", "kick": "kickback gas", "heat": "heat term H",
                "friction": "friction", "load": "generator load",
                "viscous": "viscous friction"}


@styled
def stroke_figure(sim: SimResult, p: EngineParams, path, fmt: str | None = None) -> Path:
    """One stroke: x(t), v(t), the phase portrait v(x), pressures and force terms along x.

    Parameters
    ----------
    sim : SimResult
        The stroke, from :func:`~linear_engine.stroke.simulate` (a finer
        ``SimOptions(n_grid=...)`` draws smoother curves).
    p : EngineParams
        Its parameters.
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.

    Notes
    -----
    The pressures and forces are :func:`linear_engine.model.pressure_left`,
    :func:`~linear_engine.model.pressure_kick` and
    :func:`~linear_engine.model.force_terms` evaluated on the trajectory.
    Force terms that vanish all along the stroke (e.g. no friction) are left
    out. A piston that does not move is drawn as one point, with the forces
    that hold it over ``[x0, x_s]`` at ``v = 0``.
    """
    s = sim
    lam = s.lam
    fig = new_figure(DOUBLE_IN, 4.6)
    gs = fig.add_gridspec(2, 6)
    ax_xt, ax_vt, ax_ph = (fig.add_subplot(gs[0, 2 * i:2 * i + 2]) for i in range(3))
    ax_p, ax_f = fig.add_subplot(gs[1, 0:3]), fig.add_subplot(gs[1, 3:6])
    t_ms, x_mm = s.t * 1e3, s.x * 1e3

    ax_xt.axhline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--", label=r"$x_s$")
    mk = "o" if s.x.size < 2 else None           # a piston at rest is one point
    ax_xt.plot(t_ms, x_mm, color=COLORS[0], marker=mk)
    ax_xt.set(xlabel=r"time $t$ (ms)", ylabel=r"position $x$ (mm)")
    ax_xt.legend(loc="lower right")
    ax_vt.plot(t_ms, s.v, color=COLORS[1], marker=mk)
    ax_vt.set(xlabel=r"time $t$ (ms)", ylabel=r"velocity $v$ (m/s)")
    ax_ph.plot(x_mm, s.v, color=COLORS[2], marker=mk)
    ax_ph.axvline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--")
    ax_ph.set(xlabel=r"position $x$ (mm)", ylabel=r"velocity $v$ (m/s)")
    panel_label(ax_xt, "(a) position")
    panel_label(ax_vt, "(b) velocity")
    panel_label(ax_ph, "(c) phase portrait")

    x = np.asarray(s.x, dtype=float)
    v = np.asarray(s.v, dtype=float)
    at_rest = x.size < 2
    if at_rest:        # no stroke: show the forces that hold the piston, over [x0, x_s] at v = 0
        x = np.linspace(p.x0, p.x_s, 200)
        v = np.zeros_like(x)
    x_mm = x * 1e3
    pl = np.broadcast_to(model.pressure_left(p, x), x.shape)
    pr = np.broadcast_to(model.pressure_kick(p, x), x.shape)
    ax_p.semilogy(x_mm, pl / 1e5, color=COLORS[0], label=r"left cylinder $P_l$")
    ax_p.semilogy(x_mm, pr / 1e5, color=COLORS[1], ls="--", label=r"kickback $P_r$")
    terms = model.force_terms(p, x, v, lam)
    net = np.zeros_like(x)
    for i, (name, val) in enumerate(terms.items()):
        val = np.broadcast_to(np.asarray(val, dtype=float), x.shape)
        net = net + val
        if np.any(val != 0):
            ax_f.plot(x_mm, val / 1e3, color=COLORS[i], ls=DASHES[i + 1],
                      label=_TERM_LABELS.get(name, name))
    ax_f.plot(x_mm, net / 1e3, color="k", lw=1.6, label="net force")
    ax_f.axhline(0.0, color="0.5", lw=0.5)
    ax_p.set(xlabel=r"position $x$ (mm)", ylabel="pressure (bar)")
    plain_log_ticks(ax_p.yaxis)
    ax_f.set(xlabel=r"position $x$ (mm)", ylabel="force along +x (kN)")
    ax_p.legend(loc="upper center")
    ax_f.legend(loc="lower left" if at_rest else "best", ncols=2)
    panel_label(ax_p, "(d) cylinder pressures")
    panel_label(ax_f, rf"(e) force terms at $\lambda$ = {lam:.6g}"
                      + (r", at rest ($v$ = 0)" if at_rest else ""))
    moves = "" if s.moves else " (the piston does not move: net force at x0 <= 0)"
    fig.suptitle(rf"one stroke at $\lambda$ = {lam:.6g}: $x_{{max}}$ = {s.x_max * 1e3:.4f} mm, "
                 rf"$t_{{turn}}$ = {s.t_turn * 1e3:.3f} ms{moves}", fontsize=8)
    return save(fig, path, fmt)
