"""The CVODES options and failure flags shared by every CasADi integrator of a stroke."""
from __future__ import annotations

import re
import threading

import numpy as np

from .statuses import CVODES, cvodes_flag

__all__ = ["options", "flag", "reason", "Evaluator"]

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
        # -x_m, a stiff wall) the high orders' error estimates let x_max stray,
        # and the cap costs nothing on the presets
        # (docs/numerics.md, "What the integrator's settings give").
        cv["max_order"] = 8
    return cv


def flag(exc: Exception) -> str:
    """CVODES's return flag (``CV_TOO_MUCH_WORK``, ...) in a CasADi error, else its last line."""
    m = _CV_FLAG.search(str(exc))
    return m.group(0) if m else str(exc).splitlines()[-1]


def reason(exc: Exception, max_num_steps: int | None = None) -> str:
    """CVODES's flag in a CasADi error with what it means and what to try
    (:func:`linear_engine.statuses.cvodes_flag`): ``"CV_TOO_MUCH_ACC (CVODES could
    not meet ...; loosen rtol or atol ...)"``. With ``max_num_steps`` a
    ``CV_TOO_MUCH_WORK`` names the limit (``max_num_steps = 3``)."""
    name = flag(exc)
    if name not in CVODES and '"NONE"' in str(exc):     # a flag SUNDIALS does not name
        name = "NONE"
    if name not in CVODES:
        return cvodes_flag(str(exc))[1]
    code = CVODES[name]
    what = code.what
    if name == "CV_TOO_MUCH_WORK" and max_num_steps is not None:
        what = what.replace("its max_num_steps steps", f"its max_num_steps = {max_num_steps} "
                                                       "steps")
    return f"{name} ({what}; {code.fix})"


class Evaluator:
    """An integrator called through CasADi's buffer interface: NumPy arrays in and out.

    ``Evaluator(I)(x0, p)`` returns ``xf`` (and ``qf`` with ``quad=True``) as
    arrays of shape ``(rows, outputs)``, as ``I(x0=x0, p=p)`` would give them
    after conversion, without the conversions to and from ``DM`` (most of a
    short call's fixed cost; docs/numerics.md, "CasADi facts"). With ``names =
    ("i0", "i1")`` it calls a Function of two inputs and one output alike. The buffers
    are per thread; a CVODES failure raises the ``RuntimeError`` of a plain call.
    """

    def __init__(self, integrator, quad: bool = False, names: tuple = ("x0", "p")):
        self.integrator, self.quad, self.names = integrator, quad, names
        self._local = threading.local()

    def _buffers(self):
        I = self.integrator
        buf, run = I.buffer()
        x0, p = (np.zeros(I.nnz_in(n)) for n in self.names)
        buf.set_arg(I.index_in(self.names[0]), memoryview(x0))
        buf.set_arg(I.index_in(self.names[1]), memoryview(p))
        outs = []
        for name in ("xf", "qf") if self.quad else ("xf",) if "x0" in self.names else ("o0",):
            sp = I.sparsity_out(name)
            out = np.zeros((sp.size2(), sp.size1()))     # column-major: one row per output
            buf.set_res(I.index_out(name), memoryview(out))
            outs.append(out)
        self._local.b = b = (buf, run, x0, p, outs)
        return b

    def __call__(self, x0, p):
        b = getattr(self._local, "b", None) or self._buffers()
        _, run, a_x0, a_p, outs = b
        a_x0[:] = np.ravel(x0)
        a_p[:] = np.ravel(p)
        run()
        return [o.T.copy() for o in outs] if self.quad else outs[0].T.copy()
