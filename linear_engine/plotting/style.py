"""The look every figure shares and the one way a figure is saved.

Sizes suit a paper: 3.5 in wide for a single column, 7 in for a figure of
two or more panels side by side (a two-column figure), 8 pt text.
Colours, markers and dashes tell the lines apart in colour and in grey.
Figures are :class:`matplotlib.figure.Figure` on an Agg canvas: pyplot is
never imported, so no display is needed and no global figure state is kept.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from .. import io

COLUMN_IN = 3.5        # single-column width, in
DOUBLE_IN = 7.0        # two-column width, in
PNG_DPI = 300

STYLE = {
    "font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7,
    "ytick.labelsize": 7, "legend.fontsize": 7, "legend.frameon": False,
    "lines.linewidth": 1.2, "lines.markersize": 3.5, "axes.grid": True, "grid.alpha": 0.3,
    "grid.linewidth": 0.5, "axes.linewidth": 0.6, "savefig.bbox": "tight",
    "savefig.pad_inches": 0.03, "svg.fonttype": "none", "pdf.fonttype": 42,
}
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
MARKERS = ("o", "s", "^", "v", "D", "x", "+")
DASHES = ("-", "--", "-.", ":", "-", "--", "-.")


def new_figure(width: float, height: float) -> Figure:
    """An empty figure of ``width`` x ``height`` inches in the style, constrained layout."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(width, height), layout="constrained")
        FigureCanvasAgg(fig)
    return fig


def styled(draw):
    """Run a drawing function under the style (rcParams apply when artists are made)."""
    @functools.wraps(draw)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return draw(*args, **kwargs)
    return wrapper


def save(fig: Figure, path: str | os.PathLike, fmt: str | None) -> Path:
    """Write ``fig`` to the file :func:`linear_engine.io.figure_path` resolves, atomically.

    Returns the path written. Same inputs, same bytes: no creation dates or
    software versions are written into the file.
    """
    path, fmt = io.figure_path(path, fmt)

    def write(fh):
        with matplotlib.rc_context(STYLE):
            fig.savefig(fh, format=fmt, dpi=PNG_DPI if fmt == "png" else None,
                        metadata=_metadata(fmt))
    return io.atomic_write(path, write)


def _metadata(fmt: str) -> dict:
    if fmt == "png":
        return {"Software": None}
    if fmt == "pdf":
        return {"CreationDate": None, "Creator": None, "Producer": None}
    return {"Date": None, "Creator": None}


def plain_log_ticks(axis) -> None:
    """Ticks 1, 2, 5, 10, 20, ... in plain numbers on a log axis."""
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:g}"))
    axis.set_minor_formatter(NullFormatter())


def panel_label(ax, text: str, bold: bool = True) -> None:
    """A panel title at the left, e.g. ``(a) position`` (bold by default)."""
    ax.set_title(text, loc="left", fontweight="bold" if bold else "normal")
