"""One entry point, ``solve(p, method, lam0, tol, **options)``, for every method.

Each method lives in its own module with an ``Options`` frozen dataclass and
``run(problem, options) -> Outcome``. ``solve`` times the method, re-checks
its answer with a stroke at the decisive integrator level (never trusting a
solver's own status; the iterative methods end on such a stroke, see
:class:`~.base.Schedule`), and on failure finds the cause
(``SolveResult.cause``): a root outside ``[lam_min, lam_max]``, a piston
that moves for no ``lam`` in range, an integrator failure, or the method's
own limit.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import sys
import time

from ..params import EngineParams, ParameterError, check_positive, kick_head
from ..results import Cause, SolveResult
from ..limits import IntegrationError, check_resolvable
from ..stroke import SimOptions
from ..xmax import XmaxEvaluator
from .base import Outcome, RootProblem, record

__all__ = ["METHODS", "solve", "options_of", "default_start", "tol_floor", "check_inputs"]

METHODS = ("heuristic", "newton", "newton-fd", "secant", "illinois", "halley", "ipopt",
           "shooting", "collocation", "scipy", "analytic")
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


#: ``tol`` may not be below this many ulps of the largest position, ``eps
#: max(|x_s|, x_m)`` (m): a turning point cannot be told from ``x_s`` closer
#: than a few units in the last place of ``x_s``.
TOL_FLOOR_ULPS = 4


def tol_floor(p: EngineParams) -> float:
    """The least ``tol`` ``solve`` accepts for ``p``, m: ``TOL_FLOOR_ULPS eps max(|x_s|, x_m)``."""
    return TOL_FLOOR_ULPS * sys.float_info.epsilon * max(abs(p.x_s), p.x_m)


def default_start(p: EngineParams) -> float:
    """The start when none is given: 1.0 (equal bores), or the nearest of
    ``lam_min``, ``lam_max`` when 1.0 lies outside them."""
    return min(max(1.0, p.lam_min), p.lam_max)


def check_inputs(p: EngineParams, method: str, lam0, tol, options: dict):
    """Validate ``solve``'s arguments; return the method's ``Options``.

    ``lam0 = None`` is the default start (:func:`default_start`).

    Raises
    ------
    ParameterError
        Naming the method, ``lam0``, ``tol`` or the option that breaks a rule.
    """
    mod = _module(method)
    if lam0 is not None:
        check_positive("lam0", lam0)
        if not p.lam_min <= lam0 <= p.lam_max:
            raise ParameterError("lam0", lam0, f"must satisfy lam_min <= lam0 <= lam_max "
                                 f"(lam_min = {p.lam_min!r}, lam_max = {p.lam_max!r})")
    check_positive("tol", tol)
    if tol < tol_floor(p):
        raise ParameterError("tol", tol, f"must be >= {TOL_FLOOR_ULPS} eps max(|x_s|, x_m) = "
                             f"{tol_floor(p):.3g} m (finer than double precision resolves "
                             "a turning point at x_s)")
    valid = [f.name for f in dataclasses.fields(mod.Options)]
    for key in options:
        if key not in valid:
            raise ParameterError(key, options[key], f"unknown option of method {method!r}; "
                                 f"valid: {', '.join(valid) or 'none'}")
    return mod.Options(**options)


def solve(p: EngineParams, method: str = "newton", lam0: float | None = None,
          tol: float = DEFAULT_TOL, *, sim_options: SimOptions | None = None,
          **options) -> SolveResult:
    """Find ``lam`` with ``x_max(lam) = x_s`` by ``method``.

    Parameters
    ----------
    p : EngineParams
    method : str
        One of ``METHODS``.
    lam0 : float, optional
        Start, dimensionless (ignored by ``analytic`` and ``scipy``). Default:
        1.0, or the nearest of ``lam_min``, ``lam_max`` when 1.0 lies outside
        them. A given ``lam0`` must lie inside them.
    tol : float
        Tolerance on ``|x_max - x_s|``, m; at least :func:`tol_floor`
        (a few ulps of ``x_m``).
    sim_options : SimOptions, optional
        Integrator options of every stroke.
    **options
        Fields of the method's ``Options`` (see :func:`options_of`).

    Returns
    -------
    SolveResult
        ``converged`` is the re-check ``|x_max(lam) - x_s| <= tol`` with
        ``lam`` inside ``[lam_min, lam_max]``, by a stroke at the decisive
        integrator level (for a tol near simulate's own accuracy,
        ``sim_options``' tolerances / 10; the iterative methods run their last
        strokes there, see docs/numerics.md, "Tolerance schedule") and with
        that level's estimated error (``info["integrator_error_estimate"]``)
        added where it is known. ``cause`` says why it ended; ``message``
        says it in words, with what to try. ``n_sim`` counts every stroke.

    Raises
    ------
    ParameterError
        On an unknown method or option, a bad ``lam0``/``tol``/option value,
        or ``x0`` or ``x_s`` too near a head
        to be simulated (:func:`~linear_engine.limits.check_resolvable`).
    """
    mod, opts = _module(method), check_inputs(p, method, lam0, tol, options)
    check_resolvable(p, target=True)
    start = default_start(p) if lam0 is None else float(lam0)
    prob = RootProblem(p, start, float(tol), XmaxEvaluator(p, sim_options))

    t0 = time.perf_counter()
    try:
        out = mod.run(prob, opts)
    except IntegrationError as exc:
        out = Outcome(exc.lam, 0, failure=str(exc), cause=_cause_of(exc))
    except RuntimeError as exc:      # a CasADi solver that raised
        out = Outcome(math.nan, 0, failure=f"{method} raised: {str(exc).splitlines()[-1]}")
    except (OverflowError, ZeroDivisionError) as exc:    # an extreme lam the method tried
        out = Outcome(math.nan, 0, failure=f"{method} met an arithmetic overflow: {exc}")
    return _finish(method, prob, out, t0)


def _cause_of(exc: IntegrationError) -> Cause:
    if exc.x_limit is None:
        return Cause.INTEGRATOR_FAILURE
    return Cause.INTO_HEAD if exc.reaches_head else Cause.OVERDAMPED


def _finish(method: str, prob: RootProblem, out: Outcome, t0: float) -> SolveResult:
    p = prob.p
    lam, failure, cause = out.lam, out.failure, out.cause
    x_max = t_turn = energy = math.nan
    converged = False
    inside = math.isfinite(lam) and p.lam_min <= lam <= p.lam_max
    info = dict(out.info)
    n_before = prob.n_sim
    if cause is Cause.NOT_APPLICABLE:
        message = f"not applicable: {failure}"
    else:
        if inside:
            try:
                # The decisive level: a stroke the method ended on is reused (cached).
                s = prob.stroke(lam, prob.decisive)
                err = _error_estimate(prob, s, info)
                if abs(s.x_max - p.x_s) + err > prob.tol and \
                        abs(s.x_max - p.x_s) <= POLISH_WITHIN * prob.tol:
                    # Close, but not with the integrator's error added: polish
                    # at the decisive level rather than fail (a method that
                    # chose no tolerances stopped on its own, looser, view),
                    # and where that level's error is the obstacle, at the
                    # finest (RootProblem.escalate).
                    s = _polish(prob, s, err, out.history, info)
                    if abs(s.x_max - p.x_s) + err > prob.tol and prob.escalate():
                        fine = prob.stroke(s.lam, prob.decisive)
                        # the change bounds the coarser level's error: the finer one's is below
                        err = info["integrator_error_estimate"] = abs(fine.x_max - s.x_max)
                        s = _polish(prob, fine, err, out.history, info)
                    lam = s.lam
                x_max, t_turn, energy = s.x_max, s.t_turn, s.energy_out
                converged = abs(x_max - p.x_s) + err <= prob.tol
                if not converged and abs(x_max - p.x_s) <= prob.tol:
                    cause, failure = Cause.TOL_NOT_RESOLVABLE, (
                        f"|x_max - x_s| = {abs(x_max - p.x_s):.2g} m at lam = {lam!r} but "
                        f"simulate's own error there is ~{err:.2g} m (from the change of x_max "
                        f"when its tolerances tighten {100 if prob.escalated else 10}x): together "
                        f"more than tol = {prob.tol:g} m; loosen tol (or tighten sim_options)")
            except IntegrationError as exc:
                if failure is None:
                    cause, failure = _cause_of(exc), f"re-check failed: {exc}"
        elif math.isfinite(lam):
            failure = failure or f"lam = {lam!r} left [lam_min, lam_max] = [{p.lam_min}, {p.lam_max}]"
        if converged:
            cause = Cause.CONVERGED
            message = "converged: |x_max - x_s| <= tol (checked with simulate)"
            if failure:
                message += f"; the method itself reported: {failure}"
        elif cause is Cause.TOL_NOT_RESOLVABLE:
            message = "not converged: " + failure
        else:
            cause, message = _diagnose(prob, failure, cause, x_max)
    # Strokes the re-check added (0 where the method ended on a decisive
    # stroke; the diagnosis's strokes at the bounds count too).
    info["n_check"] = prob.n_sim - n_before
    elapsed = time.perf_counter() - t0
    return SolveResult(method=method, lam=float(lam), x_max=float(x_max),
                       residual=float(x_max - p.x_s), converged=converged,
                       iterations=out.iterations, n_sim=prob.n_sim + out.n_sim_extra,
                       time_s=elapsed, message=message, cause=cause, history=tuple(out.history),
                       lam0=prob.lam0, tol=prob.tol, t_turn=float(t_turn),
                       energy_out=float(energy), info=info)


#: Newton steps ``_finish`` may add at the decisive level (and as many at the finest)
#: to an answer within ``POLISH_WITHIN tol`` whose residual plus the integrator's
#: error is not within tol: the method's own, looser, view of x_max stopped it there.
POLISH_STEPS, POLISH_WITHIN = 3, 10.0


def _polish(prob: RootProblem, s, err: float, history: list, info: dict):
    """Newton steps from stroke ``s`` at the decisive level (each one stroke, with
    its derivative) until ``|x_max - x_s| + err <= tol``, while the residual
    falls and ``lam`` stays in the bounds; the last stroke reached."""
    p = prob.p
    info["n_polish"] = done = info.get("n_polish", 0)
    while info["n_polish"] < done + POLISH_STEPS and abs(s.x_max - p.x_s) + err > prob.tol:
        r, slope = s.x_max - p.x_s, s.dx_max_dlam
        lam = s.lam - r / slope if math.isfinite(slope) and slope else math.nan
        if not p.lam_min <= lam <= p.lam_max:
            break
        try:
            new = prob.stroke(lam, prob.decisive)
        except IntegrationError:
            break
        info["n_polish"] += 1
        if abs(new.x_max - p.x_s) >= abs(r):
            break
        record(history, new.lam, new.x_max)
        s = new
    return s


def _error_estimate(prob: RootProblem, s, info: dict) -> float:
    """The decisive level's error in ``s.x_max``, m: the method's own estimate
    (``info["integrator_error_estimate"]``, :class:`~.base.Schedule`), else
    the change from a stroke at ``s.lam`` that ``prob.ev`` already integrated
    (no stroke is added for it), else 0 (the level is trusted,
    ``TRUSTED_BELOW``, or nothing coarser is known there)."""
    if prob.decisive is prob.ev:
        return 0.0
    if info.get("integrator_error_estimate") is not None:
        return info["integrator_error_estimate"]
    coarse = next((r for r in reversed(prob.ev.log) if r.lam == s.lam), None)
    if coarse is None:
        return 0.0
    err = abs(coarse.x_max - s.x_max)
    info["integrator_error_estimate"] = err
    return err


def _diagnose(prob: RootProblem, failure: str | None, cause: Cause | None,
              x_max: float) -> tuple[Cause, str]:
    """The cause of a result that did not converge, and in words what to try
    (may integrate the bounds)."""
    p = prob.p
    head = "not converged: "

    def with_advice(c: Cause, text: str) -> tuple[Cause, str]:
        return c, (f"{text}; {_TRY_INTEGRATOR}" if c is Cause.INTEGRATOR_FAILURE else text)
    try:
        # A bound whose stroke reaches the kickback head counts as x_max = x_m,
        # an overdamped one as its rest point (RootProblem.x_max): that still
        # tells where the root is.
        (lo_x, lo), (hi_x, hi) = prob.x_max(p.lam_min), prob.x_max(p.lam_max)
    except IntegrationError as exc:
        c = cause if cause in (Cause.INTEGRATOR_FAILURE, Cause.INTO_HEAD, Cause.OVERDAMPED) \
            else _cause_of(exc)
        return with_advice(c, head + (f"{failure}; " if failure else "")
                           + f"integration failed at a bound: {exc}")
    own = f" (the method reported: {failure})" if failure else ""

    def gives(x, s):
        if s is not None:
            return f"x_max = {x:.6g} m"
        return "a stroke into the kickback head" if x == kick_head(p) else \
            f"a stroke that creeps to x = {x:.6g} m without turning"
    if lo is not None and not lo.moves:
        return Cause.FLAT_BRANCH, head + (
            f"flat branch: the piston does not move right for any lam in "
            f"[{p.lam_min}, {p.lam_max}] (net force at x0 <= 0 even at lam_min); "
            "lower lam_min, or raise p_l or q_in") + own
    if lo_x < p.x_s:
        return Cause.ROOT_OUTSIDE_BOUNDS, head + (
            f"root outside bounds: even lam_min = {p.lam_min} gives {gives(lo_x, lo)} "
            f"< x_s = {p.x_s} m; lower lam_min") + own
    if hi_x > p.x_s:
        return Cause.ROOT_OUTSIDE_BOUNDS, head + (
            f"root outside bounds: even lam_max = {p.lam_max} gives {gives(hi_x, hi)} "
            f"> x_s = {p.x_s} m; raise lam_max") + own
    c = cause or Cause.SOLVER_FAILURE
    text = head + (failure or f"|x_max - x_s| = {abs(x_max - p.x_s):.3g} m > tol = "
                   f"{prob.tol:g} m")
    if c is Cause.INTEGRATOR_FAILURE:
        return with_advice(c, text)
    return c, text + ("; the root lies inside the bounds: try more iterations (max_iter), "
                      "a start lam0 nearer the root, a looser tol, or method='newton'")
