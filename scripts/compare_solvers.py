"""Run every solver method on one problem and draw how each converges.

The same as ``linear-engine compare --plot OUT_DIR``: every method of
``linear_engine.METHODS`` starts from the same ``lam0``, the table of results
is printed, and ``OUT_DIR/convergence.png`` shows |x_max - x_s| and
|lam - lam*| against iteration, one line per method.

Usage::

    python compare_solvers.py [OUT_DIR] [PRESET]      # defaults: compare-out, paper-eq3

Copy this file to start your own study: change the parameters (``p``), the
start, the tolerance, or the methods and their options.
"""
import sys
from pathlib import Path

import linear_engine as le
from linear_engine.comparison import compare
from linear_engine.plotting import convergence_figure

out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "compare-out")
preset = sys.argv[2] if len(sys.argv) > 2 else "paper-eq3"

p = le.EngineParams.from_preset(preset)       # or le.EngineParams.from_toml("my.toml")
# p = p.replace(f_f=50.0)                     # e.g. add friction
# tol defaults to 1e-12 m, as in the command; per-method options as
# options={"heuristic": {"s0": 0.25}}
c = compare(p, lam0=1.0)

print(f"{preset}: closed-form lam* = {c.lam_ref:.13f}")
print(f"{'method':<12} {'lam':>16} {'|x_max - x_s| m':>16} {'iter':>5} {'n_sim':>6} converged")
for r in c.results:
    print(f"{r.method:<12} {r.lam:16.12f} {abs(r.residual):16.1e} {r.iterations:5d} {r.n_sim:6d} "
          f"{'yes' if r.converged else 'NO: ' + r.message}")

path = convergence_figure(c, p, out_dir / "convergence.png")
print(f"convergence figure: {path}")
