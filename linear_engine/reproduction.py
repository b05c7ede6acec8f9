"""Regenerate the paper's figures and a report that sets its numbers against this project's.

``reproduce(out_dir)`` runs the paper's heuristic (Eqs. 6-8) from its two
starts ``lam0 = 1`` and ``2`` on both presets (``paper-eq3``: Eq. 3 as
printed; ``paper-bdc``: ``p_l`` read at ``x = +x_s``), simulates the stroke
at the result, computes the closed-form ``lam*(x_m)`` curves, and hands
these results to the figures of :mod:`linear_engine.plotting` (Fig. 2 (a, b)
and Fig. 3 of each preset, the ``lam*(x_m)`` figure); then it writes
``report.md``. The folder, format, presets and parameters are checked before anything is
written.
Every number in the report is computed by the run, except the paper's own
``lam = 1.461`` (:data:`linear_engine.comparison.PAPER_LAM`) and the bore it
implies, ``PAPER_LAM * b_l``.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

from . import io, plotting, reference
from .comparison import PAPER_LAM
from .params import EngineParams, ParameterError
from .solvers import DEFAULT_TOL, options_of, solve
from .stroke import SimOptions, simulate

__all__ = ["reproduce", "PRESETS", "LAM0S"]

#: The presets reproduced, with what each one reads Eq. 3 as.
PRESETS = {"paper-eq3": "Eq. 3 as printed (p_l at x = 0)",
           "paper-bdc": "p_l at the left bottom dead centre x = +x_s"}
#: The paper's two starts of the heuristic (its Figs. 2 a and b).
LAM0S = (1.0, 2.0)
#: Output points of the stroke drawn in Fig. 3 (a smooth curve at 3.5 in).
FIG3_GRID = 256


def reproduce(out_dir: str | os.PathLike, fmt: str = "png", *, tol: float = DEFAULT_TOL,
              names: tuple | None = None, params_file: str | None = None,
              changes: dict | None = None) -> dict:
    """Write the paper's figures for both presets and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created if missing).
    fmt : {"png", "pdf", "svg"}
        Figure format.
    tol : float
        Stopping tolerance of the heuristic on ``|x_max - x_s|``, m (the
        paper gives no stopping rule).
    names : tuple of str, optional
        The presets to run (default both, ``paper-eq3`` and ``paper-bdc``).
    params_file, changes : optional
        A flat TOML file and ``{key: value}`` overrides applied over every
        preset (and to the ``lam*(x_m)`` curves), as ``--params``/``--set``.

    Returns
    -------
    dict
        ``out_dir``, ``format``, ``tol``; ``paper`` (``lam``, ``bore_m``,
        ``b_l``); ``presets``: per preset ``reading``, ``lam_star``,
        ``lam_bound``, ``bore_star_mm`` and ``runs`` (one per start: ``lam0``,
        ``lam``, ``bore_mm``, ``x_max``, ``residual``, ``iterations``,
        ``n_sim``, ``converged``, ``message``); ``s0`` (the heuristic's initial
        step); ``lam_star_xm`` (extremes of the
        curves); ``paths`` (figure and report paths, as str);
        ``all_converged``.

    Raises
    ------
    ParameterError
        Before anything is written: a folder that cannot be written, a format
        not in :data:`linear_engine.io.FORMATS`, an unknown preset, bad
        parameters.
    """
    out = io.check_folder("out_dir", out_dir)
    fmt = io.check_format(fmt)
    paths: dict[str, str] = {}
    presets: dict[str, dict] = {}
    b_l = None
    def params(name):
        p = EngineParams.from_preset(name)
        if params_file is not None:
            p = EngineParams.from_toml(params_file, base=p)
        return p.replace(**changes) if changes else p

    names = tuple(names or PRESETS)
    for name in names:
        if name not in PRESETS:
            raise ParameterError("preset", name, f"must be one of {', '.join(PRESETS)}")
    chosen = {name: params(name) for name in names}
    eq3, bdc = (params(n) for n in PRESETS)
    for name, p in chosen.items():
        reading = PRESETS[name]
        b_l = p.b_l if b_l is None else b_l
        runs = [solve(p, "heuristic", lam0=l0, tol=tol) for l0 in LAM0S]
        lam_star = reference.lam_star(p)
        stroke = simulate(p, runs[0].lam, options=SimOptions(n_grid=FIG3_GRID))
        title = f"{name}: {reading}"
        paths[f"fig2_{name}"] = str(plotting.fig2_figure(
            runs, p, out / f"fig2_{name}", fmt, lam_star=lam_star, title=f"Fig. 2, {title}"))
        paths[f"fig3_{name}"] = str(plotting.fig3_figure(
            stroke, p, out / f"fig3_{name}", fmt,
            title=rf"Fig. 3, {name}: the stroke at the heuristic's $\lambda$ from $\lambda_0$ = "
                  f"{LAM0S[0]:g}"))
        presets[name] = {
            "reading": reading, "lam_star": lam_star, "lam_bound": p.lam_bound,
            "bore_star_mm": lam_star * p.b_l * 1e3, "x_s": p.x_s, "x_m": p.x_m, "b_l": p.b_l,
            "runs": [{"lam0": r.lam0, "lam": r.lam, "bore_mm": r.lam * p.b_l * 1e3,
                      "x_max": r.x_max, "residual": r.residual, "iterations": r.iterations,
                      "n_sim": r.n_sim, "converged": r.converged,
                      "message": r.message} for r in runs],
        }
    curves = reference.lam_star_curves(eq3, bdc)
    paths["lam_star_xm"] = str(plotting.lam_star_figure(curves, out / "lam_star_xm", fmt))
    lam = curves["lam"]
    cr = (curves["x_m"] + eq3.x_s) / (curves["x_m"] - eq3.x_s)
    in_cr = (cr >= 3) & (cr <= 20)
    xm_stats = {
        "x_m_max": float(curves["x_m"][-1]),
        "eq3_max": float(max(lam["eq3, x0 = -x_s"].max(), lam["eq3, x0 = 0"].max())),
        "bdc_min_cr3_20": float(lam["bdc"][in_cr].min()),
        "bdc_max_cr3_20": float(lam["bdc"][in_cr].max()),
    }
    result = {
        "out_dir": str(out), "format": fmt, "tol": tol,
        "s0": options_of("heuristic")().s0,
        "paper": {"lam": PAPER_LAM, "bore_m": PAPER_LAM * b_l, "b_l": b_l},
        "presets": presets, "lam_star_xm": xm_stats, "paths": paths,
        "all_converged": all(r["converged"] for v in presets.values() for r in v["runs"]),
    }
    report = out / "report.md"
    text = _report(result, out)
    io.atomic_write(report, lambda fh: fh.write(text.encode("utf-8")))
    paths["report"] = str(report)
    return result


# -- report.md ------------------------------------------------------------------
def _lam(x: float) -> str:
    return f"{x:.13g}" if math.isfinite(x) else "nan"


def _figure_link(path: str, out: Path, alt: str) -> str:
    rel = os.path.relpath(path, out)
    return f"![{alt}]({rel})" if rel.endswith((".png", ".svg")) else f"[{alt}]({rel})"


def _report(res: dict, out: Path) -> str:
    paper, presets, tol = res["paper"], res["presets"], res["tol"]
    starts = [r["lam0"] for r in next(iter(presets.values()))["runs"]]
    s0 = res["s0"]
    L = ["# The paper against this project", "",
         "Tulus, Syahril & Ariffin, *Numerical Algorithm Development for Optimizing the Engine "
         "Stroke of Linear Generators*: the kickback bore scale `lam = b_r / b_l` found by the "
         "paper's heuristic (its Eqs. 6-8), here from the same two starts on both readings of "
         "its Eq. 3. Generated by `linear-engine reproduce`; every number below except the "
         "paper's own comes from this run.", "",
         "## Results", ""]
    head = (["source"] + [f"lam from lam0 = {l0:g}" for l0 in starts]
            + [f"kickback bore b_r = lam b_l (mm), from lam0 = {starts[0]:g}"]
            + [f"iterations from lam0 = {l0:g}" for l0 in starts] + ["closed-form lam*"])
    L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    L.append("| " + " | ".join(
        ["paper (Figs. 2 a, b)"] + [_lam(paper["lam"])] * len(starts)
        + [f"{paper['bore_m'] * 1e3:.6g}"] + ["not given"] * len(starts) + ["-"]) + " |")
    for name, d in presets.items():
        runs = d["runs"]
        L.append("| " + " | ".join(
            [f"{name}"] + [_lam(r["lam"]) for r in runs] + [f"{runs[0]['bore_mm']:.6g}"]
            + [str(r["iterations"]) for r in runs] + [_lam(d["lam_star"])]) + " |")
    L += ["",
          f"- The paper reports `lam -> {paper['lam']}` from both starts, a kickback bore of "
          f"`{paper['lam']} * b_l = {paper['bore_m']:.5g} m` with `b_l = {paper['b_l']:g} m` "
          f"(it writes {paper['bore_m']:.3f} m). It gives no iteration counts (its Fig. 2 shows "
          "the iterates without a number of steps or a stopping rule), so those cells read "
          "\"not given\".",
          f"- Iterations are the heuristic's steps until `|x_max - x_s| <= tol = {tol:g} m` "
          f"(a stopping rule the paper does not give), with initial step `s0 = {s0:g}` "
          "(the paper gives none; this project's default). Each step is one stroke.",
          "- The closed-form `lam*` is `linear_engine.reference.lam_star` (docs/reference.md).",
          ""]
    for name, d in presets.items():
        L += [f"### {name}: {d['reading']}", "",
              "| lam0 | lam | abs(lam - lam*) | x_max (mm) | abs(x_max - x_s) (m) | iterations | "
              "strokes | converged |", "|---|---|---|---|---|---|---|---|"]
        for r in d["runs"]:
            L.append(f"| {r['lam0']:g} | {_lam(r['lam'])} | {abs(r['lam'] - d['lam_star']):.2g} | "
                     f"{r['x_max'] * 1e3:.10g} | {abs(r['residual']):.2g} | {r['iterations']} | "
                     f"{r['n_sim']} | {'yes' if r['converged'] else 'NO'} |")
        L.append("")
    eq3 = presets.get("paper-eq3")
    st = res["lam_star_xm"]
    if eq3 is not None:
        L += ["## Why Eq. 3 as printed cannot give the paper's value", "",
              f"With `p_l` at `x = 0` (Eq. 3 as printed) `lam* < sqrt(p_l/p_r) = "
              f"{eq3['lam_bound']:.5g}` for every `x_m > x_s` and both `x0 = -x_s` and `x0 = 0` "
              f"(docs/reference.md, 'Why the printed Eq. 3 cannot give 1.461'); over `x_m` in `(x_s, {st['x_m_max']:g}]` m the largest "
              f"`lam*` of either is {st['eq3_max']:.5g}. Reading `p_l` at the left bottom dead "
              f"centre `x = +x_s` gives `lam*` between {st['bdc_min_cr3_20']:.4f} and "
              f"{st['bdc_max_cr3_20']:.4f} for compression ratios 3-20, and "
              f"{_lam(presets['paper-bdc']['lam_star'])} at the preset's `x_m = "
              f"{presets['paper-bdc']['x_m']:g} m`." if "paper-bdc" in presets else "", ""]
    L += ["## Figures", ""]
    for name in presets:
        L += [f"- Fig. 2 (a) from lam0 = {starts[0]:g}, (b) from lam0 = {starts[1]:g}, {name}: "
              + _figure_link(res["paths"][f"fig2_{name}"], out, f"Fig. 2 {name}"),
              f"- Fig. 3, position and velocity at the optimum, {name}: "
              + _figure_link(res["paths"][f"fig3_{name}"], out, f"Fig. 3 {name}")]
    L += ["- lam* against x_m for the three readings, with the bound and the paper's value: "
          + _figure_link(res["paths"]["lam_star_xm"], out, "lam* against x_m"), ""]
    return "\n".join(L)

