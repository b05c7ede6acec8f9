"""The periodic cycle's two problems (docs/cycle.md), one method a file.

``solve_cycle`` (design: ``lam`` and one free key that hold a given stroke)
and ``operating_point`` (every key and ``lam`` fixed: where the engine
settles) dispatch to a method and then re-check its answer by simulating the
cycle afresh: ``converged`` is that re-check, never the method's own status.
"""
from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import numbers
import time

import numpy as np

from .. import model
from ..cycle import (FREE_KEYS, CycleFailure, CycleResult, cycle_outputs, cycle_steps,
                     heat_work, run_steps)
from ..limits import HEAD_GAP
from ..params import (EngineParams, ParameterError, check_finite_forces, check_int,
                      check_positive, kick_head, kick_index)
from ..results import Cause
from ..stroke import SimOptions
from .base import CycleOutcome, CycleProblem

__all__ = ["solve_cycle", "operating_point", "CYCLE_METHODS", "OPERATING_METHODS",
           "DEFAULT_CYCLE_TOL",
           # for the package's other modules
           "finish_steps", "check_x", "check_free"]

#: Methods of the design problem, and of the operating point.
CYCLE_METHODS = ("newton", "ipopt", "shooting", "collocation", "scipy")
OPERATING_METHODS = ("newton", "ipopt", "shooting", "scipy", "march")
_MODULES = {"newton": "newton", "ipopt": "ipopt", "shooting": "shooting",
            "collocation": "collocation", "scipy": "scipy_baseline", "march": "march"}

#: Default tolerance on the residuals (turning points), m: as for the stroke (``solve``),
#: about 10x the integrator's accuracy; a looser tol leaves ill-conditioned keys (q_in)
#: less accurate than lam.
DEFAULT_CYCLE_TOL = 1e-12

_LOSS_KEYS = ("c_e", "c_f", "f_f")


def check_x(key: str, value, p: EngineParams) -> float:
    x_mr = kick_head(p)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ParameterError(key, value, "must be a finite number (m)")
    value = float(value)
    if not (-p.x_m * (1 - HEAD_GAP) < value < x_mr * (1 - HEAD_GAP)):
        raise ParameterError(key, value, f"must lie between the heads: -x_m < {key} < x_mr "
                             f"(x_m = {p.x_m!r}, x_mr = {x_mr!r})")
    return value


def lam_floor(p: EngineParams) -> float:
    """The ``lam`` at or below which every power stroke runs into the kickback head, from
    any ``x_L`` and with any load: 0 where there is none.

    At rest the power stroke's force, combustion gas plus heat less the kickback gas and
    the friction, falls with ``x``. If even ``HEAD_GAP x_mr`` from the head (where
    :func:`linear_engine.limits.check_resolvable` stops telling a turn from a crash) the
    kickback force ``lam^2 A p_r ((x_mr - p_r_at)/(x_mr - x))^n_r`` stays below the
    combustion gas's force less ``f_f`` (the heat left out: it only pushes more), the
    force is positive on the whole way, so ``v`` cannot reach 0 before the head. In
    logarithms, so that neither a tiny area nor a steep exponent overflows.
    """
    x_mr, n_r = kick_head(p), kick_index(p)
    x_h = x_mr * (1.0 - HEAD_GAP)
    log_area = math.log(math.pi / 4) + 2 * math.log(p.b_l)
    log_push = log_area + math.log(p.p_l) + p.n * (math.log(p.x_m + p.p_l_at)
                                                    - math.log(p.x_m + x_h))
    if p.f_f > 0:
        net = math.exp(min(log_push, 700.0)) - p.f_f      # (forces are checked below 1e150)
        if not net > 0:
            return 0.0
        log_push = math.log(net)
    log_kick = log_area + math.log(p.p_r) + n_r * (math.log(x_mr - p.p_r_at)
                                                    - math.log(HEAD_GAP * x_mr))
    return math.exp(min(0.5 * (log_push - log_kick), 700.0))


