"""What the benchmark scripts share: the cases, their reference roots, the
command line, the machine description and the JSON writer.

Not part of the library: the scripts put their own folder on ``sys.path``
(Python does that for ``python benchmarks/<script>.py``) and import this.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

import linear_engine as le
from linear_engine.io import jsonable

#: Default output folder: ``benchmarks/out/`` next to this file (``out/`` is git-ignored).
DEFAULT_OUT = Path(__file__).resolve().parent / "out"

#: The starts of the paper (it runs its heuristic from both).
STARTS = (1.0, 2.0)

#: Tolerance on |x_max - x_s| (m) of every solve here: the library's default,
#: about 10x the simulator's accuracy; it puts |lam - lam*| below ~2e-11.
TOL = 1e-12


def cases(quick: bool = False) -> dict[str, le.EngineParams]:
    """The benchmark cases by name (``quick``: the two presets only)."""
    eq3 = le.EngineParams.from_preset("paper-eq3")
    out = {"paper-eq3": eq3, "paper-bdc": le.EngineParams.from_preset("paper-bdc")}
    if not quick:
        # x0 != -x_s and p_r_at != -x_s: off the symmetry of the presets (docs/numerics.md).
        out["non-symmetric"] = eq3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0)
        # A linear generator load: the closed form does not hold (it needs c_e = 0).
        out["generator-load"] = eq3.replace(c_e=40.0)
    return out


def case_note(name: str) -> str:
    return {"paper-eq3": "preset paper-eq3 (Eq. 3 as printed)",
            "paper-bdc": "preset paper-bdc (p_l at x = +x_s)",
            "non-symmetric": "paper-eq3 with x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0",
            "generator-load": "paper-eq3 with c_e = 40 N s/m"}.get(name, name)


def reference_root(p: le.EngineParams) -> dict:
    """``lam*`` and where it comes from.

    ``c_e = 0``: the closed form (``le.reference.lam_star``). Otherwise a
    tight SciPy solve (DOP853 at rtol 1e-13 with a v = 0 event, brentq to
    4 eps), cross-checked by Newton (from lam0 = 1) on the CVODES strokes at
    tol 1e-13 m; their difference is reported as the uncertainty of that
    reference.
    """
    if p.c_e == 0:
        return {"lam_star": float(le.reference.lam_star(p)), "source": "closed form",
                "uncertainty": 0.0}
    r = le.solve(p, "scipy", tol=1e-12, rtol=1e-13)
    check = le.solve(p, "newton", lam0=1.0, tol=1e-13)
    return {"lam_star": r.lam, "source": "scipy (DOP853 rtol 1e-13 + brentq)",
            "uncertainty": abs(check.lam - r.lam), "newton_check_lam": check.lam,
            "converged": bool(r.converged)}


def parser(description: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--quick", action="store_true",
                    help="few repeats and cases (what CI runs to keep the script working)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT,
                    help=f"output folder (default {DEFAULT_OUT})")
    return ap


def machine() -> dict:
    """The machine and versions the numbers were measured on."""
    import casadi
    import scipy
    return {"machine": platform.machine(), "nproc": os.cpu_count(),
            "system": f"{platform.system()} {platform.release()}",
            "processor": platform.processor() or None,
            "python": platform.python_version(), "casadi": casadi.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "linear_engine": le.__version__,
            "date": time.strftime("%Y-%m-%d %H:%M:%S %z")}


def machine_line(m: dict) -> str:
    return (f"machine: {m['machine']}, {m['nproc']} CPUs, {m['system']}; python {m['python']}, "
            f"casadi {m['casadi']}, numpy {m['numpy']}, scipy {m['scipy']}")


def write_json(out: Path, name: str, doc: dict) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    return path


def fmt_e(v, digits: int = 1) -> str:
    """``v`` in e-notation, ``-`` for None/nan."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}e}"


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
