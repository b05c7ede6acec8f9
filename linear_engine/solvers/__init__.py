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
import time

from ..params import EngineParams, ParameterError, check_positive
from ..results import SolveResult
from ..limits import IntegrationError, check_resolvable
from ..stroke import SimOptions, simulate
from ..xmax import XmaxEvaluator
from .base import Outcome, Problem

__all__ = ["METHODS", "solve", "options_of"]

METHODS = ("heuristic", "newton", "newton-fd", "secant", "illinois", "halley", "ipopt", "shooting", "collocation", "scipy", "analytic")
_MODULE = {"scipy": "scipy_baseline", "newton-fd": "newton_fd"}

_TRY_INTEGRATOR = ("try other integrator options (sim_options; --sim on the command line; "
                   "e.g. a larger max_num_steps) "
                   "or a narrower [lam_min, lam_max]")

#: Default tolerance on |x_max - x_s|, m: ~10x the simulator's accuracy.
DEFAULT_TOL = 1e-12


def _module(method: str):
    if method not in METHODS:
        raise ParameterError("method", method, f"must be one of {', '.join(METHODS)}")
    return importlib.import_module(f".{_MODULE.get(method, method)}", __name__)


def options_of(method: str) -> type:
    """The frozen ``Options`` dataclass of ``method``: its fields are the method's options."""
    return _module(method).Options


