"""Figure of an optimization run: the objective at each iteration's accepted point.

Takes an :class:`~linear_engine.optimization.OptimizationResult` (never solves)
and uses the style, sizes and atomic writing of :mod:`linear_engine.plotting.style`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..params import ParameterError
from .style import COLORS, COLUMN_IN, new_figure, plain_log_ticks, save, styled

__all__ = ["history_figure", "optimal_load_figure"]

_UNITS = {"power": "W", "frequency": "Hz", "energy_out": "J", "efficiency": "-",
          "p_peak_l": "Pa", "v_peak": "m/s", "t_turn": "s"}


@styled
def history_figure(result, path, fmt: str | None = None) -> Path:
    """The objective against the iteration, with the optimum marked (single column).

    Returns
    -------
    Path
        The file written.
    """
    h = np.asarray(result.history, dtype=float)
    if h.size == 0:
        raise ParameterError("result", result.method, "has no iterations to draw")
    fig = new_figure(COLUMN_IN, 2.2)
    ax = fig.subplots()
    it = np.arange(1, h.size + 1)
    ax.plot(it, h, color=COLORS[0], marker="o", ms=3, label=result.method)
    if np.isfinite(result.objective):
        ax.axhline(result.objective, color=COLORS[1], ls="--", lw=0.8,
                   label=f"optimum {result.objective:.6g}")
    unit = _UNITS.get(result.objective_name, "")
    ax.set(xlabel="iteration", ylabel=f"{result.objective_name}" + (f" ({unit})" if unit else ""))
    ax.legend(loc="lower right" if result.sense == "maximize" else "upper right")
    varied = ", ".join(f"{k} = {v:.4g}" for k, v in result.varied.items())
    ax.set_title(f"{result.sense} {result.objective_name}: {varied}", fontsize=7)
    return save(fig, path, fmt)


@styled
def optimal_load_figure(result, path, fmt: str | None = None, passive=None,
                        curve=None) -> Path:
    """The optimal generator force against time and against position, with the passive
    load ``c_e v`` of ``passive`` (a CycleResult) for comparison, and, given ``curve``
    (OptimalLoadResults at several ``u_max``), the power gain against ``u_max``.

    Returns
    -------
    Path
        The file written.
    """
    if result.t.size == 0:
        raise ParameterError("result", "optimal load", "has no trajectory to draw")
    rows = 3 if curve else 2
    fig = new_figure(COLUMN_IN, 1.55 * rows + 0.3)
    axes = fig.subplots(rows, 1)
    ax_t, ax_x = axes[0], axes[1]
    T1 = result.t_power
    # the force is constant on each interval: draw it as steps
    edges = np.append(result.t_grid, result.t_power + result.t_return)
    tt = np.repeat(edges, 2)[1:-1]
    uu = np.repeat(result.u_grid, 2)
    ax_t.plot(tt * 1e3, uu, color=COLORS[0], label=f"optimal, |u| <= {result.u_max:g} N")
    if passive is not None:
        ax_t.plot(passive.t * 1e3, passive.free_value * passive.v, color=COLORS[1], ls="--",
                  label=f"passive c_e v (c_e = {passive.free_value:.3g} N s/m)")
    ax_t.axvline(T1 * 1e3, color="0.5", lw=0.5)
    ax_t.set(xlabel="time t (ms)", ylabel="generator force u (N)")
    ax_t.legend(loc="lower left", fontsize=6)
    # against position: u at the collocation points (power stroke u >= 0, return u <= 0)
    power = result.t <= T1
    ax_x.plot(result.x[power] * 1e3, result.u[power], color=COLORS[0], label="power stroke")
    ax_x.plot(result.x[~power] * 1e3, result.u[~power], color=COLORS[2], ls="-.",
              label="return stroke")
    if passive is not None:
        ax_x.plot(passive.x * 1e3, passive.free_value * passive.v, color=COLORS[1], ls="--",
                  label="passive")
    ax_x.set(xlabel="position x (mm)", ylabel="generator force u (N)")
    ax_x.legend(loc="lower left", fontsize=6)
    if curve:
        um = [r.u_max for r in curve]
        g = [100 * r.gain for r in curve]
        axes[2].semilogx(um, g, color=COLORS[0], marker="o", ms=3)
        axes[2].set(xlabel="force bound u_max (N)", ylabel="power gain over passive (%)")
        plain_log_ticks(axes[2].xaxis)
    fig.suptitle(f"optimal load: {result.power:.5g} W vs passive {result.passive_power:.5g} W "
                 f"({100 * result.gain:+.2f}%)", fontsize=7)
    return save(fig, path, fmt)