def check_lam(key: str, lam, p: EngineParams) -> float:
    """``lam`` (given as ``key``) as a float, or a ParameterError naming key, value and rule.

    A number ``> 0``; beyond ``lam_max`` one whose kickback force stays finite
    (:func:`~linear_engine.params.check_finite_forces`: every parameter set passed it at
    ``lam_max``, and none of its forces shrinks as ``lam`` grows); and above
    :func:`lam_floor`, below which every stroke runs into the head.
    """
    check_positive(key, lam)
    lam = float(lam)
    if not lam <= p.lam_max:
        check_finite_forces(p, lam, key)
    floor = lam_floor(p)
    if not lam > floor:
        raise ParameterError(key, lam, f"must be > {floor:.4g}: below, the kickback force "
                             f"lam^2 A p_r ((x_mr - p_r_at)/(x_mr - x))^n_r stays under the "
                             f"combustion gas's force less f_f even {HEAD_GAP:g} x_mr from "
                             "the kickback head, so every stroke runs into the head whatever "
                             "x_L and the load; raise it (or p_r)")
    return lam


def _check_start(p: EngineParams, free: str, value: float, estimated: bool) -> None:
    """The free key's start must make a valid parameter set; an estimated one that does
    not is the mass's doing: the estimate divides the heat's work by the integral of
    ``v^2 dt``, and the speeds scale as ``1/sqrt(m_s)``."""
    try:
        p.replace(**{free: value})
    except ParameterError as exc:
        if not estimated:
            raise ParameterError("start", value, f"must be a valid value of {free}: "
                                 f"{exc.rule}") from None
        size = "large" if p.m_s > 1 else "small"
        raise ParameterError("m_s", p.m_s, f"too {size} for this design: the speeds scale as "
                             f"1/sqrt(m_s), and the energy balance puts the {free} that holds "
                             f"the stroke at about {value:.4g} (the start solve_cycle "
                             f"estimates for {free} = 0), where {free} breaks its rule: "
                             f"{exc.rule}") from None


def check_free(p: EngineParams, free) -> str:
    if not isinstance(free, str):
        raise ParameterError("free", free, "must be one key (lam is the other unknown)")
    if free == "lam":
        raise ParameterError("free", free, "lam is always an unknown of the design problem: "
                             f"free another key ({', '.join(FREE_KEYS)})")
    if free not in EngineParams.keys():
        raise ParameterError("free", free, f"unknown key; valid keys: "
                             f"{', '.join(EngineParams.keys())}")
    if free == "p_r":
        raise ParameterError("free", free, "p_r enters the model only as lam^2 p_r, so with lam "
                             "it leaves one unknown for two conditions (x_R and periodicity): "
                             f"free another key ({', '.join(k for k in FREE_KEYS if k != 'p_r')})")
    if free not in FREE_KEYS:
        raise ParameterError("free", free, "must be a key of the cycle's model with a > 0 or "
                             f">= 0 rule: one of {', '.join(FREE_KEYS)}")
    losses = {k: getattr(p, k) for k in _LOSS_KEYS if k != free}
    lossless = all(v == 0 for v in losses.values())
    if free == "q_in" and lossless:
        raise ParameterError("free", free, "the energy invariant E_e + E_cf + 2 f_f (x_R - x_L) "
                             "= q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)) forces q_in = 0 "
                             "with no losses (c_e = c_f = f_f = 0): set a loss, or free c_e")
    if free != "q_in" and p.q_in == 0:
        raise ParameterError("free", free, "with q_in = 0 the energy invariant allows no "
                             "losses and every lossless orbit is periodic: the design has no "
                             "unique answer; set q_in > 0")
    if free not in _LOSS_KEYS and free != "q_in" and lossless:
        raise ParameterError("free", free, "the energy invariant E_e + E_cf + 2 f_f (x_R - x_L) "
                             "= q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)) cannot hold for "
                             f"q_in > 0 with no losses (c_e = c_f = f_f = 0), whatever {free}: "
                             "set a loss, or free c_e")
    return free


@functools.lru_cache(maxsize=4)
def _leggauss(n: int) -> tuple:
    return np.polynomial.legendre.leggauss(n)


def _gauss(f, a: float, b: float, n: int = 64) -> float:
    z, w = _leggauss(n)
    x = 0.5 * (b - a) * z + 0.5 * (a + b)
    return float(0.5 * (b - a) * np.sum(w * f(x)))


