"""Reproduce the paper's figures and compare its numbers with this project's.

The same as ``linear-engine reproduce --out OUT_DIR``: the paper's heuristic
(its Eqs. 6-8) from lam0 = 1 and 2 on both presets (``paper-eq3``: Eq. 3 as
printed; ``paper-bdc``: p_l read at x = +x_s), Figs. 2 (a, b) and 3 of each,
the lam*(x_m) figure, and ``OUT_DIR/report.md`` with the table paper against
project.

Usage::

    python reproduce_paper.py [OUT_DIR] [FORMAT]      # defaults: paper-figures, png

Copy this file to start your own study; the pieces are in
``linear_engine.plotting`` (one function per figure) and ``linear_engine.solve``.
"""
import sys

from linear_engine.reproduction import reproduce

out_dir = sys.argv[1] if len(sys.argv) > 1 else "paper-figures"
fmt = sys.argv[2] if len(sys.argv) > 2 else "png"

res = reproduce(out_dir, fmt)

print(f"paper: lam = {res['paper']['lam']}, kickback bore {res['paper']['bore_m'] * 1e3:.4g} mm")
for name, d in res["presets"].items():
    print(f"{name}: closed-form lam* = {d['lam_star']:.12f}")
    for r in d["runs"]:
        print(f"  heuristic from lam0 = {r['lam0']:g}: lam = {r['lam']:.12f}, "
              f"{r['iterations']} iterations, converged: {r['converged']}")
for path in res["paths"].values():
    print(f"wrote {path}")
