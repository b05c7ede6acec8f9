"""Figures: convergence of the methods, the paper's Figs. 2 and 3, one stroke, lam*(x_m).

Headless by construction: every figure is a :class:`matplotlib.figure.Figure`
on an Agg canvas (pyplot is never imported, so no display is needed and no
global figure state is kept). Sizes suit a paper: 3.5 in wide for a single
column, 7 in for two panels, 8 pt text. Every function writes one file
atomically (a temporary file in the same folder, then ``os.replace``) and
returns its path.

File names: ``fmt`` is ``"png"`` (300 dpi), ``"pdf"`` or ``"svg"``. With
``fmt=None`` it is taken from the suffix of ``path`` (``png`` when the suffix
is none of these); a suffix that disagrees with ``fmt`` is replaced by it.
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from . import model, reference
from .comparison import PAPER_LAM, Comparison
from .params import EngineParams, ParameterError
from .results import SolveResult
from .stroke import SimOptions, SimResult, simulate

__all__ = ["FORMATS", "convergence_figure", "fig2_figure", "fig3_figure", "stroke_figure",
           "lam_star_figure", "lam_star_curves", "figure_path", "atomic_write",
           "sweep_slice", "sweep_map_figure", "sweep_figures"]

FORMATS = ("png", "pdf", "svg")

COLUMN_IN = 3.5        # single-column width, in
DOUBLE_IN = 7.0        # two-column width, in
PNG_DPI = 300

_STYLE = {
    "font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7,
    "ytick.labelsize": 7, "legend.fontsize": 7, "legend.frameon": False,
    "lines.linewidth": 1.2, "lines.markersize": 3.5, "axes.grid": True, "grid.alpha": 0.3,
    "grid.linewidth": 0.5, "axes.linewidth": 0.6, "savefig.bbox": "tight",
    "savefig.pad_inches": 0.03, "svg.fonttype": "none", "pdf.fonttype": 42,
}
# Distinguishable in colour and in grey: colour, marker and dash per line.
_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
_MARKERS = ("o", "s", "^", "v", "D", "x", "+")
_DASHES = ("-", "--", "-.", ":", "-", "--", "-.")


# -- files -----------------------------------------------------------------------
def figure_path(path: str | os.PathLike, fmt: str | None = None) -> tuple[Path, str]:
    """The file a figure goes to and its format (see the module docstring).

    Raises
    ------
    ParameterError
        If ``fmt`` is not one of ``FORMATS``.
    """
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if fmt is None:
        fmt = suffix if suffix in FORMATS else "png"
    if fmt not in FORMATS:
        raise ParameterError("format", fmt, f"must be one of {', '.join(FORMATS)}")
    if suffix != fmt:
        path = path.with_suffix("." + fmt) if suffix in FORMATS else \
            path.with_name(path.name + "." + fmt)
    return path, fmt


def _new_figure(width: float, height: float):
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(width, height), layout="constrained")
        FigureCanvasAgg(fig)
    return fig


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Write a file atomically: ``write(fh)`` into a temporary file beside it, then rename.

    The folder is created if missing; the file gets the usual permissions
    (0666 less the umask). On any error the temporary file is removed and
    an existing ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _save(fig, path, fmt) -> Path:
    """Write ``fig`` atomically; return the path written."""
    import matplotlib

    path, fmt = figure_path(path, fmt)

    def write(fh):
        with matplotlib.rc_context(_STYLE):
            fig.savefig(fh, format=fmt, dpi=PNG_DPI if fmt == "png" else None,
                        metadata=_metadata(fmt))
    return atomic_write(path, write)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _metadata(fmt: str) -> dict:
    # No creation dates: the same inputs give the same file.
    if fmt == "png":
        return {"Software": None}
    if fmt == "pdf":
        return {"CreationDate": None, "Creator": None, "Producer": None}
    return {"Date": None, "Creator": None}


def _styled(draw):
    """Run the drawing function under the paper style (rcParams apply at creation)."""
    import functools

    import matplotlib

    @functools.wraps(draw)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(_STYLE):
            return draw(*args, **kwargs)
    return wrapper


def _plain_log_ticks(axis):
    """Ticks 1, 2, 5, 10, 20, ... in plain numbers on a log axis."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:g}"))
    axis.set_minor_formatter(NullFormatter())


