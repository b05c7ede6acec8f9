"""Tornado charts of design sensitivities: the elasticities of one output with
respect to the keys, largest first.

Takes a :class:`~linear_engine.sensitivities.Sensitivity` (never solves) and uses
the style, sizes and atomic writing of :mod:`linear_engine.plotting.style`.
"""
from __future__ import annotations

import math
from pathlib import Path

from ..params import ParameterError
from .style import COLORS, COLUMN_IN, new_figure, save, styled
from ..sensitivities import Sensitivity

__all__ = ["tornado_figure", "tornado_figures"]

_UNITS = {"lam": "", "t_turn": "s", "frequency": "Hz", "power": "W", "efficiency": "",
          "energy_out": "J", "c_e": "N s/m", "p_peak_l": "Pa", "v_peak": "m/s"}


@styled
def tornado_figure(s: Sensitivity, output: str, path, fmt: str | None = None,
                   n_keys: int = 10) -> Path:
    """Draw the elasticities ``(d out / d key)(key / out)`` of ``output`` as horizontal
    bars, the ``n_keys`` largest in magnitude, largest on top (single column).

    Keys whose value is 0 (no elasticity defined) and elasticities below
    ``1e-6`` of the largest (zero to the derivatives' accuracy) are left out.

    Returns
    -------
    Path
        The file written.
    """
    if output not in s.outputs:
        raise ParameterError("output", output, f"must be one of {', '.join(s.outputs)}")
    rows = [(k, s.elasticity(output, k)) for k in s.keys]
    rows = [(k, e) for k, e in rows if math.isfinite(e)]
    big = max((abs(e) for _, e in rows), default=0.0)
    # zeros to the sensitivities' accuracy (e.g. lam in m_s without load) are not drawn
    rows = [(k, e) for k, e in rows if abs(e) > 1e-6 * big]
    rows.sort(key=lambda r: abs(r[1]))
    rows = rows[-n_keys:]
    fig = new_figure(COLUMN_IN, 0.55 + 0.2 * max(len(rows), 1))
    ax = fig.subplots()
    names = [k for k, _ in rows]
    vals = [e for _, e in rows]
    colors = [COLORS[0] if e > 0 else COLORS[1] for e in vals]
    ax.barh(range(len(rows)), vals, color=colors, height=0.7)
    ax.set_yticks(range(len(rows)), names)
    ax.axvline(0.0, color="0.3", lw=0.6)
    span = max((abs(e) for e in vals), default=1.0)
    ax.set_xlim(-1.25 * span, 1.25 * span)
    for i, e in enumerate(vals):
        ax.text(e + (0.03 if e >= 0 else -0.03) * span, i, f"{e:.3g}", va="center",
                ha="left" if e >= 0 else "right", fontsize=6)
    unit = _UNITS.get(output, "")
    value = s.values[output]
    ax.set_xlabel(f"elasticity of {output}  (d ln {output} / d ln key)")
    ax.set_title(f"{s.problem}: {output} = {value:.5g}{(' ' + unit) if unit else ''}",
                 fontsize=7)
    return save(fig, path, fmt)


def tornado_figures(s: Sensitivity, folder, fmt: str = "png") -> list[Path]:
    """One tornado chart per output, ``folder/tornado_<output>.<fmt>``."""
    folder = Path(folder)
    return [tornado_figure(s, o, folder / f"tornado_{o}", fmt) for o in s.outputs]
