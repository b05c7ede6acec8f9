"""Maps of a sweep over the first two swept parameters, from its rows: lam* (and the power)
of the stroke, or the periodic cycle's frequency, power, efficiency, lam, free key and mu."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.ticker import MaxNLocator

from ..params import EngineParams, ParameterError
from .style import COLORS, COLUMN_IN, new_figure, save, styled

#: Units of the parameter keys (EngineParams), for axis labels.
PARAM_UNITS = {"b_l": "m", "p_l": "Pa", "p_r": "Pa", "q_in": "J", "x_s": "m", "n": "–",
               "x_m": "m", "m_s": "kg", "x0": "m", "p_l_at": "m", "p_r_at": "m", "f_f": "N",
               "c_e": "N s/m", "c_f": "N s/m", "x_mr": "m", "n_r": "–", "lam_min": "–",
               "lam_max": "–"}
_QUANTITIES = {"lam": (r"$\lambda^*$", r"bore scale $\lambda^*$ with $x_{max} = x_s$", "–"),
               "power": ("mean power", "mean electrical power over the stroke", "W"),
               "energy_out": ("energy per stroke", "electrical energy per stroke", "J"),
               "frequency": ("frequency", r"estimated frequency $1/(2 t_{turn})$", "Hz")}
#: The periodic cycle's quantities (the free key's entry is made from PARAM_UNITS).
_CYCLE_QUANTITIES = {
    "frequency": ("frequency", r"cycle frequency $1/(t_{power} + t_{return})$", "Hz"),
    "power": ("mean power", "mean electrical power of the periodic cycle", "W"),
    "efficiency": ("efficiency", r"efficiency $E_e / q_{in}$ of the periodic cycle", "–"),
    "lam": (r"$\lambda$", r"bore scale $\lambda$ of the periodic cycle", "–"),
    "mu": (r"$\mu$", r"stability multiplier $\mu = dx_L'/dx_L$ (stable: $|\mu| < 1$)", "–"),
    "energy_out": ("energy per cycle", "electrical energy per cycle", "J")}
#: The maps ``sweep_figures`` draws of a cycle sweep (``"free"``: the free key), in order.
CYCLE_MAPS = ("frequency", "power", "efficiency", "lam", "free", "mu")


def _quantity(quantity: str, problem: str, free: str | None) -> tuple[str, str, str]:
    """``(short label, name, unit)`` of ``quantity`` of a ``problem`` sweep."""
    if problem == "stroke":
        table = _QUANTITIES
    elif problem == "cycle":
        table = dict(_CYCLE_QUANTITIES)
        if free is not None:
            table[free] = (free, f"{free} found with $\\lambda$ for the periodic cycle",
                           PARAM_UNITS.get(free, "–"))
    else:
        raise ParameterError("problem", problem, "must be 'stroke' or 'cycle'")
    if quantity not in table:
        raise ParameterError("quantity", quantity, f"must be one of {', '.join(table)}")
    return table[quantity]


def sweep_slice(rows: Sequence[dict], grid: dict) -> dict:
    """The part of a sweep a 1-D or 2-D figure can show.

    With more than two swept keys, the first two at the first values of the
    others. A key with one value is held fixed the same way.

    Returns
    -------
    dict
        ``keys`` (one or two swept keys, in grid order), ``axes`` (their
        values), ``rows`` (an array of the row dicts of the slice, shaped like
        ``axes``; None where a row is missing), ``fixed`` (the keys held
        fixed and their values) and ``note`` (what was held fixed, in words,
        or None).
    """
    keys = list(grid)
    free = [k for k in keys if len(grid[k]) > 1][:2] or keys[:1]
    fixed = {k: grid[k][0] for k in keys if k not in free}
    shape = tuple(len(grid[k]) for k in free)
    where = {k: {float(v): i for i, v in enumerate(grid[k])} for k in free}
    cells = np.full(shape, None, dtype=object)
    for r in rows:
        if all(r[k] == v for k, v in fixed.items()):
            cells[tuple(where[k][r[k]] for k in free)] = r
    held = {k: v for k, v in fixed.items() if len(grid[k]) > 1}
    note = None
    if held:
        note = ("shown at " + ", ".join(f"{k} = {v:g}" for k, v in held.items())
                + " (the first values of the other swept parameters)")
    return {"keys": free, "axes": [np.asarray(grid[k], dtype=float) for k in free],
            "rows": cells, "fixed": fixed, "note": note}


def _values(cells: np.ndarray, quantity: str) -> np.ndarray:
    """``quantity`` of each converged row, nan elsewhere."""
    out = np.full(cells.shape, np.nan)
    for idx, r in np.ndenumerate(cells):
        if r is not None and r["converged"]:
            out[idx] = r[quantity]
    return out


def _label_points(cs, vx: np.ndarray, vy: np.ndarray, margin: float = 0.1) -> list:
    """One point per contour line, the one farthest from the edges of the plot.

    Labels placed there are never cut by the frame (matplotlib's own
    placement may put them on an edge); a line that never comes ``margin``
    (axes fraction) inside the frame gets no label.
    """
    x0, x1, y0, y1 = vx.min(), vx.max(), vy.min(), vy.max()
    points = []
    for segs in cs.allsegs:
        best = (margin, None)
        for seg in segs:
            if len(seg) < 2:
                continue
            # Between the vertices too: on a coarse grid a line may be two vertices on edges.
            t = np.linspace(0.0, 1.0, 9)[:-1, None, None]
            seg = np.concatenate([(seg[:-1] + t * (seg[1:] - seg[:-1])).transpose(1, 0, 2)
                                  .reshape(-1, 2), seg[-1:]])
            u, w = (seg[:, 0] - x0) / (x1 - x0), (seg[:, 1] - y0) / (y1 - y0)
            inside = np.minimum(np.minimum(u, 1 - u), np.minimum(w, 1 - w))
            i = int(np.argmax(inside))
            if inside[i] > best[0]:
                best = (inside[i], tuple(seg[i]))
        if best[1] is not None:
            points.append(best[1])
    return points


def _param_label(key: str) -> str:
    return f"{key} ({PARAM_UNITS.get(key, '–')})"


@styled
def sweep_map_figure(rows: Sequence[dict], grid: dict, quantity: str, path,
                     fmt: str | None = None, title: str | None = None,
                     problem: str = "stroke", free: str | None = None) -> Path:
    """A map of ``quantity`` over the first two swept parameters (a line over one).

    Filled contours with labelled contour lines over two swept keys; a line
    with markers over one. Points that did not converge are left blank and
    marked with a cross. With more than two swept keys the others are held
    at their first values (see :func:`sweep_slice`); the title says so.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's rows (``le.sweep`` or ``read_sweep``).
    grid : dict
        ``{key: values}`` of the sweep.
    quantity : str
        Stroke: ``"lam"``, ``"power"``, ``"energy_out"`` or ``"frequency"``;
        cycle: also ``"efficiency"``, ``"mu"`` and the free key. The map of
        ``mu`` draws the stability boundary ``|mu| = 1`` where it crosses.
    path, fmt : str or Path, {"png", "pdf", "svg"} or None
        Output file and format, as :func:`linear_engine.io.figure_path`
        resolves them; the file written is returned.
    title : str, optional
        Replaces the default title (the quantity and the swept keys).
    problem : {"stroke", "cycle"}
        The sweep's problem (``SweepTable.problem``).
    free : str, optional
        The cycle's free key (``SweepTable.free``).
    """
    short, name, unit = _quantity(quantity, problem, free)
    sl = sweep_slice(rows, grid)
    z = _values(sl["rows"], quantity)
    bad = np.array([r is not None and not r["converged"] for r in sl["rows"].ravel()]
                   ).reshape(z.shape)
    finite = z[np.isfinite(z)]
    label = f"{short} ({unit})"
    if len(sl["keys"]) == 2:
        fig = new_figure(COLUMN_IN + 0.6, 3.0)
        ax = fig.subplots()
        (kx, ky), (vx, vy) = sl["keys"], sl["axes"]
        zz = np.ma.masked_invalid(z.T)                      # rows: y, columns: x
        ok = np.isfinite(z)
        cells = ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]   # a contourable cell
        if cells.any() and finite.max() > finite.min():
            levels = MaxNLocator(nbins=12).tick_values(finite.min(), finite.max())
            cf = ax.contourf(vx, vy, zz, levels=levels, cmap="viridis")
            cs = ax.contour(vx, vy, zz, levels=levels[::2], colors="k", linewidths=0.4)
            ax.clabel(cs, fontsize=6, fmt="%.4g", manual=_label_points(cs, vx, vy))
            bounds = [b for b in (-1.0, 1.0) if finite.min() < b < finite.max()]
            if quantity == "mu" and problem == "cycle" and bounds:
                ax.contour(vx, vy, zz, levels=bounds, colors="k", linewidths=1.6,
                           linestyles="--")
                ax.plot([], [], color="k", lw=1.6, ls="--",
                        label=r"$|\mu| = 1$ (stability limit)")
        else:                                                # nothing to contour
            cf = ax.pcolormesh(vx, vy, zz, cmap="viridis", shading="nearest")
        fig.colorbar(cf, ax=ax, label=label)
        if bad.any():
            gx, gy = np.meshgrid(vx, vy, indexing="ij")
            ax.plot(gx[bad], gy[bad], ls="none", marker="x", color=COLORS[1], ms=4,
                    label=f"not converged ({int(bad.sum())} points; see the CSV's message)")
        if ax.get_legend_handles_labels()[0]:
            fig.legend(loc="outside lower center")
        ax.set_xlabel(_param_label(kx))
        ax.set_ylabel(_param_label(ky))
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
        what = f"{kx} and {ky}"
    else:
        fig = new_figure(COLUMN_IN, 2.6)
        ax = fig.subplots()
        (kx,), (vx,) = sl["keys"], sl["axes"]
        ax.plot(vx, z, color=COLORS[0], marker="o")
        if bad.any():
            ax.plot(vx[bad], np.zeros(int(bad.sum())), ls="none", marker="x",
                    color=COLORS[1], ms=5, transform=ax.get_xaxis_transform(),
                    label=f"not converged ({int(bad.sum())})", clip_on=False)
            ax.legend(loc="best")
        ax.set_xlabel(_param_label(kx))
        ax.set_ylabel(label)
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        what = kx
    head = title or f"{name}, across {what}"
    if sl["note"]:
        head += "\n" + sl["note"]
    fig.suptitle(head, fontsize=8)
    return save(fig, path, fmt)


def _maps(table, p: EngineParams) -> tuple[str, ...]:
    """The quantities ``sweep_figures`` maps for ``table``."""
    if getattr(table, "problem", "stroke") == "cycle":
        return tuple(table.free if q == "free" else q for q in CYCLE_MAPS)
    loaded = p.c_e > 0 or any(v > 0 for v in table.grid.get("c_e", ()))
    return ("lam", "power") if loaded else ("lam",)


def sweep_figures(table, p: EngineParams, folder, fmt: str = "png"
                  ) -> tuple[list[Path], str | None]:
    """The figures of a sweep into ``folder``: ``sweep_lam.<fmt>``, and ``sweep_power.<fmt>``
    when there is a generator load (``c_e > 0`` in ``p`` or in the grid); of a cycle sweep
    ``sweep_<q>.<fmt>`` for ``q`` in frequency, power, efficiency, lam, the free key and mu.

    Parameters
    ----------
    table : SweepTable
        The sweep's result (:func:`~linear_engine.sweep` or
        :func:`~linear_engine.read_sweep`): its rows and its ``grid``.
    p : EngineParams
        The base parameters of the sweep.
    folder : str or Path
    fmt : {"png", "pdf", "svg"}

    Returns
    -------
    (list of Path, str or None)
        The paths written and the note of :func:`sweep_slice` (None when
        nothing was held fixed).
    """
    rows, grid = list(table), table.grid
    folder = Path(folder)
    problem, free = getattr(table, "problem", "stroke"), getattr(table, "free", None)
    paths = [sweep_map_figure(rows, grid, q, folder / f"sweep_{q}", fmt, problem=problem,
                              free=free) for q in _maps(table, p)]
    return paths, sweep_slice(rows, grid)["note"]
