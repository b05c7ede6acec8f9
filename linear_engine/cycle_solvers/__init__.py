"""The periodic cycle's two problems (docs/cycle.md), one method a file.

``solve_cycle`` (design: ``lam`` and one free key that hold a given stroke)
and ``operating_point`` (every key and ``lam`` fixed: where the engine
settles) dispatch to a method and then re-check its answer by simulating the
cycle afresh: ``converged`` is that re-check, never the method's own status.
"""
from __future__ import annotations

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
from ..params import EngineParams, ParameterError, check_int, check_positive, kick_head
from ..results import Cause
from ..stroke import SimOptions
from .base import CycleOutcome, CycleProblem

__all__ = ["solve_cycle", "operating_point", "CYCLE_METHODS", "OPERATING_METHODS",
           "DEFAULT_CYCLE_TOL"]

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


def _check_x(key: str, value, p: EngineParams) -> float:
    x_mr = kick_head(p)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ParameterError(key, value, "must be a finite number (m)")
    value = float(value)
    if not (-p.x_m * (1 - HEAD_GAP) < value < x_mr * (1 - HEAD_GAP)):
        raise ParameterError(key, value, f"must lie between the heads: -x_m < {key} < x_mr "
                             f"(x_m = {p.x_m!r}, x_mr = {x_mr!r})")
    return value


def _check_free(p: EngineParams, free) -> str:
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
    """
    A = p.area
    p_c = lambda x: A * np.asarray(model.pressure_left(p, x), dtype=float)
    p_k = lambda x: A * np.asarray(model.pressure_kick(p, x), dtype=float)
    w_c, w_k = _gauss(p_c, x_l, x_r), _gauss(p_k, x_l, x_r)
    w_h = heat_work(p, x_l, x_r)
    if lam0 is None:
        lam0 = math.sqrt(max((w_c + 0.5 * w_h) / w_k, 1e-12))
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
    if free in ("c_e", "c_f"):
        value = (w_h - 2 * p.f_f * span - (p.c_e + p.c_f) * q) / q
    elif free == "f_f":
        value = (w_h - (p.c_e + p.c_f) * q) / (2 * span)
    elif free == "q_in":
        value = dissipated / (w_h / p.q_in if p.q_in > 0 else heat_work(p.replace(q_in=1.0), x_l, x_r))
    # A balance that needs a negative value: start small and let the method report it.
    floor = {"c_e": 1e-3 * math.sqrt(p.m_s * A * p.p_r / p.x_m), "c_f": 1e-3 *
             math.sqrt(p.m_s * A * p.p_r / p.x_m), "f_f": 1e-3 * A * p.p_r}.get(free, 1e-12)
    return lam0, max(value, floor)


def _method(name: str, allowed: tuple):
    if name not in allowed:
        raise ParameterError("method", name, f"must be one of {', '.join(allowed)}")
    return importlib.import_module(f".{_MODULES[name]}", __name__)


def _finish(prob: CycleProblem, method: str, problem: str, out: CycleOutcome, t0: float,
            lam0: float, start, x_r_target: float | None) -> CycleResult:
    """Re-check the method's answer by simulating the cycle afresh; build the result."""
    return run_steps(_finish_steps(prob, method, problem, out, t0, lam0, start, x_r_target))