def estimate_start(p: EngineParams, free: str, x_l: float, x_r: float,
                   lam0: float | None) -> tuple[float, float]:
    """Starts ``(lam0, value)`` from the energy balances of the two strokes.

    Power minus return stroke, with the losses split evenly between them:
    ``lam^2 = (W_c + W_heat / 2) / W_kick`` over ``[x_L, x_R]``. The free key's
    start (where its value is 0) from the exact invariant with
    ``integral of v^2 dt`` estimated from the power stroke's kinetic energy
    (the losses taken out linearly in ``x``).

    Extreme keys (a bore whose area underflows, a target stroke of a few ulps) can
    leave a balance without a value: ``lam0`` then goes to a bound, the free key to
    the floor it takes where the balance needs a negative value.
    """
    with np.errstate(all="ignore"):
        return _estimate(p, free, x_l, x_r, lam0)


def _estimate(p: EngineParams, free: str, x_l: float, x_r: float, lam0):
    A = p.area
    p_c = lambda x: A * np.asarray(model.pressure_left(p, x), dtype=float)
    p_k = lambda x: A * np.asarray(model.pressure_kick(p, x), dtype=float)
    w_c, w_k = _gauss(p_c, x_l, x_r), _gauss(p_k, x_l, x_r)
    w_h = heat_work(p, x_l, x_r)
    if lam0 is None:
        # no kickback work (an area that underflows): the balance wants lam -> inf
        ratio = (w_c + 0.5 * w_h) / w_k if w_k > 0 else math.inf
        lam0 = math.sqrt(max(ratio, 1e-12)) if not math.isnan(ratio) else p.lam_max
        lam0 = min(max(lam0, p.lam_min), p.lam_max)
    value = getattr(p, free)
    if value > 0:
        return lam0, value
    span = x_r - x_l
    xs = np.linspace(x_l, x_r, 401)
    force = p_c(xs) - lam0 ** 2 * p_k(xs) + np.asarray(model.heat_cycle(p, xs, x_l)) - p.f_f
    work = np.concatenate(([0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(xs))))
    ke = np.maximum(work - (xs - x_l) / span * work[-1], 0.0)
    vel = np.sqrt(2.0 * ke / p.m_s)
    q = 2.0 * float(np.sum(0.5 * (vel[1:] + vel[:-1]) * np.diff(xs)))    # ~ integral v^2 dt
    dissipated = (p.c_e + p.c_f) * q + 2 * p.f_f * span
    value = math.nan
    if free in ("c_e", "c_f"):
        if q > 0:
            value = (w_h - 2 * p.f_f * span - (p.c_e + p.c_f) * q) / q
    elif free == "f_f":
        value = (w_h - (p.c_e + p.c_f) * q) / (2 * span)
    elif free == "q_in":
        per_joule = w_h / p.q_in if p.q_in > 0 else heat_work(p.replace(q_in=1.0), x_l, x_r)
        if per_joule > 0:
            value = dissipated / per_joule
    # A balance that needs a negative value (or has none): start small and let the
    # method report it.
    floor = {"c_e": 1e-3 * math.sqrt(p.m_s * A * p.p_r / p.x_m), "c_f": 1e-3 *
             math.sqrt(p.m_s * A * p.p_r / p.x_m), "f_f": 1e-3 * A * p.p_r}.get(free, 1e-12)
    if not floor > 0:               # an area that underflows
        floor = 1e-12
    return lam0, value if math.isfinite(value) and value > floor else floor


def _method(name: str, allowed: tuple):
    if name not in allowed:
        raise ParameterError("method", name, f"must be one of {', '.join(allowed)}")
    return importlib.import_module(f".{_MODULES[name]}", __name__)


def _finish(prob: CycleProblem, method: str, problem: str, out: CycleOutcome, t0: float,
            lam0: float, start, x_r_target: float | None) -> CycleResult:
    """Re-check the method's answer by simulating the cycle afresh; build the result."""
    return run_steps(finish_steps(prob, method, problem, out, t0, lam0, start, x_r_target))