def check_inputs(p: EngineParams, method: str, lam0, tol, options: dict):
    """Validate ``solve``'s arguments; return the method's ``Options``.

    Raises
    ------
    ParameterError
        Naming the method, ``lam0``, ``tol`` or the option that breaks a rule.
    """
    mod = _module(method)
    check_positive("lam0", lam0)
    check_positive("tol", tol)
    if not p.lam_min <= lam0 <= p.lam_max:
        raise ParameterError("lam0", lam0, f"must satisfy lam_min <= lam0 <= lam_max "
                             f"(lam_min = {p.lam_min!r}, lam_max = {p.lam_max!r})")
    valid = [f.name for f in dataclasses.fields(mod.Options)]
    for key in options:
        if key not in valid:
            raise ParameterError(key, options[key], f"unknown option of method {method!r}; "
                                 f"valid: {', '.join(valid) or 'none'}")
    return mod.Options(**options)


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
        For a tol near simulate's own accuracy the re-check is repeated at
        10x tighter integrator tolerances (one more stroke, counted in
        ``n_sim`` and in ``info["n_check"]``; ``info["x_max_check"]``) and must hold there too.

    Raises
    ------
    ParameterError
        On an unknown method or option, a bad ``lam0``/``tol``/option value, or
        ``x0`` or ``x_s`` too near a head to be simulated
        (:func:`~linear_engine.stroke.check_resolvable`).
    """
    mod, opts = _module(method), check_inputs(p, method, lam0, tol, options)
    check_resolvable(p, target=True)
    prob = Problem(p, float(lam0), float(tol), XmaxEvaluator(p, sim_options))

    t0 = time.perf_counter()
    try:
        out = mod.run(prob, opts)
    except IntegrationError as exc:
        # A stroke into the head or a creeping one already says what to try.
        out = Outcome(exc.lam, 0, failure=str(exc) if exc.x_limit is not None else
                      f"{exc}; {_TRY_INTEGRATOR}")
    except RuntimeError as exc:      # a CasADi solver that raised
        out = Outcome(math.nan, 0, failure=f"{method} raised: {str(exc).splitlines()[-1]}")
    return _finish(method, prob, out, t0)


def _finish(method: str, prob: Problem, out: Outcome, t0: float) -> SolveResult:
    p, ev = prob.p, prob.ev
    lam, failure = out.lam, out.failure
    x_max = t_turn = energy = math.nan
    converged = False
    inside = math.isfinite(lam) and p.lam_min <= lam <= p.lam_max
    unresolved, checks = None, 0
    info = dict(out.info)
    if inside:
        try:
            s = ev(lam)
            x_max, t_turn, energy = s.x_max, s.t_turn, s.energy_out
            converged = abs(x_max - p.x_s) <= prob.tol
        except IntegrationError as exc:
            failure = failure or f"re-check failed: {exc}"
        if converged:
            unresolved, checks = _resolves_tol(prob, lam, x_max, info)
            info["n_check"] = checks
            converged = unresolved is None
    elif math.isfinite(lam):
        failure = failure or f"lam = {lam!r} left [lam_min, lam_max] = [{p.lam_min}, {p.lam_max}]"
    if converged:
        message = "converged: |x_max - x_s| <= tol (checked with simulate)"
        if failure:
            message += f"; the method itself reported: {failure}"
    elif unresolved is not None:
        message = "not converged: " + unresolved
    else:
        message = _diagnose(prob, failure, x_max)
    elapsed = time.perf_counter() - t0
    return SolveResult(method=method, lam=float(lam), x_max=float(x_max),
                       residual=float(x_max - p.x_s), converged=converged,
                       iterations=out.iterations, n_sim=ev.n_sim + out.n_sim_extra + checks,
                       time_s=elapsed, message=message, history=tuple(out.history),
                       lam0=prob.lam0, tol=prob.tol, t_turn=float(t_turn),
                       energy_out=float(energy), info=info)


#: A tol below this many times simulate's rtol * x_m is checked at tighter
#: tolerances: simulate's own error in x_max is ~rtol x_m on the presets but
#: measured up to 100 rtol x_m (1.4e-11 m at rtol 1e-12) with the start near
#: the left head, where "converged" at tol = 1e-12 m was then not true.
_VERIFY_BELOW = 1e3


def _resolves_tol(prob: Problem, lam: float, x_max: float, info: dict
                  ) -> tuple[str | None, int]:
    """``(None, strokes)`` if ``|x_max - x_s| <= tol`` also holds at 10x tighter
    integrator tolerances (one more stroke, without sensitivities), else
    ``(why not, strokes)``. Skipped for a tol far above simulate's error.
    """
    p, opts = prob.p, prob.ev.options
    if prob.tol >= _VERIFY_BELOW * opts.rtol * p.x_m:
        return None, 0
    fine = dataclasses.replace(opts, rtol=opts.rtol / 10, atol=opts.atol / 10,
                               sensitivities=False)
    try:
        x_fine = simulate(p, lam, options=fine).x_max
    except IntegrationError as exc:
        return (f"|x_max - x_s| <= tol = {prob.tol:g} m could not be confirmed at 10x tighter "
                f"integrator tolerances ({exc}); loosen tol"), 1
    info["x_max_check"], info["x_max_check_rtol"] = x_fine, fine.rtol
    if abs(x_fine - p.x_s) <= prob.tol:
        return None, 1
    return (f"at lam = {lam!r} simulate's x_max moves by {abs(x_fine - x_max):.2g} m when its "
            f"tolerances tighten 10x (rtol {opts.rtol:g} -> {fine.rtol:g}), more than "
            f"tol = {prob.tol:g} m allows: |x_max - x_s| = {abs(x_fine - p.x_s):.2g} m there; "
            "loosen tol (or tighten sim_options)"), 1


def _diagnose(prob: Problem, failure: str | None, x_max: float) -> str:
    """Why there is no converged answer, and what to try (may integrate the bounds)."""
    p = prob.p
    head = "not converged: "
    try:
        # A bound whose stroke reaches the kickback head counts as x_max = x_m,
        # an overdamped one as its rest point (Problem.x_max): that still
        # tells where the root is.
        (lo_x, lo), (hi_x, hi) = prob.x_max(p.lam_min), prob.x_max(p.lam_max)
    except IntegrationError as exc:
        text = head + (f"{failure}; " if failure else "") + f"integration failed at a bound: {exc}"
        return text if exc.x_limit is not None or _TRY_INTEGRATOR in text else \
            f"{text}; {_TRY_INTEGRATOR}"
    own = f" (the method reported: {failure})" if failure else ""

    def gives(x, s):
        if s is not None:
            return f"x_max = {x:.6g} m"
        return "a stroke into the kickback head" if x == p.x_m else \
            f"a stroke that creeps to x = {x:.6g} m without turning"
    if lo is not None and not lo.moves:
        cause = (f"flat branch: the piston does not move right for any lam in "
                 f"[{p.lam_min}, {p.lam_max}] (net force at x0 <= 0 even at lam_min); "
                 "lower lam_min, or raise p_l or q_in")
    elif lo_x < p.x_s:
        cause = (f"root outside bounds: even lam_min = {p.lam_min} gives {gives(lo_x, lo)} "
                 f"< x_s = {p.x_s} m; lower lam_min")
    elif hi_x > p.x_s:
        cause = (f"root outside bounds: even lam_max = {p.lam_max} gives {gives(hi_x, hi)} "
                 f"> x_s = {p.x_s} m; raise lam_max")
    else:
        return head + (failure or f"|x_max - x_s| = {abs(x_max - p.x_s):.3g} m > tol = "
                       f"{prob.tol:g} m") + (
            "; the root lies inside the bounds: try more iterations (max_iter), "
            "a start lam0 nearer the root, a looser tol, or method='newton'")
    return head + cause + own
