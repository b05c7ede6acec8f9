"""Figure of an optimization run: the objective at each iteration's accepted point.

Takes an :class:`~linear_engine.optimization.OptimizationResult` (never solves)
and uses the style, sizes and atomic writing of :mod:`linear_engine.plotting`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .params import ParameterError
from .plotting import _COLORS, COLUMN_IN, _new_figure, _save, _styled

__all__ = ["history_figure"]

_UNITS = {"power": "W", "frequency": "Hz", "energy_out": "J", "efficiency": "-",
          "p_peak_l": "Pa", "v_peak": "m/s", "t_turn": "s"}


@_styled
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
    fig = _new_figure(COLUMN_IN, 2.2)
    ax = fig.subplots()
    it = np.arange(1, h.size + 1)
    ax.plot(it, h, color=_COLORS[0], marker="o", ms=3, label=result.method)
    if np.isfinite(result.objective):
        ax.axhline(result.objective, color=_COLORS[1], ls="--", lw=0.8,
                   label=f"optimum {result.objective:.6g}")
    unit = _UNITS.get(result.objective_name, "")
    ax.set(xlabel="iteration", ylabel=f"{result.objective_name}" + (f" ({unit})" if unit else ""))
    ax.legend(loc="lower right" if result.sense == "maximize" else "upper right")
    varied = ", ".join(f"{k} = {v:.4g}" for k, v in result.varied.items())
    ax.set_title(f"{result.sense} {result.objective_name}: {varied}", fontsize=7)
    return _save(fig, path, fmt)
