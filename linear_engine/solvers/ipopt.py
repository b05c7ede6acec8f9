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
only through ``r'``), and a zero slope counts as success there; it also
takes more strokes from most starts
(docs/numerics.md, "Steps and safeguards"), and on the flat branch it
returned ``Solve_Succeeded`` at a useless stationary point where
feasibility fails honestly. Hence feasibility.

The upper bound is ``min(lam_max, lam_f)`` (:func:`_upper_bound`): no root
lies on the flat branch beyond ``lam_f``, and its zero slope would leave
IPOPT without a direction.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca

from ..params import ParameterError
from ..xmax import xmax_function
from ..statuses import IPOPT_SUCCESS, ipopt_status
from .base import (Outcome, RootProblem, check_positive, check_int, flat_branch_start, flat_edge,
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


def _upper_bound(p) -> float:
    """``lam_max``, or the edge ``lam_f`` of the flat branch if that lies inside the bounds.

    Beyond ``lam_f`` the piston does not move (``x_max = x0 < x_s``, no root)
    and ``dx_max/dlam = 0``: a step there leaves IPOPT without a direction.
    From ``lam0 = 1`` a stroke near the head (slope ~0) gave a Newton step past
    ``lam_f``, and IPOPT crept back by its regularization alone until
    ``Maximum_Iterations_Exceeded``.
    """
    lam_f, _ = flat_edge(p)
    return lam_f if p.lam_min < lam_f < p.lam_max else p.lam_max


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
    lam_start, ubx = flat_branch_start(prob), _upper_bound(p)
    sol = solver(x0=lam_start, lbx=p.lam_min, ubx=ubx, lbg=0.0, ubg=0.0)
    st = solver.stats()
    lam_out = float(sol["x"])
    if math.isfinite(lam_out):       # IPOPT relaxes bounds by ~1e-8: report inside them
        lam_out = min(max(lam_out, p.lam_min), p.lam_max)
    history = history_since(ev, start)
    status = st.get("return_status", "unknown")
    iters = int(st.get("iter_count", len(history)))
    failure = cause = None
    if status not in IPOPT_SUCCESS:
        cause, failure = ipopt_status(status, f" after {iters} iterations")
    if len(ev.errors) > n_err:
        failure = (failure or "IPOPT met a failed stroke") + f"; first stroke error: {ev.errors[n_err]}"
    return Outcome(lam_out, iters, history, failure=failure,
                   cause=cause,
                   info={"ipopt_iter_count": iters, "ipopt_status": status, "lam_start": lam_start,
                         "ubx": ubx})