def _panel_label(ax, text, bold=True):
    ax.set_title(text, loc="left", fontweight="bold" if bold else "normal")


# -- convergence of the methods ------------------------------------------------
@_styled
def convergence_figure(comparison: Comparison, p: EngineParams, path, fmt: str | None = None
                       ) -> Path:
    """|x_max - x_s| and |lam - lam*| against iteration, one line per method (log scale).

    Parameters
    ----------
    comparison : Comparison
        From :func:`linear_engine.comparison.compare`.
    p : EngineParams
        The parameters it was run on (for ``x_s``).
    path : str or Path
        Output file.
    fmt : {"png", "pdf", "svg"}, optional

    Iterate 0 is each method's start; ``x_max`` is what each method's history
    holds (nan, so not drawn, where a method has none, e.g. collocation's
    inner iterates), except at the final iterate, where it is ``solve``'s
    re-check with :func:`~linear_engine.stroke.simulate`, so that a method
    that believes it hit ``x_s`` exactly is shown at its true error. Where
    the closed form does not apply (``c_e > 0``) the reference ``lam`` is
    that of the converged method with the smallest residual. Values at or
    below double round-off are drawn on the round-off line (a log axis
    cannot show 0).
    """
    results: Sequence[SolveResult] = comparison.results
    lam_ref, ref_label = comparison.lam_ref, r"$\lambda^*$ (closed form)"
    if not math.isfinite(lam_ref):
        done = [r for r in results if r.converged]
        if done:
            best = min(done, key=lambda r: abs(r.residual))
            lam_ref, ref_label = best.lam, rf"$\lambda$ of {best.method}"
    fig = _new_figure(DOUBLE_IN, 2.7)
    ax_x, ax_l = fig.subplots(1, 2, sharex=True)
    floor_x = 4 * np.finfo(float).eps * p.x_s
    floor_l = 4 * np.finfo(float).eps * (abs(lam_ref) if math.isfinite(lam_ref) else 1.0)
    clipped = {"x": False, "l": False}
    for i, r in enumerate(results):
        lam = np.array([h.lam for h in r.history], dtype=float)
        xm = np.array([h.x_max for h in r.history], dtype=float)
        if lam.size == 0:
            lam, xm = np.array([r.lam]), np.array([r.x_max])
        elif lam[-1] == r.lam and math.isfinite(r.x_max):
            xm[-1] = r.x_max       # solve's re-check with simulate, not the method's own view
        k = np.arange(lam.size)
        style = dict(color=_COLORS[i % 7], marker=_MARKERS[i % 7], ls=_DASHES[i % 7],
                     label=r.method + ("" if r.converged else " (not converged)"))
        ex, el = np.abs(xm - p.x_s), np.abs(lam - lam_ref)
        clipped["x"] |= bool(np.any(ex <= floor_x))
        ax_x.semilogy(k, np.maximum(ex, floor_x), **style)
        if math.isfinite(lam_ref):
            clipped["l"] |= bool(np.any(el <= floor_l))
            ax_l.semilogy(k, np.maximum(el, floor_l), **style)
    ax_x.axhline(comparison.tol, color="0.3", lw=0.8, ls=(0, (4, 2)))
    ax_x.annotate(f"tol = {comparison.tol:g} m", (1.0, comparison.tol), xycoords=("axes fraction",
                  "data"), ha="right", va="top", fontsize=7, color="0.3",
                  xytext=(-2, -2), textcoords="offset points")
    for ax, floor, key in ((ax_x, floor_x, "x"), (ax_l, floor_l, "l")):
        if clipped[key]:
            ax.axhline(floor, color="0.6", lw=0.6)
            ax.annotate("round-off (0 drawn here)", (0.0, floor),
                        xycoords=("axes fraction", "data"), ha="left", va="bottom",
                        fontsize=7, color="0.45", xytext=(2, 1), textcoords="offset points")
        ax.set_xlabel("iteration")
        ax.xaxis.get_major_locator().set_params(integer=True)
    ax_x.set_ylabel(r"$|x_{max} - x_s|$ (m)")
    ax_l.set_ylabel(r"$|\lambda - \lambda_{ref}|$ (–)")
    _panel_label(ax_x, "(a) turning-point error")
    _panel_label(ax_l, f"(b) bore-scale error; ref = {ref_label}")
    ax_l.legend(loc="upper right", ncols=1)
    fig.suptitle(rf"every method from $\lambda_0$ = {comparison.lam0:g}, "
                 rf"$x_s$ = {p.x_s * 1e3:g} mm", fontsize=8)
    return _save(fig, path, fmt)


