"""One entry point, ``solve(p, method, lam0, tol, **options)``, for every method.

Each method lives in its own module with an ``Options`` frozen dataclass and
``run(problem, options) -> Outcome``. ``solve`` times the method, re-checks
its answer with ``simulate`` (never trusting a solver's own status), and on
failure finds the cause: a root outside ``[lam_min, lam_max]``, a piston
that moves for no ``lam`` in range, an integrator failure, or the method's
own limit.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import numbers
import time

from ..params import EngineParams, ParameterError
from ..result import SolveResult
from ..simulate import IntegrationError, SimOptions
from ..xmax import XmaxEvaluator
from .base import Outcome, Problem

__all__ = ["METHODS", "solve", "options_of"]

METHODS = ("heuristic", "newton", "ipopt", "shooting", "collocation", "scipy", "analytic")
_MODULE = {"scipy": "scipy_baseline"}

#: Default tolerance on |x_max - x_s|, m: ~10x the simulator's accuracy.
DEFAULT_TOL = 1e-12


def _module(method: str):
    if method not in METHODS:
        raise ParameterError("method", method, f"must be one of {', '.join(METHODS)}")
    return importlib.import_module(f".{_MODULE.get(method, method)}", __name__)


def options_of(method: str) -> type:
    """The frozen ``Options`` dataclass of ``method``: its fields are the method's options."""
    return _module(method).Options


def solve(p: EngineParams, method: str = "newton", lam0: float = 1.0, tol: float = DEFAULT_TOL,
          *, sim_options: SimOptions | None = None, **options) -> SolveResult:
    """Find ``lam`` with ``x_max(lam) = x_s`` by ``method``.

    Parameters
    ----------
    p : EngineParams
    method : str
        One of ``METHODS``.
    lam0 : float
        Start, dimensionless (ignored by ``analytic``).
    tol : float
        Tolerance on ``|x_max - x_s|``, m.
    sim_options : SimOptions, optional
        Integrator options of every stroke.
    **options
        Fields of the method's ``Options`` (see :func:`options_of`).

    Returns
    -------
    SolveResult
        ``converged`` is the re-check ``|x_max(lam) - x_s| <= tol`` with
        ``lam`` inside ``[lam_min, lam_max]``; ``message`` says why not.

    Raises
    ------
    ParameterError
        On an unknown method or option, or a bad ``lam0``/``tol``/option value.
    """
    mod = _module(method)
    for key, value in (("lam0", lam0), ("tol", tol)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                or not math.isfinite(value) or value <= 0:
            raise ParameterError(key, value, "must be a finite number > 0")
    if not p.lam_min <= lam0 <= p.lam_max:
        raise ParameterError("lam0", lam0, f"must satisfy lam_min <= lam0 <= lam_max "
                             f"(lam_min = {p.lam_min!r}, lam_max = {p.lam_max!r})")
    valid = [f.name for f in dataclasses.fields(mod.Options)]
    for key in options:
        if key not in valid:
            raise ParameterError(key, options[key], f"unknown option of method {method!r}; "
                                 f"valid: {', '.join(valid) or 'none'}")
    opts = mod.Options(**options)
    prob = Problem(p, float(lam0), float(tol), XmaxEvaluator(p, sim_options))

    t0 = time.perf_counter()
    try:
        out = mod.run(prob, opts)
    except IntegrationError as exc:
        out = Outcome(exc.lam, 0, failure=f"{exc}; try other integrator options "
                      "(sim_options) or a narrower [lam_min, lam_max]")
    except RuntimeError as exc:      # a CasADi solver that raised
        out = Outcome(math.nan, 0, failure=f"{method} raised: {str(exc).splitlines()[-1]}")
    return _finish(method, prob, out, t0)


def _finish(method: str, prob: Problem, out: Outcome, t0: float) -> SolveResult:
    p, ev = prob.p, prob.ev
    lam, failure = out.lam, out.failure
    x_max = t_turn = energy = math.nan
    converged = False
    inside = math.isfinite(lam) and p.lam_min <= lam <= p.lam_max
    if inside:
        try:
            s = ev(lam)
            x_max, t_turn, energy = s.x_max, s.t_turn, s.energy_out
            converged = abs(x_max - p.x_s) <= prob.tol
        except IntegrationError as exc:
            failure = failure or f"re-check failed: {exc}"
    elif math.isfinite(lam):
        failure = failure or f"lam = {lam!r} left [lam_min, lam_max] = [{p.lam_min}, {p.lam_max}]"
    if converged:
        message = "converged: |x_max - x_s| <= tol (checked with simulate)"
        if failure:
            message += f"; the method itself reported: {failure}"
    else:
        message = _diagnose(prob, failure, x_max)
    elapsed = time.perf_counter() - t0
    return SolveResult(method=method, lam=float(lam), x_max=float(x_max),
                       residual=float(x_max - p.x_s), converged=converged,
                       iterations=out.iterations, n_sim=ev.n_sim + out.n_sim_extra,
                       time_s=elapsed, message=message, history=tuple(out.history),
                       lam0=prob.lam0, tol=prob.tol, t_turn=float(t_turn),
                       energy_out=float(energy), info=dict(out.info))


def _diagnose(prob: Problem, failure: str | None, x_max: float) -> str:
    """Why there is no converged answer, and what to try (may integrate the bounds)."""
    p, ev = prob.p, prob.ev
    head = "not converged: "
    try:
        lo, hi = ev(p.lam_min), ev(p.lam_max)
    except IntegrationError as exc:
        return head + (failure or "") + f"; integration failed at a bound: {exc}"
    own = f" (the method reported: {failure})" if failure else ""
    if not lo.moves:
        cause = (f"flat branch: the piston does not move right for any lam in "
                 f"[{p.lam_min}, {p.lam_max}] (net force at x0 <= 0 even at lam_min); "
                 "lower lam_min, or raise p_l or q_in")
    elif lo.x_max < p.x_s:
        cause = (f"root outside bounds: even lam_min = {p.lam_min} gives x_max = "
                 f"{lo.x_max:.6g} m < x_s = {p.x_s} m; lower lam_min")
    elif hi.x_max > p.x_s:
        cause = (f"root outside bounds: even lam_max = {p.lam_max} gives x_max = "
                 f"{hi.x_max:.6g} m > x_s = {p.x_s} m; raise lam_max")
    else:
        return head + (failure or f"|x_max - x_s| = {abs(x_max - p.x_s):.3g} m > tol = "
                       f"{prob.tol:g} m") + (
            "; the root lies inside the bounds: try more iterations (max_iter), "
            "a start lam0 nearer the root, a looser tol, or method='newton'")
    return head + cause + own
