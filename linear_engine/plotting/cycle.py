"""Figure of one periodic cycle: position and velocity over the cycle, the phase
portrait ``(x, v)`` and the indicator (p-V) diagram of both chambers.

Takes a :class:`~linear_engine.cycle.CycleResult` (never calls a solver) and the
parameter set it belongs to (with the free key's value), and uses the style,
sizes and atomic writing of :mod:`linear_engine.plotting.style`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import model
from ..cycle import CycleResult
from ..params import EngineParams, ParameterError, kick_head
from .style import (COLORS, COLUMN_IN, DASHES, new_figure, panel_label,
                             plain_log_ticks, save, styled)

__all__ = ["cycle_figure"]


@styled
def cycle_figure(result: CycleResult, p: EngineParams, path, fmt: str | None = None) -> Path:
    """Draw one cycle to ``path`` (single column, four panels).

    Parameters
    ----------
    result : CycleResult
        A cycle with its trajectory (``t``, ``x``, ``v``).
    p : EngineParams
        The parameters of the cycle, the free key set to ``result.free_value``.
    path : str or Path
    fmt : {"png", "pdf", "svg"}, optional

    Returns
    -------
    Path
        The file written.
    """
    if result.t.size < 3:
        raise ParameterError("result", result.method, "has no trajectory to draw (the cycle "
                             "was not completed)")
    t, x, v = result.t, result.x, result.v
    power = t <= result.t_power
    ret = t >= result.t_power
    fig = new_figure(COLUMN_IN, 3.6)
    (ax_x, ax_v), (ax_ph, ax_pv) = fig.subplots(2, 2)
    tm = t * 1e3
    for mask, lab, i in ((power, "power", 0), (ret, "return", 1)):
        ax_x.plot(tm[mask], x[mask] * 1e3, color=COLORS[i], ls=DASHES[i], label=lab)
        ax_v.plot(tm[mask], v[mask], color=COLORS[i], ls=DASHES[i])
        ax_ph.plot(x[mask] * 1e3, v[mask], color=COLORS[i], ls=DASHES[i])
    ax_x.set(xlabel="time $t$ (ms)", ylabel="position $x$ (mm)")
    ax_v.set(xlabel="time $t$ (ms)", ylabel="velocity $v$ (m/s)")
    ax_ph.set(xlabel="position $x$ (mm)", ylabel="velocity $v$ (m/s)")
    ax_x.legend(loc="lower center")
    for ax in (ax_v, ax_ph):
        ax.axhline(0.0, color="0.5", lw=0.5)
    panel_label(ax_x, "(a) position")
    panel_label(ax_v, "(b) velocity")
    panel_label(ax_ph, "(c) phase portrait")

    # Indicator diagram: combustion chamber (burnt gas on the power stroke: the
    # compression adiabat plus the heat's pressure rise, expanded adiabatically;
    # fresh charge on the return) and the kickback chamber (a gas spring: one curve).
    A = p.area
    xs = np.linspace(result.x_l, result.x_r, 200)
    v_c = A * (p.x_m + xs) * 1e6
    p_fresh = np.asarray(model.pressure_left(p, xs), dtype=float)
    p_burnt = p_fresh + np.asarray(model.heat_cycle(p, xs, result.x_l), dtype=float) / A
    v_k = result.lam ** 2 * A * (kick_head(p) - xs) * 1e6
    p_k = np.asarray(model.pressure_kick(p, xs), dtype=float)
    ax_pv.loglog(v_c, p_burnt / 1e5, color=COLORS[2], label="combustion")
    ax_pv.loglog(v_c, p_fresh / 1e5, color=COLORS[2], ls="--")
    ax_pv.plot([v_c[0]] * 2, [p_fresh[0] / 1e5, p_burnt[0] / 1e5], color=COLORS[2], lw=0.8)
    ax_pv.plot([v_c[-1]] * 2, [p_fresh[-1] / 1e5, p_burnt[-1] / 1e5], color=COLORS[2],
               lw=0.8, ls=":")
    ax_pv.loglog(v_k, p_k / 1e5, color=COLORS[3], ls="-.", label="kickback")
    ax_pv.set(xlabel="volume $V$ (cm$^3$)", ylabel="pressure (bar)")
    ax_pv.legend(loc="lower left")
    plain_log_ticks(ax_pv.xaxis)
    plain_log_ticks(ax_pv.yaxis)
    panel_label(ax_pv, "(d) p-V")
    fig.suptitle(rf"$\lambda$ = {result.lam:.6g}" + (
        f", {result.free} = {result.free_value:.5g}" if result.free else "")
        + f", {result.frequency:.4g} Hz, {result.power:.4g} W", fontsize=7)
    return save(fig, path, fmt)