# -- the paper's Fig. 2 ----------------------------------------------------------
@_styled
def fig2_figure(p: EngineParams, path, fmt: str | None = None,
                runs: Sequence[SolveResult] | None = None, lam0s: Sequence[float] = (1.0, 2.0),
                title: str | None = None) -> Path:
    """The paper's Fig. 2: max x and bore scale against iteration of its heuristic (Eqs. 6-8).

    Panel (a) from ``lam0 = 1``, (b) from ``lam0 = 2`` (columns); top row
    ``x_max`` (mm) with the target ``x_s``, bottom row ``lam`` with the
    closed-form ``lam*`` and the paper's 1.461.

    Parameters
    ----------
    p : EngineParams
    path : str or Path
    fmt : {"png", "pdf", "svg"}, optional
    runs : sequence of SolveResult, optional
        Heuristic runs to draw (one per column); default
        ``solve(p, "heuristic", lam0)`` for each of ``lam0s``.
    lam0s : sequence of float
        Starts when ``runs`` is not given.
    title : str, optional
        Figure title (e.g. the preset name).
    """
    if runs is None:
        from .solvers import solve
        runs = [solve(p, "heuristic", lam0=l0) for l0 in lam0s]
    lam_star = _lam_star_or_nan(p)
    fig = _new_figure(DOUBLE_IN, 3.6)
    axes = fig.subplots(2, len(runs), sharex="col", sharey="row", squeeze=False)
    letters = "abcdefgh"
    for j, r in enumerate(runs):
        ax_x, ax_l = axes[0, j], axes[1, j]
        k = np.arange(len(r.history))
        lam = np.array([h.lam for h in r.history])
        xm = np.array([h.x_max for h in r.history])
        ax_x.axhline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--", label=r"$x_s$")
        ax_x.plot(k, xm * 1e3, color=_COLORS[0], marker="o", label=r"max $x$")
        if math.isfinite(lam_star):
            ax_l.axhline(lam_star, color="0.35", lw=0.8, ls="--",
                         label=rf"$\lambda^*$ = {lam_star:.4f} (closed form)")
        ax_l.axhline(PAPER_LAM, color=_COLORS[1], lw=0.8, ls=":",
                     label=f"paper: {PAPER_LAM}")
        ax_l.plot(k, lam, color=_COLORS[2], marker="s", label=r"bore scale $\lambda$")
        _panel_label(ax_x, f"({letters[j]}) initial bore scale {r.lam0:g}: "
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
    return _save(fig, path, fmt)


# -- the paper's Fig. 3 ------------------------------------------------------------
def _dense_stroke(p: EngineParams, lam: float, sim: SimResult | None = None,
                  n_grid: int = 256) -> SimResult:
    if sim is not None:
        return sim
    return simulate(p, lam, options=SimOptions(n_grid=n_grid))


@_styled
def fig3_figure(p: EngineParams, lam: float, path, fmt: str | None = None,
                sim: SimResult | None = None, title: str | None = None) -> Path:
    """The paper's Fig. 3: position and velocity against time at the optimum ``lam``.

    Two stacked panels sharing the time axis, 3.5 in wide. ``sim`` is the
    stroke to draw (default: ``simulate(p, lam)`` on a fine output grid).
    """
    s = _dense_stroke(p, lam, sim)
    fig = _new_figure(COLUMN_IN, 3.6)
    ax_x, ax_v = fig.subplots(2, 1, sharex=True)
    t = s.t * 1e3
    ax_x.axhline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--", label=r"$x_s$")
    ax_x.plot(t, s.x * 1e3, color=_COLORS[0], label="position")
    ax_v.plot(t, s.v, color=_COLORS[1], label="velocity")
    for ax in (ax_x, ax_v):
        ax.axvline(s.t_turn * 1e3, color="0.6", lw=0.6)
    ax_x.set_ylabel(r"position $x$ (mm)")
    ax_v.set_ylabel(r"velocity $v$ (m/s)")
    ax_v.set_xlabel(r"time $t$ (ms)")
    ax_x.legend(loc="lower right")
    _panel_label(ax_x, rf"$\lambda$ = {s.lam:.6g}: $x_{{max}}$ = {s.x_max * 1e3:.4f} mm "
                       rf"at $t$ = {s.t_turn * 1e3:.3f} ms", bold=False)
    if title:
        fig.suptitle(title, fontsize=8)
    return _save(fig, path, fmt)


# -- one stroke (simulate --plot) ------------------------------------------------------
_TERM_LABELS = {"left": "left gas", "kick": "kickback gas", "heat": "heat term H",
                "friction": "friction", "load": "generator load"}


@_styled
def stroke_figure(p: EngineParams, sim: SimResult | float, path, fmt: str | None = None
                  ) -> Path:
    """One stroke: x(t), v(t), the phase portrait v(x), pressures and force terms along x.

    Parameters
    ----------
    p : EngineParams
    sim : SimResult or float
        The stroke (from :func:`~linear_engine.stroke.simulate`), or a bore
        scale ``lam`` to simulate on a fine output grid.
    path : str or Path
    fmt : {"png", "pdf", "svg"}, optional

    The pressures and forces are :func:`linear_engine.model.pressure_left`,
    :func:`~linear_engine.model.pressure_kick` and
    :func:`~linear_engine.model.force_terms` evaluated on the trajectory.
    Force terms that vanish all along the stroke (e.g. no friction) are left out.
    """
    s = sim if isinstance(sim, SimResult) else _dense_stroke(p, float(sim))
    lam = s.lam
    fig = _new_figure(DOUBLE_IN, 4.6)
    gs = fig.add_gridspec(2, 6)
    ax_xt, ax_vt, ax_ph = (fig.add_subplot(gs[0, 2 * i:2 * i + 2]) for i in range(3))
    ax_p, ax_f = fig.add_subplot(gs[1, 0:3]), fig.add_subplot(gs[1, 3:6])
    t_ms, x_mm = s.t * 1e3, s.x * 1e3

    ax_xt.axhline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--", label=r"$x_s$")
    mk = "o" if s.x.size < 2 else None           # a piston at rest is one point
    ax_xt.plot(t_ms, x_mm, color=_COLORS[0], marker=mk)
    ax_xt.set(xlabel=r"time $t$ (ms)", ylabel=r"position $x$ (mm)")
    ax_xt.legend(loc="lower right")
    ax_vt.plot(t_ms, s.v, color=_COLORS[1], marker=mk)
    ax_vt.set(xlabel=r"time $t$ (ms)", ylabel=r"velocity $v$ (m/s)")
    ax_ph.plot(x_mm, s.v, color=_COLORS[2], marker=mk)
    ax_ph.axvline(p.x_s * 1e3, color="0.35", lw=0.8, ls="--")
    ax_ph.set(xlabel=r"position $x$ (mm)", ylabel=r"velocity $v$ (m/s)")
    _panel_label(ax_xt, "(a) position")
    _panel_label(ax_vt, "(b) velocity")
    _panel_label(ax_ph, "(c) phase portrait")

    x = np.asarray(s.x, dtype=float)
    v = np.asarray(s.v, dtype=float)
    at_rest = x.size < 2
    if at_rest:        # no stroke: show the forces that hold the piston, over [x0, x_s] at v = 0
        x = np.linspace(p.x0, p.x_s, 200)
        v = np.zeros_like(x)
    x_mm = x * 1e3
    pl = np.broadcast_to(model.pressure_left(p, x), x.shape)
    pr = np.broadcast_to(model.pressure_kick(p, x), x.shape)
    ax_p.semilogy(x_mm, pl / 1e5, color=_COLORS[0], label=r"left cylinder $P_l$")
    ax_p.semilogy(x_mm, pr / 1e5, color=_COLORS[1], ls="--", label=r"kickback $P_r$")
    terms = model.force_terms(p, x, v, lam)
    net = np.zeros_like(x)
    for i, (name, val) in enumerate(terms.items()):
        val = np.broadcast_to(np.asarray(val, dtype=float), x.shape)
        net = net + val
        if np.any(val != 0):
            ax_f.plot(x_mm, val / 1e3, color=_COLORS[i], ls=_DASHES[i + 1],
                      label=_TERM_LABELS.get(name, name))
    ax_f.plot(x_mm, net / 1e3, color="k", lw=1.6, label="net force")
    ax_f.axhline(0.0, color="0.5", lw=0.5)
    ax_p.set(xlabel=r"position $x$ (mm)", ylabel="pressure (bar)")
    _plain_log_ticks(ax_p.yaxis)
    ax_f.set(xlabel=r"position $x$ (mm)", ylabel="force along +x (kN)")
    ax_p.legend(loc="upper center")
    ax_f.legend(loc="lower left" if at_rest else "upper right", ncols=2)
    _panel_label(ax_p, "(d) cylinder pressures")
    _panel_label(ax_f, rf"(e) force terms at $\lambda$ = {lam:.6g}"
                       + (r", at rest ($v$ = 0)" if at_rest else ""))
    moves = "" if s.moves else " (the piston does not move: net force at x0 <= 0)"
    fig.suptitle(rf"one stroke at $\lambda$ = {lam:.6g}: $x_{{max}}$ = {s.x_max * 1e3:.4f} mm, "
                 rf"$t_{{turn}}$ = {s.t_turn * 1e3:.3f} ms{moves}", fontsize=8)
    return _save(fig, path, fmt)


# -- lam*(x_m) ---------------------------------------------------------------------------
def lam_star_curves(eq3: EngineParams, bdc: EngineParams, x_m_max: float = 0.06,
                    n: int = 200) -> dict:
    """``lam*`` against ``x_m`` over ``(x_s, x_m_max]`` for the three readings (closed form).

    Returns
    -------
    dict
        ``x_m`` (m) and one array per reading: ``"eq3, x0 = -x_s"``,
        ``"eq3, x0 = 0"`` (``eq3`` with ``x0 = 0``) and ``"bdc"``
        (``bdc`` as given: ``p_l_at = +x_s``).
    """
    x_s = eq3.x_s
    # Dense near x_s, where the curves are steep.
    x_m = x_s + np.geomspace(1e-4 * (x_m_max - x_s), x_m_max - x_s, n)
    cases = {"eq3, x0 = -x_s": (eq3, {}), "eq3, x0 = 0": (eq3, {"x0": 0.0}), "bdc": (bdc, {})}
    out = {"x_m": x_m}
    for name, (base, extra) in cases.items():
        out[name] = np.array([reference.lam_star(base.replace(x_m=float(xm), **extra))
                              for xm in x_m])
    return out


@_styled
def lam_star_figure(path, fmt: str | None = None, eq3: EngineParams | None = None,
                    bdc: EngineParams | None = None, x_m_max: float = 0.06) -> Path:
    """``lam*(x_m)``: the printed Eq. 3 (x0 = -x_s and x0 = 0) and the p_l_at = +x_s reading.

    Marks the bound ``sqrt(p_l/p_r)`` of the printed Eq. 3, the paper's
    1.461 and the two presets' ``x_m``; the top axis is the compression
    ratio ``(x_m + x_s) / (x_m - x_s)``. Defaults: the presets ``paper-eq3``
    and ``paper-bdc``.
    """
    eq3 = eq3 or EngineParams.from_preset("paper-eq3")
    bdc = bdc or EngineParams.from_preset("paper-bdc")
    c = lam_star_curves(eq3, bdc, x_m_max)
    fig = _new_figure(COLUMN_IN, 3.0)
    ax = fig.subplots()
    xm_mm = c["x_m"] * 1e3
    labels = {"eq3, x0 = -x_s": r"Eq. 3 as printed, $x_0 = -x_s$",
              "eq3, x0 = 0": r"Eq. 3 as printed, $x_0 = 0$",
              "bdc": r"$p_l$ at $x = +x_s$, $x_0 = -x_s$"}
    for i, (key, label) in enumerate(labels.items()):
        ax.plot(xm_mm, c[key], color=_COLORS[i], ls=_DASHES[i], label=label)
    ax.axhline(eq3.lam_bound, color="0.3", lw=0.8, ls=(0, (5, 2)))
    ax.annotate(rf"bound $\sqrt{{p_l/p_r}}$ = {eq3.lam_bound:.4f}", (xm_mm[-1], eq3.lam_bound),
                ha="right", va="top", fontsize=7, color="0.3", xytext=(0, -2),
                textcoords="offset points")
    ax.axhline(PAPER_LAM, color=_COLORS[4], lw=0.8, ls=":")
    ax.annotate(f"paper: {PAPER_LAM}", (xm_mm[-1], PAPER_LAM), ha="right", va="bottom",
                fontsize=7, color="0.2", xytext=(0, 1), textcoords="offset points")
    for base, key, mk in ((eq3, "eq3, x0 = -x_s", "o"), (bdc, "bdc", "s")):
        ax.plot(base.x_m * 1e3, reference.lam_star(base), marker=mk, color=_COLORS[
            list(labels).index(key)], ls="none", ms=5, mfc="white", zorder=5)
    ax.plot([], [], marker="o", color="0.3", ls="none", mfc="white",
            label="presets paper-eq3, paper-bdc")
    ax.set_xlim(eq3.x_s * 1e3, x_m_max * 1e3)
    ax.set_ylim(0.0, 1.62)
    ax.set_xlabel(r"maximum half-stroke $x_m$ (mm)")
    ax.set_ylabel(r"$\lambda^*$ with $x_{max} = x_s$ (–)")
    ax.legend(loc="lower right")
    x_s_mm = eq3.x_s * 1e3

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
    return _save(fig, path, fmt)


def _lam_star_or_nan(p: EngineParams) -> float:
    try:
        return reference.lam_star(p)
    except ValueError:
        return math.nan


# -- sweeps: maps of lam* and power over operating points ----------------------------------
#: Units of the parameter keys (EngineParams), for axis labels.
PARAM_UNITS = {"b_l": "m", "p_l": "Pa", "p_r": "Pa", "q_in": "J", "x_s": "m", "n": "–",
               "x_m": "m", "m_s": "kg", "x0": "m", "p_l_at": "m", "p_r_at": "m", "f_f": "N",
               "c_e": "N s/m", "lam_min": "–", "lam_max": "–"}
_QUANTITIES = {"lam": (r"$\lambda^*$", r"bore scale $\lambda^*$ with $x_{max} = x_s$", "–"),
               "power": ("mean power", "mean electrical power over the stroke", "W"),
               "energy_out": ("energy per stroke", "electrical energy per stroke", "J"),
               "frequency": ("frequency", r"estimated frequency $1/(2 t_{turn})$", "Hz")}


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


def _param_label(key: str) -> str:
    return f"{key} ({PARAM_UNITS.get(key, '–')})"


@_styled
def sweep_map_figure(rows: Sequence[dict], grid: dict, quantity: str, path,
                     fmt: str | None = None, title: str | None = None) -> Path:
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
    quantity : {"lam", "power", "energy_out", "frequency"}
    path : str or Path
    fmt : {"png", "pdf", "svg"}, optional
    title : str, optional
    """
    from matplotlib.ticker import MaxNLocator

    if quantity not in _QUANTITIES:
        raise ParameterError("quantity", quantity, f"must be one of {', '.join(_QUANTITIES)}")
    sl = sweep_slice(rows, grid)
    short, name, unit = _QUANTITIES[quantity]
    z = _values(sl["rows"], quantity)
    bad = np.array([r is not None and not r["converged"] for r in sl["rows"].ravel()]
                   ).reshape(z.shape)
    finite = z[np.isfinite(z)]
    label = f"{short} ({unit})"
    if len(sl["keys"]) == 2:
        fig = _new_figure(COLUMN_IN + 0.6, 3.0)
        ax = fig.subplots()
        (kx, ky), (vx, vy) = sl["keys"], sl["axes"]
        zz = np.ma.masked_invalid(z.T)                      # rows: y, columns: x
        ok = np.isfinite(z)
        cells = ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]   # a contourable cell
        if cells.any() and finite.max() > finite.min():
            levels = MaxNLocator(nbins=12).tick_values(finite.min(), finite.max())
            cf = ax.contourf(vx, vy, zz, levels=levels, cmap="viridis")
            cs = ax.contour(vx, vy, zz, levels=levels[::2], colors="k", linewidths=0.4)
            ax.clabel(cs, fontsize=6, fmt="%.4g")
        else:                                                # nothing to contour
            cf = ax.pcolormesh(vx, vy, zz, cmap="viridis", shading="nearest")
        fig.colorbar(cf, ax=ax, label=label)
        if bad.any():
            gx, gy = np.meshgrid(vx, vy, indexing="ij")
            ax.plot(gx[bad], gy[bad], ls="none", marker="x", color=_COLORS[1], ms=4,
                    label=f"not converged ({int(bad.sum())} points; see the CSV's message)")
            fig.legend(loc="outside lower center")
        ax.set_xlabel(_param_label(kx))
        ax.set_ylabel(_param_label(ky))
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
        what = f"{kx} and {ky}"
    else:
        fig = _new_figure(COLUMN_IN, 2.6)
        ax = fig.subplots()
        (kx,), (vx,) = sl["keys"], sl["axes"]
        ax.plot(vx, z, color=_COLORS[0], marker="o")
        if bad.any():
            ax.plot(vx[bad], np.zeros(int(bad.sum())), ls="none", marker="x",
                    color=_COLORS[1], ms=5, transform=ax.get_xaxis_transform(),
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
    return _save(fig, path, fmt)


def sweep_figures(table: Sequence[dict], p: EngineParams, folder, fmt: str = "png"
                  ) -> tuple[list[Path], str | None]:
    """The figures of a sweep into ``folder``: ``sweep_lam.<fmt>``, and ``sweep_power.<fmt>``
    when there is a generator load (``c_e > 0`` in ``p`` or in the grid).

    ``table`` is a :class:`~linear_engine.sweep.SweepTable` (its ``grid``).
    Returns the paths and the note of :func:`sweep_slice` (None when
    nothing was held fixed).
    """
    grid = table.grid
    folder = Path(folder)
    loaded = p.c_e > 0 or any(v > 0 for v in grid.get("c_e", ()))
    paths = [sweep_map_figure(table, grid, q, folder / f"sweep_{q}", fmt)
             for q in (("lam", "power") if loaded else ("lam",))]
    return paths, sweep_slice(table, grid)["note"]
