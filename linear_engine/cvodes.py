"""The CVODES options and failure flags shared by every CasADi integrator of a stroke."""
from __future__ import annotations

import re

__all__ = ["options", "flag"]

_CV_FLAG = re.compile(r"CV_[A-Z_]+")


def options(sim_options) -> dict:
    """``casadi.integrator`` options for CVODES from a :class:`~linear_engine.stroke.SimOptions`."""
    opts = sim_options
    cv = {"abstol": opts.atol, "reltol": opts.rtol, "max_num_steps": opts.max_num_steps,
          "linear_multistep_method": opts.method,
          "nonlinear_solver_iteration": "functional" if opts.method == "adams" else "newton",
          # failures reach the user as IntegrationError (or a result), not as CVODES chatter
          "disable_internal_warnings": True, "show_eval_warnings": False}
    if opts.method == "adams":
        # Adams up to order 8, not CVODES's 12: near a head (a start close to
        # -x_m, a stiff wall) the high orders' error estimates let x_max stray:
        # over 2400 random parameter sets the largest error against the closed
        # form fell from 1.5e-10 m to 3.8e-11 m (99th percentile 5.9e-12 ->
        # 4.9e-12 m), at the same cost on the presets.
        cv["max_order"] = 8
    return cv


def flag(exc: Exception) -> str:
    """CVODES's return flag (``CV_TOO_MUCH_WORK``, ...) in a CasADi error, else its last line."""
    m = _CV_FLAG.search(str(exc))
    return m.group(0) if m else str(exc).splitlines()[-1]