def finish_steps(prob: CycleProblem, method: str, problem: str, out: CycleOutcome, t0: float,
                  lam0: float, start, x_r_target: float | None):
    """:func:`_finish` as a generator of integration requests.

    A result that does not converge takes its cause from :func:`_diagnose` where that
    finds one (the same for every method), else the method's; the message keeps the
    method's own words after the diagnosis's, and ``info["method_cause"]`` the cause
    the diagnosis overrode.
    """
    info = dict(out.info)
    run = None
    cause, failure = out.cause, out.failure
    p = prob.p
    try:
        check_positive("lam", out.lam)
        p = prob.params(out.value)          # a value that breaks its key's rule raises
        if not out.lam <= p.lam_max:
            check_finite_forces(p, out.lam)     # (below lam_max every force is finite)
        prob.n_sim += 1
        # only mu's sensitivity: the answer is re-checked, not differentiated
        # (the stroke times of the method's last cycle only set the first chunk's horizon)
        run = yield from cycle_steps(p, out.lam, out.x_l, free=prob.free or "c_e",
                                     options=prob.options, directions=("x_l",),
                                     t_guess=prob.t_guess)
    except CycleFailure as exc:
        cause, failure = cause or exc.cause, failure or f"the re-check failed: {exc.reason}"
    except ParameterError as exc:
        # the free key at a finite value that breaks its rule: driven out of its bounds
        out_of_bounds = prob.free is not None and exc.key == prob.free \
            and math.isfinite(out.value)
        cause = cause or (Cause.FREE_KEY_OUT_OF_BOUNDS if out_of_bounds else Cause.SOLVER_FAILURE)
        failure = failure or f"the method ended at {exc}"
    fields = {}
    if run is not None:
        residual = (run.x_r - x_r_target, run.x_l_next - run.x_l) if problem == "design" \
            else (run.x_l_next - run.x_l,)
        fields = cycle_outputs(p, run)
    else:
        residual = (math.nan,) * (2 if problem == "design" else 1)
    # a discretization whose own error estimate exceeds tol is not converged, even where
    # the re-check happens to pass
    converged = run is not None and max(abs(r) for r in residual) <= prob.tol \
        and out.cause != Cause.DISCRETIZATION
    if converged and problem == "design" and not p.lam_min <= out.lam <= p.lam_max:
        # a periodic orbit, but outside the bounds the problem states
        converged, cause = False, Cause.NO_PERIODIC_ORBIT
        failure = (f"the method found a periodic orbit at lam = {out.lam!r}, outside "
                   f"[lam_min, lam_max] = [{p.lam_min!r}, {p.lam_max!r}]")
    if converged:
        cause = Cause.CONVERGED
        message = ("converged: |x_R - x_R_target| and |x_L' - x_L| <= tol" if problem == "design"
                   else "converged: |x_L' - x_L| <= tol") + " (checked by simulating the cycle)"
        if "restart" in info:
            rs = info["restart"]
            message += (f"; found from x_L = {rs['x_l']:.9g} m, where {rs['cycles']} cycles of "
                        f"the engine started at x_l0 lead ({rs['first']})")
        if run is not None and not abs(run.mu) < 1:
            message += f"; this operating point is unstable (|mu| = {abs(run.mu):.4g} >= 1)"
    else:
        if cause is None or cause == Cause.CONVERGED:
            cause = Cause.TOL_NOT_RESOLVABLE if run is not None else Cause.SOLVER_FAILURE
        what = failure or (f"the method stopped with residual "
                           f"{max(abs(r) for r in residual):.3g} m > tol = {prob.tol:g} m")
        found = yield from _diagnose(prob, problem, method, out, cause, lam0, start)
        if found is not None and found[0] != cause:
            info["method_cause"] = cause.value
            what = f"{found[1]} (the method {method} reported {cause.value}: {what})"
            cause = found[0]
        message = f"not converged ({cause.value}): {what}; {_ADVICE.get(cause, _ADVICE[None])}"
    fields.update(lam=float(out.lam), x_l=float(out.x_l))
    return CycleResult(
        method=method, problem=problem, free=prob.free,
        free_value=None if out.value is None else float(out.value),
        x_r=fields.pop("x_r", math.nan), x_l_next=fields.pop("x_l_next", math.nan),
        residual=tuple(float(r) for r in residual), converged=bool(converged),
        cause=cause, message=message, iterations=int(out.iterations), n_sim=prob.n_sim,
        time_s=time.perf_counter() - t0, history=tuple(out.history), tol=prob.tol,
        lam0=float(lam0), start=None if start is None else float(start), info=info, **fields)


