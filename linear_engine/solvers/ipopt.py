"""IPOPT (CasADi ``nlpsol``) on ``r(lam) = x_max(lam) - x_s`` with
``lam_min <= lam <= lam_max`` as simple bounds.

``x_max`` enters as the embeddable :func:`~linear_engine.xmax.xmax_function`
(every stroke counted in ``RootProblem.ev``); its derivative is the Callback's
Jacobian, from the stroke's sensitivity equations. The Callback has no
second derivatives, so IPOPT runs with a limited-memory (L-BFGS) Hessian.

Formulation. The feasibility problem

    min 0   s.t.   (x_max(lam) - x_s) / x_s = 0,   lam_min <= lam <= lam_max

With one unknown and one equality constraint, IPOPT's primal step is fixed by
the linearized constraint alone, ``J d = -g``: a Newton step on ``r`` (the
quasi-Newton Hessian only touches the multiplier), so it converges
quadratically near the root, and ``constr_viol_tol`` is exactly the
re-check's ``|x_max - x_s| <= tol``. The least-squares form
``min ((x_max - x_s)/x_s)^2`` leans on the L-BFGS Hessian instead (secant-
like at best), its stopping test is on the gradient ``2 r r'`` (so on ``|r|``
only through ``r'``), and a zero slope counts as success there.
Measured at tol 1e-12 m, strokes (n_sim) / wall time:

    start               feasibility       least squares
    eq3, lam0 = 1       4 / 12.5 ms       6 / 16.9 ms
    eq3, lam0 = 2       5 / 14.3 ms       9 / 24.0 ms
    bdc, lam0 = 1       6 / 14.9 ms      11 / 25.1 ms
    bdc, lam0 = 2       5 / 12.0 ms       7 / 15.5 ms
    lam0 = 0.5, 3.5     4-18 strokes      8-42 strokes   (eq3, bdc, x0 = 0, non-symmetric)

and on the flat branch (before the start was moved off it, see
:func:`flat_branch_start`) least squares returned ``Solve_Succeeded`` at a
useless stationary point, feasibility an honest failure. Hence feasibility.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca

from ..params import ParameterError
from ..xmax import xmax_function
from ..results import Cause
from .base import (Outcome, RootProblem, check_positive, check_int, flat_branch_start,
                   history_since)


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the IPOPT method.

    Attributes
    ----------
    max_iter : int
        IPOPT's iteration limit (each iteration at least one stroke).
    print_level : int
        IPOPT's ``print_level``, 0 (silent) to 12.
    tol : float or None
        IPOPT's overall (scaled NLP error) tolerance; default ``None`` derives
        it from ``solve``'s ``tol`` (the scaled residual ``tol / x_s``).
    """

    max_iter: int = 100
    print_level: int = 0
    tol: float | None = None

    def __post_init__(self):
        check_int("max_iter", self.max_iter)
        if isinstance(self.print_level, bool) or not isinstance(self.print_level, int) \
                or not 0 <= self.print_level <= 12:
            raise ParameterError("print_level", self.print_level, "must be an integer in 0..12")
        if self.tol is not None:
            check_positive("tol", self.tol)


def run(prob: RootProblem, opts: Options) -> Outcome:
    p, ev = prob.p, prob.ev
    f = xmax_function(p, evaluator=ev)
    lam = ca.MX.sym("lam")
    r = (f(lam) - p.x_s) / p.x_s                   # scaled residual, O(1) derivative
    rtol = prob.tol / p.x_s                        # what solve's re-check demands of |r|
    ip = {"print_level": opts.print_level, "sb": "yes", "max_iter": opts.max_iter,
          "hessian_approximation": "limited-memory",
          # The problem is already scaled: keep IPOPT from rescaling r.
          "nlp_scaling_method": "none",
          # |r| <= half the re-check's margin, so that round-off cannot tip it;
          # an "acceptable" stop must meet it too.
          "tol": opts.tol or rtol, "constr_viol_tol": 0.5 * rtol,
          "acceptable_constr_viol_tol": 0.5 * rtol}
    nlp = {"x": lam, "f": ca.MX(0), "g": r}
    solver = ca.nlpsol("ipopt_lam", "ipopt", nlp,
                       {"ipopt": ip, "print_time": False, "error_on_fail": False,
                        "show_eval_warnings": False})
    start, n_err = len(ev.log), len(ev.errors)     # the start's stroke (if any) is history too
    lam_start = flat_branch_start(prob)
    sol = solver(x0=lam_start, lbx=p.lam_min, ubx=p.lam_max, lbg=0.0, ubg=0.0)
    st = solver.stats()
    lam_out = float(sol["x"])
    if math.isfinite(lam_out):       # IPOPT relaxes bounds by ~1e-8: report inside them
        lam_out = min(max(lam_out, p.lam_min), p.lam_max)
    history = history_since(ev, start)
    status = st.get("return_status", "unknown")
    iters = int(st.get("iter_count", len(history)))
    failure = None
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        failure = f"IPOPT returned {status} after {iters} iterations"
    if len(ev.errors) > n_err:
        failure = (failure or "IPOPT met a failed stroke") + f"; first stroke error: {ev.errors[n_err]}"
    return Outcome(lam_out, iters, history, failure=failure,
                   cause=Cause.MAX_ITERATIONS if status == "Maximum_Iterations_Exceeded" else None,
                   info={"ipopt_iter_count": iters, "ipopt_status": status, "lam_start": lam_start})