def _finish_steps(prob: CycleProblem, method: str, problem: str, out: CycleOutcome, t0: float,
                  lam0: float, start, x_r_target: float | None):
    """:func:`_finish` as a generator of integration requests."""
    p = prob.params(out.value) if out.value is not None and math.isfinite(out.value) \
        and out.value >= 0 else prob.p
    info = dict(out.info)
    run = None
    cause, failure = out.cause, out.failure
    try:
        check_positive("lam", out.lam)
        prob.n_sim += 1
        # only mu's sensitivity: the answer is re-checked, not differentiated
        # (the stroke times of the method's last cycle only set the first chunk's horizon)
        run = yield from cycle_steps(p, out.lam, out.x_l, free=prob.free or "c_e",
                                     options=prob.options, directions=("x_l",),
                                     t_guess=prob.t_guess)
    except CycleFailure as exc:
        cause, failure = cause or exc.cause, failure or f"the re-check failed: {exc.reason}"
    except ParameterError as exc:
        cause, failure = cause or Cause.SOLVER_FAILURE, failure or f"the method ended at {exc}"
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
        if run is not None and not abs(run.mu) < 1:
            message += f"; this operating point is unstable (|mu| = {abs(run.mu):.4g} >= 1)"
    else:
        if cause is None or cause == Cause.CONVERGED:
            cause = Cause.TOL_NOT_RESOLVABLE if run is not None else Cause.SOLVER_FAILURE
        what = failure or (f"the method stopped with residual "
                           f"{max(abs(r) for r in residual):.3g} m > tol = {prob.tol:g} m")
        message = f"not converged ({cause.value}): {what}; {_ADVICE.get(cause, _ADVICE[None])}"
    fields.update(lam=float(out.lam), x_l=float(out.x_l))
    return CycleResult(
        method=method, problem=problem, free=prob.free,
        free_value=None if out.value is None else float(out.value),
        x_r=fields.pop("x_r", math.nan), x_l_next=fields.pop("x_l_next", math.nan),
        residual=tuple(float(r) for r in residual), converged=bool(converged),
        cause=cause.value, message=message, iterations=int(out.iterations), n_sim=prob.n_sim,
        time_s=time.perf_counter() - t0, history=tuple(out.history), tol=prob.tol,
        lam0=float(lam0), start=None if start is None else float(start), info=info, **fields)


_ADVICE = {
    Cause.FREE_KEY_OUT_OF_BOUNDS: "the losses alone exceed the heat's work, or the stroke "
    "needs a negative value; free another key, lower f_f/c_f or raise q_in",
    Cause.NO_PERIODIC_ORBIT: "widen [lam_min, lam_max] or change the targets x_l/x_r",
    Cause.STICKS: "friction holds the piston at a turning point: lower f_f or raise lam",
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
        key the invariant excludes; a start that is not a number > 0; ``x_l >= x_r``
        or a target outside ``(-x_m, x_mr)``; an unknown method.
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
    free = _check_free(p, free)
    x_l = _check_x("x_l", -p.x_s if x_l is None else x_l, p)
    x_r = _check_x("x_r", p.x_s if x_r is None else x_r, p)
    if not x_l < x_r:
        raise ParameterError("x_l", x_l, f"must be < x_r = {x_r!r}")
    check_positive("tol", tol)
    if lam0 is not None:
        check_positive("lam0", lam0)
        if not p.lam_min <= lam0 <= p.lam_max:
            raise ParameterError("lam0", lam0, f"must satisfy lam_min <= lam0 <= lam_max "
                                 f"({p.lam_min!r}, {p.lam_max!r})")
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
    """
    t0 = time.perf_counter()
    mod = _method(method, OPERATING_METHODS)
    check_positive("lam", lam)
    x_l0 = _check_x("x_l0", -p.x_s if x_l0 is None else x_l0, p)
    check_positive("tol", tol)
    allowed = {"newton": ("max_iter",), "shooting": ("max_iter",), "ipopt": ("max_iter",),
               "march": ("max_cycles", "progress"), "scipy": ()}[method]
    for key, value in method_options.items():
        if key not in allowed:
            raise ParameterError(key, value, f"unknown option of method {method!r}")
        if key in ("max_iter", "max_cycles"):
            check_int(key, value)
    prob = CycleProblem(p, None, x_l0, math.nan, float(tol), options or SimOptions())
    out = mod.operating_point(prob, float(lam), x_l0, **method_options)
    out.info.setdefault("x_l0", x_l0)
    return _finish(prob, method, "operating_point", out, t0, float(lam), None, None)