#: Causes that say a problem has no answer (from its physics, not from how it was solved).
_NO_ANSWER = frozenset((Cause.FREE_KEY_OUT_OF_BOUNDS, Cause.NO_PERIODIC_ORBIT, Cause.STICKS,
                        Cause.OVERDAMPED, Cause.INTO_HEAD))


def _diagnose(prob: CycleProblem, problem: str, method: str, out: CycleOutcome, cause: Cause,
              lam0: float, start):
    """Why a problem that a method did not solve has no answer: ``(cause, reason)``, or
    None where nothing here shows it (``cause``, the method's, stands).

    Every method starts at ``(lam0, start)`` (design) or ``(lam, x_l0)`` (operating
    point), so what is decided from there is the same whichever method ran. In order:

    1. the start's cycle: a power stroke that no force starts or that friction holds
       at ``x_R`` (``sticks``), that runs into a head (decided without integrating where
       there is no load, :func:`_into_head`), is overdamped, or cannot be integrated;
    2. design, free ``c_e`` or ``c_f``: the energy invariant ``E_e + E_cf + 2 f_f
       (x_R - x_L) = W_heat(x_L, x_R)`` with the friction's term alone above the heat's
       work needs ``E_e + E_cf < 0`` (``free_key_out_of_bounds``);
    3. design: the reference path, Newton from the same start with its bounds (the
       method's own outcome when it is Newton): where the free key or ``lam`` is driven
       to a bound, or a stroke sticks, runs into a head or is overdamped on the way,
       that is the cause. Where it converges the problem has an answer: a method that
       said it had none failed (``solver_failure``).

    A generator of integration requests.
    """
    design = problem == "design"
    p = prob.params(start) if design else prob.p
    x_l = prob.x_l
    where = f"at the start (lam = {lam0:.6g}, " + (f"{prob.free} = {start:.6g})" if design
                                                   else f"x_L = {x_l:.9g} m)")
    head = _into_head(p, lam0, x_l)
    if head is not None:
        return Cause.INTO_HEAD, f"{where}: {head}"
    try:
        prob.n_sim += 1
        yield from cycle_steps(p, lam0, x_l, free=prob.free or "c_e", options=prob.options,
                               directions=())
    except CycleFailure as exc:
        return exc.cause, f"{where}: {exc.reason}"
    except ParameterError:          # (the starts are checked before any method runs)
        return None
    if not design:
        return None
    if prob.free in ("c_e", "c_f"):
        w_heat = heat_work(p, prob.x_l, prob.x_r)
        w_friction = 2 * p.f_f * (prob.x_r - prob.x_l)
        other = p.c_f if prob.free == "c_e" else p.c_e
        # (at equality the free key's bound 0 itself holds, unless the other load is > 0)
        if w_friction > w_heat or (w_friction == w_heat and other > 0):
            return Cause.FREE_KEY_OUT_OF_BOUNDS, (
                f"the friction alone takes the heat's work: 2 f_f (x_R - x_L) = "
                f"{w_friction:.6g} J >= q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)) = "
                f"{w_heat:.6g} J, so the energy invariant leaves (c_e + c_f) * integral of "
                f"v^2 dt <= 0: no {prob.free} >= 0 holds this stroke")
    if method == "newton":
        ref = out
    else:
        from .newton import design_steps
        # on a copy: the reference's cycles are counted, its stroke times kept apart
        probe = dataclasses.replace(prob, n_sim=0, t_guess=None)
        ref = yield from design_steps(probe, lam0, start)
        prob.n_sim += probe.n_sim
    if ref.failure is None:
        if cause in _NO_ANSWER and method != "newton":
            return Cause.SOLVER_FAILURE, (
                f"the problem has an answer: Newton from the same start converges at "
                f"lam = {ref.lam:.9g}, {prob.free} = {ref.value:.9g}; use method='newton'")
        return None
    if ref.cause in _NO_ANSWER:
        return ref.cause, (ref.failure if method == "newton" else
                           f"on the reference path (Newton from the same start): {ref.failure}")
    return None


def _settle_and_restart(prob: CycleProblem, mod, method: str, lam: float, x_l0: float,
                        out: CycleOutcome, method_options: dict) -> CycleOutcome:
    """An operating point that ``method`` did not find from ``x_l0``: from where the engine
    started at ``x_l0`` settles to (:func:`march.settle`), the method once more.

    From a start near the left head the return map often expands (``mu > 1``: Newton's
    step points at the head, where the drift shrinks with the stroke) while the stable
    point the engine reaches lies to the right. The answer found from the settled start
    carries ``info["restart"]``; where the settling cycles fail (the engine started at
    ``x_l0`` strikes a head or sticks) that is the cause.
    """
    from . import march
    first = f"from x_l0 = {x_l0:.9g} m {method} failed" \
        + (f" ({out.cause.value})" if out.cause else "") + f": {out.failure}"
    history = list(out.history)
    prob.edge.clear()               # the settling cycles and the new search start afresh
    x, cycles, failed = march.settle(prob, lam, x_l0, history)
    prob.edge.clear()
    if failed is not None:
        return dataclasses.replace(failed, history=history, iterations=out.iterations,
                                   failure=f"{failed.failure} ({first})", info=out.info)
    again = mod.operating_point(prob, lam, x, **method_options)
    restart = {"x_l": x, "cycles": cycles, "first": first}
    if again.failure is None:
        return dataclasses.replace(again, history=history + again.history,
                                   iterations=out.iterations + again.iterations,
                                   info={**again.info, "restart": restart})
    return dataclasses.replace(
        again, history=history + again.history, iterations=out.iterations + again.iterations,
        failure=f"{again.failure} (started again at x_L = {x:.9g} m, where {cycles} cycles of "
        f"the engine started at x_l0 lead; {first})", info={**again.info, "restart": restart})


def _power_work(p: EngineParams, lam: float, x_l: float, x: float) -> float:
    """Work of the power stroke's force at rest (no load) from ``x_l`` to ``x``, J, in
    closed form; nan where it overflows.

    ``int_a^b s^-n ds = a^(1-n) (-expm1((1-n) log(b/a))) / (n-1)`` keeps its accuracy
    for ``n`` near 1 and for ``a`` near 0 (a point near the head), as in
    :func:`linear_engine.limits.free_work`.
    """
    n, n_r, x_mr = p.n, kick_index(p), kick_head(p)

    def power_integral(a, b, k):
        return a ** (1 - k) * -math.expm1((1 - k) * math.log(b / a)) / (k - 1)
    try:
        push = p.area * p.p_l * (p.x_m + p.p_l_at) ** n \
            + p.q_in * (n - 1) * (p.x_m + x_l) ** (n - 1)
        kick = lam ** 2 * p.area * p.p_r * (x_mr - p.p_r_at) ** n_r
        return (push * power_integral(p.x_m + x_l, p.x_m + x, n)
                - kick * power_integral(x_mr - x, x_mr - x_l, n_r) - p.f_f * (x - x_l))
    except (OverflowError, ZeroDivisionError, ValueError):
        return math.nan


def _into_head(p: EngineParams, lam: float, x_l: float) -> str | None:
    """Why the power stroke from rest at ``x_l`` runs into the kickback head, where that
    is exact without integrating (no load, a piston that moves); else None.

    The force at rest falls with ``x``, so the work ``W`` from ``x_l`` is concave: with
    ``W > 0`` ``HEAD_GAP x_mr`` short of the head, ``v > 0`` all the way there.
    """
    if p.c_e + p.c_f != 0 or not float(model.force_power(p, x_l, 0.0, lam, x_l)) > 0:
        return None
    x_h = kick_head(p) * (1.0 - HEAD_GAP)
    w = _power_work(p, lam, x_l, x_h)
    if not w > 0:
        return None
    return (f"the power stroke runs into the kickback head: with no load the work of its "
            f"force from x_L to {HEAD_GAP:g} x_mr short of the head is {w:.4g} J > 0, so it "
            "does not turn before; raise lam, or add a load")


_ADVICE = {
    Cause.FREE_KEY_OUT_OF_BOUNDS: "the losses alone exceed the heat's work, or the stroke "
    "needs a negative value; free another key, lower f_f/c_f or raise q_in",
    Cause.NO_PERIODIC_ORBIT: "widen [lam_min, lam_max] or change the targets x_l/x_r",
    Cause.STICKS: "the forces at rest hold the piston at a turning point (friction, or the "
    "kickback gas at the start): change lam, f_f or q_in as said",
    Cause.INTO_HEAD: "a stroke runs into a head: start from another lam0 or change the targets",
    Cause.OVERDAMPED: "the load overdamps a stroke: lower c_e/c_f or raise m_s",
    Cause.UNSTABLE: "the operating point is unstable (|mu| >= 1): use method='newton', which "
    "finds unstable points too",
    Cause.DIVERGED: "start closer (lam0, start, x_l0) or use another method",
    Cause.MAX_ITERATIONS: "raise the iteration limit or start closer",
    Cause.DISCRETIZATION: "raise max_mesh or degree, or loosen tol",
    Cause.TOL_NOT_RESOLVABLE: "loosen tol or tighten the integrator (--sim rtol=1e-13)",
    Cause.INTEGRATOR_FAILURE: "tighten or loosen the integrator options (--sim), or start "
    "from another point",
    None: "start from another point or use another method",
}


def solve_cycle(p: EngineParams, free: str = "c_e", x_l: float | None = None,
                x_r: float | None = None, lam0: float | None = None,
                start: float | None = None, method: str = "newton",
                tol: float = DEFAULT_CYCLE_TOL, options: SimOptions | None = None,
                **method_options) -> CycleResult:
    """The design problem: ``lam`` and the key ``free`` whose periodic cycle turns at
    ``x_l`` and ``x_r``.

    Parameters
    ----------
    p : EngineParams
    free : str
        The second unknown (see :data:`~linear_engine.cycle.FREE_KEYS`); ``c_e`` by default.
    x_l, x_r : float, optional
        Target turning points, m; default ``-x_s`` and ``+x_s``.
    lam0 : float, optional
        Start of ``lam``; default from the strokes' energy balances.
    start : float, optional
        Start of the free key; default its value in ``p``, or where that is 0 an
        estimate from the energy invariant.
    method : {"newton", "ipopt", "shooting", "collocation", "scipy"}
    tol : float
        Tolerance on ``|x_R - x_r|`` and ``|x_L' - x_l|``, m.
    options : SimOptions, optional
        Integrator options (of the library's cycle simulation and the re-check).
    **method_options
        ``max_iter`` (newton, ipopt, shooting); ``n_mesh``, ``degree``, ``max_mesh``,
        ``max_iter``, ``hessian`` (collocation, see
        :class:`~linear_engine.cycle_solvers.collocation.Options`).

    Returns
    -------
    CycleResult
        ``converged`` from a fresh simulation of the cycle at the answer.

    Raises
    ------
    ParameterError
        On bad input: ``free`` not a key, ``lam``, not one of the cycle's keys, or a
        key the invariant excludes; a start that is not a number > 0, a ``lam0``
        outside the bounds or at or below :func:`lam_floor`, a ``start`` that breaks
        the free key's rule; ``lam_max`` at or below :func:`lam_floor`; an ``m_s``
        with which the estimated start of the free key breaks its rule (the design
        needs a load the model cannot represent); ``x_l >= x_r`` or a target outside
        ``(-x_m, x_mr)``; an unknown method.
    """
    t0 = time.perf_counter()
    mod, prob, lam_s, start = design_problem(p, free, x_l, x_r, lam0, start, method, tol,
                                             options, method_options)
    out = mod.design(prob, lam_s, start, **method_options)
    return _finish(prob, method, "design", out, t0, lam_s, start, prob.x_r)


def design_problem(p: EngineParams, free, x_l, x_r, lam0, start, method: str, tol,
                   options: SimOptions | None, method_options: dict) -> tuple:
    """``solve_cycle``'s checks of its arguments and its starts: ``(method's module,
    CycleProblem, lam start, free key's start)``; raises ParameterError as it does."""
    mod = _method(method, CYCLE_METHODS)
    free = check_free(p, free)
    x_l = check_x("x_l", -p.x_s if x_l is None else x_l, p)
    x_r = check_x("x_r", p.x_s if x_r is None else x_r, p)
    if not x_l < x_r:
        raise ParameterError("x_l", x_l, f"must be < x_r = {x_r!r}")
    check_positive("tol", tol)
    if lam0 is not None:
        check_positive("lam0", lam0)
        if not p.lam_min <= lam0 <= p.lam_max:
            raise ParameterError("lam0", lam0, f"must satisfy lam_min <= lam0 <= lam_max "
                                 f"({p.lam_min!r}, {p.lam_max!r})")
        check_lam("lam0", lam0, p)
    elif not p.lam_max > lam_floor(p):
        # every lam of the bounds runs into the head: name the bound, not a start
        check_lam("lam_max", p.lam_max, p)
    if start is not None:
        check_positive("start", start)
    for key in method_options:
        if method == "collocation" and key in mod.OPTION_KEYS:
            continue        # checked by its Options
        if key != "max_iter" or method not in ("newton", "ipopt", "shooting"):
            raise ParameterError(key, method_options[key],
                                 f"unknown option of method {method!r}")
    if "max_iter" in method_options:
        check_int("max_iter", method_options["max_iter"])
    lam_s, value_s = estimate_start(p, free, x_l, x_r, lam0)
    _check_start(p, free, value_s if start is None else float(start), start is None)
    start = value_s if start is None else float(start)
    return mod, CycleProblem(p, free, x_l, x_r, float(tol), options or SimOptions()), lam_s, start


def operating_point(p: EngineParams, lam: float, x_l0: float | None = None,
                    method: str = "newton", tol: float = DEFAULT_CYCLE_TOL,
                    options: SimOptions | None = None, **method_options) -> CycleResult:
    """The operating point at fixed ``lam`` and keys: the ``x_L`` with ``x_L' = x_L``.

    Parameters
    ----------
    p : EngineParams
    lam : float
        Bore scale, dimensionless.
    x_l0 : float, optional
        Start of ``x_L``, m; default ``-x_s``.
    method : {"newton", "ipopt", "shooting", "scipy", "march"}
    tol : float
        Tolerance on the dead-centre drift ``|x_L' - x_L|``, m.
    options : SimOptions, optional
    **method_options
        ``max_iter`` (newton, ipopt, shooting), ``max_cycles`` and ``progress`` (march).

    Returns
    -------
    CycleResult
        The fixed point reached (several may exist), with its ``mu``;
        ``iterations`` are cycles for ``march``.

    Raises
    ------
    ParameterError
        On a ``lam`` that is not a number > 0, whose kickback force overflows
        (:func:`~linear_engine.params.check_finite_forces`) or that lies at or below
        :func:`lam_floor`; an ``x_l0`` outside the heads; a bad ``tol``, method or
        method option; no losses (``c_e = c_f = f_f = 0``) with ``q_in > 0``, where
        the energy invariant leaves no operating point.
    """
    t0 = time.perf_counter()
    mod = _method(method, OPERATING_METHODS)
    lam = check_lam("lam", lam, p)
    x_l0 = check_x("x_l0", -p.x_s if x_l0 is None else x_l0, p)
    check_positive("tol", tol)
    allowed = {"newton": ("max_iter",), "shooting": ("max_iter",), "ipopt": ("max_iter",),
               "march": ("max_cycles", "progress"), "scipy": ()}[method]
    for key, value in method_options.items():
        if key not in allowed:
            raise ParameterError(key, value, f"unknown option of method {method!r}")
        if key in ("max_iter", "max_cycles"):
            check_int(key, value)
    if p.c_e == p.c_f == p.f_f == 0 and p.q_in > 0:
        # (as the design's check_free: a problem the invariant leaves without an answer)
        raise ParameterError("c_e", p.c_e, "must be > 0 (or c_f, f_f) for an operating point "
                             "with q_in > 0: with no losses the energy invariant E_e + E_cf + "
                             "2 f_f (x_R - x_L) = q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1)) "
                             "cannot hold, each cycle keeps the heat's work and no x_L repeats")
    prob = CycleProblem(p, None, x_l0, math.nan, float(tol), options or SimOptions())
    out = mod.operating_point(prob, float(lam), x_l0, **method_options)
    if out.failure is not None and method != "march":
        out = _settle_and_restart(prob, mod, method, float(lam), x_l0, out, method_options)
    out.info.setdefault("x_l0", x_l0)
    return _finish(prob, method, "operating_point", out, t0, float(lam), None, None)
