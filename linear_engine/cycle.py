"""One engine cycle: the power stroke and the return stroke (docs/cycle.md), CVODES.

From the left turning point ``x_L`` at rest the heat ``q_in`` is released at
constant volume, the power stroke (``v >= 0``) runs to its turning point
``x_R``, the burnt charge is replaced there and the return stroke
(``v <= 0``) runs back to the next left turning point ``x_L'``.

Both strokes are integrated with their forward sensitivity equations with
respect to three parameters, ``theta = (lam, free key, x_L)``, in time scaled
by the horizon ``T`` (one integrator per free key, built once on symbolic
parameters). The sensitivities run through both strokes: the return stroke
starts at ``x_R`` with ``dx_R/dtheta``. Turning points are found without
integrator events, as for the single stroke: bracket the sign change of
``v`` on a grid, Newton on the time after the last grid point, and a Taylor
finish that needs no integration. At a turn ``v = 0``, so
``dx_turn/dtheta = S_x`` there (the time's sensitivity drops out).

The cycle is a generator (:func:`cycle_steps`) that yields each integration as
a :class:`Request`: :func:`simulate_cycle` serves them one CVODES call each,
:mod:`linear_engine.cycle_batch` stacks those of many cycles into one call.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import typing

import casadi as ca
import numpy as np

from . import cvodes, model
from .limits import HEAD_GAP, SimulationError
from .params import EngineParams, ParameterError, check_positive, kick_head
from .results import Cause, jsonable
from .stroke import (SimOptions, hermite_root, horizon_lead, next_chunk,  # the stroke's rules
                     next_time, turn_after, hermite)

__all__ = ["CycleRun", "CycleFailure", "simulate_cycle", "cycle_steps", "FREE_KEYS", "heat_work",
           # for the package's other modules
           "cycle_integrators", "check_damping"]

#: Keys that may be the design problem's second unknown: every key of the
#: cycle's model with a ``> 0`` or ``>= 0`` rule (``x_s`` and the bounds of
#: ``lam`` do not enter the cycle's equations) except ``p_r``, which enters
#: only as ``lam^2 p_r`` and so cannot be found together with ``lam``.
FREE_KEYS = ("c_e", "q_in", "p_l", "m_s", "b_l", "f_f", "c_f")

#: Sensitivity directions: ``lam``, the free key, the left turning point.
DIRECTIONS = ("lam", "free", "x_l")


class CycleFailure(SimulationError):
    """A cycle that cannot be completed, with its cause.

    Attributes
    ----------
    cause : Cause
    reason : str
        What happened, in words.
    """

    def __init__(self, cause: Cause, reason: str):
        self.cause, self.reason = cause, reason
        super().__init__(reason)


@dataclasses.dataclass(frozen=True, eq=False)
class CycleRun:
    """One simulated cycle from rest at ``x_l``.

    Attributes
    ----------
    lam : float
        Bore scale, dimensionless.
    free : str
        The key of the second sensitivity direction.
    x_l, x_r, x_l_next : float
        Left turning point (start), right turning point, next left turning point, m.
    t_power, t_return : float
        Durations of the power and return strokes, s.
    dx_r, dx_l_next : ndarray (3,)
        Derivatives of ``x_r`` and ``x_l_next`` with respect to ``(lam, free, x_l)``
        (m per unit of each; nan without sensitivities).
    v2_power, v2_return : float
        ``integral of v^2 dt`` over each stroke, m^2/s (energy per N s/m of load).
    v_peak_power, v_peak_return : float
        Largest speed on each stroke, m/s.
    t, x, v : ndarray
        Trajectory of both strokes (s, m, m/s), the return stroke after the power stroke.
    n_integrations : int
        CVODES calls the cycle took.
    """

    lam: float
    free: str
    x_l: float
    x_r: float
    x_l_next: float
    t_power: float
    t_return: float
    dx_r: np.ndarray
    dx_l_next: np.ndarray
    v2_power: float
    v2_return: float
    v_peak_power: float
    v_peak_return: float
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    n_integrations: int

    @property
    def mu(self) -> float:
        """Multiplier ``d x_l_next / d x_l`` of the return map at fixed ``lam`` and keys."""
        return float(self.dx_l_next[2])


def heat_work(p: EngineParams, x_l: float, x_r: float) -> float:
    """Work of the heat term over the power stroke ``x_l -> x_r``, J: the Otto-cycle
    work ``q_in (1 - ((x_m + x_l) / (x_m + x_r))^(n - 1))``."""
    return p.q_in * -math.expm1((p.n - 1) * math.log((p.x_m + x_l) / (p.x_m + x_r)))


# -- the integrators ----------------------------------------------------------------
# Scaled state y = [x/x_m, v T/x_m, then per direction j: Sx_j/x_m, Sv_j T/x_m]
# over tau in [0, 1], S_j = dz/dtheta_j * nom_j (nom: a nominal size of theta_j),
# so that every component is O(1). Parameters: [lam, T, x_l, nom (3), keys...].

@functools.lru_cache(maxsize=64)
def cycle_integrators(phase: str, free: str, dirs: tuple, opts: SimOptions, copies: int = 1):
    """``dirs``: the sensitivity directions integrated (a subset of DIRECTIONS, in order);
    ``copies``: stacked cycles' strokes (state, ``p`` and quadrature of copy ``i`` in
    block ``i``; :mod:`linear_engine.cycle_batch`)."""
    P, pvec = model.symbolic_params()
    lam, T, xl = ca.SX.sym("lam"), ca.SX.sym("T"), ca.SX.sym("x_l")
    nom = ca.SX.sym("nom", len(DIRECTIONS))
    nd = len(dirs)
    z = ca.SX.sym("z", 2)
    S = ca.SX.sym("S", 2, nd)
    F = model.force_power(P, z[0], z[1], lam, xl) if phase == "power" else \
        model.force_return(P, z[0], z[1], lam)
    f = ca.vertcat(z[1], F / P.m_s)
    theta = dict(zip(DIRECTIONS, [lam, getattr(P, free), xl]))
    jz = ca.jacobian(f, z)
    dS = ca.horzcat(*[jz @ S[:, j] + ca.jacobian(f, theta[d]) * nom[DIRECTIONS.index(d)]
                      for j, d in enumerate(dirs)]) if nd else ca.SX(2, 0)
    n_s = 2 * nd
    phys = ca.vertcat(z, ca.vec(S))
    rhs = ca.vertcat(f, ca.vec(dS))
    y = ca.SX.sym("y", 2 + n_s)
    unscale = ca.repmat(ca.vertcat(P.x_m, P.x_m / T), 1 + n_s // 2, 1)
    scale = ca.repmat(ca.vertcat(T / P.x_m, T ** 2 / P.x_m), 1 + n_s // 2, 1)
    dyn = ca.substitute(scale * rhs, phys, unscale * y)
    v = P.x_m * y[1] / T
    par = ca.vertcat(lam, T, xl, nom, pvec)
    quad = T * v ** 2
    if copies > 1:
        one = ca.Function("cycle_rhs", [y, par], [dyn, quad])
        ny, npar = y.numel(), par.numel()
        y, par = ca.SX.sym("y", ny * copies), ca.SX.sym("par", npar * copies)
        dyn, quad = (ca.vec(a) for a in one.map(copies)(ca.reshape(y, ny, copies),
                                                         ca.reshape(par, npar, copies)))
    dae = {"x": y, "p": par, "ode": dyn, "quad": quad}
    grid = np.linspace(0.0, 1.0, opts.n_grid + 1)[1:]
    cv = cvodes.options(opts)
    # d/dt of [z, S] in physical units: the Taylor finish of the sensitivities.
    pphys = ca.vertcat(lam, xl, nom, pvec)
    full = ca.Function("rhs", [ca.vertcat(z, ca.vec(S)), pphys],
                       [ca.vertcat(f, ca.vec(dS))])
    name = f"cycle_{phase}_{free}_s{''.join(d[0] for d in dirs)}_{copies}"
    return (cvodes.Evaluator(ca.integrator(name, "cvodes", dae, 0.0, grid, cv), quad=True),
            cvodes.Evaluator(ca.integrator(name + "_end", "cvodes", dae, 0.0, [1.0], cv),
                             quad=True), grid,
            # (the Taylor finish is per cycle, never stacked)
            cvodes.Evaluator(full, names=("i0", "i1")) if copies == 1 else None)


def _real_roots(a: float, b: float, c: float) -> list:
    """The real roots of ``a s^2 + b s + c``."""
    if a == 0:
        return [-c / b] if b != 0 else []
    disc = b * b - 4 * a * c
    if disc < 0:
        return []
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))     # no cancellation
    return [q / a] + ([c / q] if q != 0 else [])


def _peak(t, v, a) -> float:
    """Largest ``v`` over the grid samples, refined where ``a`` changes sign (Hermite cubic)."""
    i = int(np.argmax(v))
    best = float(v[i])
    for j in (i - 1, i):
        if 0 <= j < len(t) - 1 and a[j] >= 0 >= a[j + 1]:
            h = t[j + 1] - t[j]
            c3, c2, c1, c0 = hermite(h, v[j], a[j], v[j + 1], a[j + 1])
            for s in _real_roots(3 * c3, 2 * c2, c1):
                if 0 <= s <= 1:
                    best = max(best, float(((c3 * s + c2) * s + c1) * s + c0))
    return best


class _Phase:
    """Integrates chunks of one stroke of the cycle in physical variables."""

    def __init__(self, run: "_CycleSim", phase: str):
        self.c, self.phase = run, phase
        self.sign = 1.0 if phase == "power" else -1.0
        self.key = (phase, run.free, run.dirs, run.opts)
        _, _, self.frac, self.rhs = cycle_integrators(*self.key)

    def accel(self, x, v):
        c = self.c
        F = model.force_power(c.p, x, v, c.lam, c.x_l) if self.phase == "power" else \
            model.force_return(c.p, x, v, c.lam)
        return np.asarray(F, dtype=float) / c.p.m_s

    def run(self, w0: np.ndarray, T: float, end_only: bool = False):
        """Integrate from physical ``w0`` over ``T`` seconds (a generator: it yields the
        :class:`Request` and is sent its answer)."""
        c = self.c
        xm = c.p.x_m
        sc = np.tile([xm, xm / T], len(w0) // 2)
        c.calls += 1
        got = yield Request(self.key, end_only, w0 / sc,
                            np.array([c.lam, T, c.x_l] + c.nom + c.pv))
        if isinstance(got, str):
            raise CycleFailure(Cause.INTEGRATOR_FAILURE, f"CVODES failed on the {self.phase} "
                               f"stroke ({got})")
        xf, qf = got
        w = xf * sc[:, None]
        if not np.all(np.isfinite(w)):
            raise CycleFailure(Cause.INTEGRATOR_FAILURE,
                               f"non-finite state on the {self.phase} stroke")
        return (T if end_only else T * self.frac), w, qf[0]

    def _head_check(self, x):
        c = self.c
        if self.sign > 0 and np.max(x) > c.x_head_r:
            raise CycleFailure(Cause.INTO_HEAD, "the power stroke runs into the kickback head "
                               f"x_mr = {kick_head(c.p)!r} m: lam is too small (or the heat "
                               "too large) for these parameters")
        if self.sign < 0 and np.min(x) < c.x_head_l:
            raise CycleFailure(Cause.INTO_HEAD, "the return stroke runs into the left head "
                               f"-x_m = {-c.p.x_m!r} m: lam is too large for these parameters")

    def stroke(self, w_start: np.ndarray, T0: float):
        """Integrate from rest at ``w_start`` to the first turn; see the module docstring
        (a generator of :class:`Request`).

        Returns (t_turn, w_turn (physical, v = 0), t, x, v samples, integral of v^2, v_peak).
        """
        s = self.sign
        N = len(self.frac)
        for _attempt in range(6):
            ts, ws, qs = [np.zeros(1)], [w_start[:, None]], [np.zeros(1)]
            t_off, q_off, w0, T = 0.0, 0.0, w_start, T0
            beyond = None
            for _chunk in range(40):
                t, w, q = yield from self.run(w0, T)
                self._head_check(w[0])
                ts.append(t_off + t); ws.append(w); qs.append(q_off + q)
                if np.any(s * w[1] <= 0):
                    break
                # a turn just past the chunk's end: Newton from its last point (stroke.py)
                h = t[-1] - t[-2]
                a2 = s * self.accel(w[0, -2:], w[1, -2:])
                beyond = turn_after(h, s * w[1, -2], a2[0], s * w[1, -1], a2[1],
                                     1.0 + 4 * T / N / h)
                if beyond is not None:
                    break
                t_off, q_off, w0 = t_off + T, q_off + q[-1], w[:, -1]
                T = next_chunk(T, s * w[1, -1], a2[1])
            else:
                raise CycleFailure(Cause.OVERDAMPED, f"the {self.phase} stroke has no turning "
                                   "point: the load and viscous friction overdamp it (it creeps "
                                   "to its rest point); lower c_e or c_f")
            t, w, q = np.concatenate(ts), np.concatenate(ws, axis=1), np.concatenate(qs)
            # the last point with s v > 0
            k = w.shape[1] - 1 if beyond is not None else int(np.nonzero(s * w[1, 1:] <= 0)[0][0])
            if k >= N // 8:
                break
            T0 = 1.3 * t[k + 1]     # too few points before the turn: a finer first chunk
        else:
            raise CycleFailure(Cause.INTEGRATOR_FAILURE,
                               f"the {self.phase} stroke's turning point bracket did not settle")
        wk, tk, qk = w[:, k], t[k], q[k]
        if beyond is not None:
            lo, hi, d = 0.0, math.inf, beyond
        else:
            a = self.accel(w[0, k:k + 2], w[1, k:k + 2])
            lo, hi = 0.0, t[k + 1] - tk
            d = hermite_root(hi, s * wk[1], s * a[0], s * w[1, k + 1], s * a[1])
        for _newton in range(100):
            _, wd, qd = yield from self.run(wk, d, end_only=True)
            x, v = wd[0, -1], wd[1, -1]
            acc = float(self.accel(x, v))
            delta = -v / acc if s * acc < 0 else math.inf
            gap = min(self.c.xr_lim - x, self.c.p.x_m + x)
            if abs(delta) <= 1e-6 * (tk + d) and abs(acc) * delta ** 2 <= 1e-6 * gap:
                break
            lo, hi = (d, hi) if s * v > 0 else (lo, d)
            d = next_time(d, delta, lo, hi)
        else:
            raise CycleFailure(Cause.INTEGRATOR_FAILURE,
                               f"Newton on the {self.phase} stroke's turning time did not converge")
        we = wd[:, -1].copy()
        # Taylor finish to v = 0: x and, to first order in delta, the sensitivities.
        x_turn = x + v * delta + 0.5 * acc * delta ** 2
        if len(we) > 2:
            c = self.c
            sdot = self.rhs(we, [c.lam, c.x_l] + c.nom + c.pv).ravel()
            we[2:] += delta * sdot[2:]
        we[0], we[1] = x_turn, 0.0
        self._head_check(np.array([x_turn]))
        t_turn = tk + d + delta
        keep = t < t_turn
        tt, xx, vv = np.append(t[keep], t_turn), np.append(w[0, keep], x_turn), \
            np.append(w[1, keep], 0.0)
        v2 = float(qk + qd[-1] + v * v * delta)
        v_peak = _peak(tt, s * vv, s * self.accel(xx, vv))
        return t_turn, we, tt, xx, vv, v2, v_peak


class _CycleSim:
    def __init__(self, p: EngineParams, lam: float, x_l: float, free: str, opts: SimOptions,
                 nom, dirs: tuple):
        self.p, self.lam, self.x_l, self.free, self.opts = p, lam, x_l, free, opts
        self.dirs = dirs
        self.pv = list(p.resolved().values())
        self.nom = [float(v) for v in nom]
        self.calls = 0
        self.xr_lim = kick_head(p)
        self.x_head_r = self.xr_lim * (1.0 - HEAD_GAP)
        self.x_head_l = -p.x_m * (1.0 - HEAD_GAP)


def _t_estimate(force, m_s: float, x0: float, x_end: float) -> float:
    """A rough time from rest at ``x0`` to the turn, s (damping ignored), for the first
    chunk's horizon: the work ``W`` of ``force(x)`` (at v = 0) by the trapezoid rule on a
    grid dense near the head ``x_end``, its first root ``x_e``, then ``t = int dx / v``
    with ``v = sqrt(2 W / m_s)`` after a cosine substitution that removes the ``1/sqrt``
    ends. The answer does not depend on it, only the cost; nan if no root is found.
    """
    u = np.linspace(0.0, 1.0, 257)
    x = x0 + (x_end - x0) * (1.0 - (1.0 - u) ** 2 * (1 - 1e-9) - 1e-9)
    f = np.asarray(force(x), dtype=float) * math.copysign(1.0, x_end - x0)
    w = np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.abs(np.diff(x)))))
    j = int(np.argmax(w[1:] <= 0)) + 1
    if not w[j] <= 0:
        return math.nan
    xi = np.abs(x - x0)
    xi_e = xi[j - 1] + (xi[j] - xi[j - 1]) * w[j - 1] / (w[j - 1] - w[j])
    th = (np.arange(32) + 0.5) * math.pi / 32
    ws = np.maximum(np.interp(xi_e * (1 - np.cos(th)) / 2, xi, w), 1e-300)
    return float(np.sum(xi_e / 2 * np.sin(th) / np.sqrt(2 * ws / m_s)) * math.pi / 32)


def check_damping(force, p: EngineParams, x0: float, x_end: float, phase: str) -> None:
    """Raise ``CycleFailure(OVERDAMPED)`` when ``c_e + c_f`` overdamps the stroke: at
    the rest point ``x_eq`` of ``force(x)`` (v = 0) ahead of the start, linearized,
    ``m_s e'' + c e' + k e = 0`` has no oscillation for ``c >= 2 sqrt(k m_s)``, so the
    piston creeps to ``x_eq`` and never turns (CVODES would work for minutes)."""
    c = p.c_e + p.c_f
    if c <= 0:
        return
    u = np.linspace(0.0, 1.0, 257)[1:]
    x = x0 + (x_end - x0) * (1.0 - (1.0 - u) ** 2 * (1 - 1e-9) - 1e-9)   # short of the head
    f = np.asarray(force(x), dtype=float) * math.copysign(1.0, x_end - x0)
    j = int(np.argmax(f <= 0))
    if not f[j] <= 0:
        return
    lo, hi, f_lo = (x[j - 1] if j else x0), x[j], (f[j - 1] if j else math.inf)
    x_eq = lo + (hi - lo) * f_lo / (f_lo - f[j]) if math.isfinite(f_lo) else lo
    # the stiffness there by central differences, and one Newton step on x_eq with it
    # (k moves by ~1e-5 relative over the step: c_crit hardly depends on x_eq)
    h = 1e-6 * abs(x_end - x0)
    fk = np.asarray(force(np.array([x_eq + h, x_eq, x_eq - h])), dtype=float)
    k = -(fk[0] - fk[2]) / (2 * h)
    if k > 0 and lo <= x_eq + fk[1] / k <= hi:
        x_eq += fk[1] / k
    c_crit = 2.0 * math.sqrt(max(k, 0.0) * p.m_s)
    if c >= c_crit:
        raise CycleFailure(Cause.OVERDAMPED, f"the {phase} stroke has no turning point: "
                           f"c_e + c_f = {c:.6g} N s/m overdamps it (critical 2 sqrt(k m_s) = "
                           f"{c_crit:.4g} N s/m at its rest point x = {x_eq:.6g} m, where it "
                           "creeps to rest); lower c_e or c_f, or raise m_s")


def _horizon(force, p: EngineParams, x0: float, x_end: float, f0: float) -> float:
    t = _t_estimate(force, p.m_s, x0, x_end)
    if not (math.isfinite(t) and t > 0):      # the half period of a spring 2 f0 / span
        t = math.pi * math.sqrt(p.m_s * abs(x_end - x0) / (2.0 * abs(f0)))
    return 1.15 * t


class Request(typing.NamedTuple):
    """One integration a cycle asks for: the integrator (``cycle_integrators(*key)``, grid or
    end point) and its scaled start and parameters."""

    key: tuple
    end_only: bool
    x0: np.ndarray
    p: np.ndarray


def serve(req: Request):
    """One request answered by one CVODES call: ``(xf, qf)``, or CVODES's failure flag in
    words (:func:`linear_engine.cvodes.reason`)."""
    try:
        return cycle_integrators(*req.key)[1 if req.end_only else 0](req.x0, req.p)
    except RuntimeError as exc:
        return cvodes.reason(exc, req.key[3].max_num_steps)


def run_steps(steps):
    """Drive a generator of :class:`Request` (a cycle, or a solver made of cycles) to
    its return value, one CVODES call per request."""
    try:
        req = next(steps)
        while True:
            req = steps.send(serve(req))
    except StopIteration as done:
        return done.value


def simulate_cycle(p: EngineParams, lam: float, x_l: float | None = None, *,
                   free: str = "c_e", options: SimOptions | None = None,
                   t_guess: tuple[float, float] | None = None,
                   directions: tuple = DIRECTIONS) -> CycleRun:
    """Integrate one cycle from rest at ``x_l``: heat release, power stroke to ``x_r``,
    scavenging, return stroke to ``x_l_next``.

    Parameters
    ----------
    p : EngineParams
    lam : float
        Bore scale, dimensionless, ``> 0``.
    x_l : float, optional
        Left turning point, m; default ``-x_s``. ``-x_m < x_l < x_mr``.
    free : str
        The key of the second sensitivity direction (see :data:`FREE_KEYS`).
    options : SimOptions, optional
        Integrator options; ``sensitivities=False`` skips the sensitivity
        equations (``dx_r``, ``dx_l_next`` are then nan).
    t_guess : (float, float), optional
        Expected durations of the two strokes, s (e.g. from a nearby cycle);
        any positive values give the same answer, only the cost differs.
    directions : tuple of str
        The sensitivities to integrate, a subset of ``("lam", "free", "x_l")``;
        the others are nan in ``dx_r``, ``dx_l_next`` (fewer cost less).

    Returns
    -------
    CycleRun

    Raises
    ------
    CycleFailure
        When a stroke sticks (``cause = Cause.STICKS``), runs into a head,
        has no turning point, or CVODES fails.
    ParameterError
        On a bad ``lam``, ``x_l`` or ``free``.
    """
    return run_steps(cycle_steps(p, lam, x_l, free=free, options=options, t_guess=t_guess,
                                 directions=directions))


def cycle_steps(p: EngineParams, lam: float, x_l: float | None = None, *, free: str = "c_e",
                options: SimOptions | None = None, t_guess: tuple[float, float] | None = None,
                directions: tuple = DIRECTIONS):
    """:func:`simulate_cycle` as a generator: it yields each integration as a
    :class:`Request`, is sent the answer (:func:`serve`'s) and returns the CycleRun."""
    check_positive("lam", lam)
    lam = float(lam)
    x_l = -p.x_s if x_l is None else float(x_l)
    if not (isinstance(x_l, float) and math.isfinite(x_l)) or not -p.x_m < x_l < kick_head(p):
        raise ParameterError("x_l", x_l, f"must satisfy -x_m < x_l < x_mr "
                             f"(x_m = {p.x_m!r}, x_mr = {kick_head(p)!r})")
    if free not in FREE_KEYS:
        raise ParameterError("free", free, f"must be one of {', '.join(FREE_KEYS)}")
    opts = options or SimOptions()
    dirs = tuple(d for d in DIRECTIONS if d in directions) if opts.sensitivities else ()
    nom = (lam, abs(getattr(p, free)) or 1.0, p.x_m)
    c = _CycleSim(p, lam, x_l, free, opts, nom, dirs)
    A = p.area
    gas = lambda x: float(A * model.pressure_left(p, x) - lam ** 2 * A * model.pressure_kick(p, x))
    F0 = float(model.force_power(p, x_l, 0.0, lam, x_l))
    if F0 <= 0:
        # name what holds the piston: the kickback gas outweighing the push, or friction
        push = F0 + p.f_f
        why = (f"friction f_f = {p.f_f!r} N holds the piston against the gas's push of "
               f"{push:.4g} N" if push > 0 else f"the kickback gas outweighs the push by "
               f"{-push:.4g} N, before friction f_f = {p.f_f!r} N")
        raise CycleFailure(Cause.STICKS, f"no power stroke: the net force at x_L = {x_l!r} m "
                           f"after the heat release is {F0:.4g} N <= 0 ({why}); lower lam or "
                           "f_f, or raise q_in")
    n_s = 2 * len(dirs)
    w0 = np.zeros(2 + n_s)
    w0[0] = x_l
    if "x_l" in dirs:
        w0[2 + 2 * dirs.index("x_l")] = nom[2]      # dx(0)/dx_l = 1, in units of nom
    power, ret = _Phase(c, "power"), _Phase(c, "return")
    f_power = lambda x: model.force_power(p, x, 0.0, lam, x_l)
    check_damping(f_power, p, x_l, kick_head(p), "power")
    lead = horizon_lead(bool(dirs))
    T1 = lead * t_guess[0] if t_guess else _horizon(f_power, p, x_l, kick_head(p), F0)
    t1, w1, tp, xp, vp, v2p, vpk = yield from power.stroke(w0, T1)
    x_r = w1[0]
    g = gas(x_r)
    if abs(g) <= p.f_f or g + p.f_f >= 0:
        raise CycleFailure(Cause.STICKS, f"the piston sticks at x_R = {x_r:.9g} m: the gas "
                           f"force there, {g:.4g} N, does not exceed the friction f_f = "
                           f"{p.f_f!r} N, so no return stroke starts; lower f_f or raise lam")
    w2 = np.zeros_like(w1)
    w2[0] = x_r
    w2[2::2] = w1[2::2]               # the return stroke starts at x_R: dx/dtheta = dx_R/dtheta
    f_return = lambda x: model.force_return(p, x, 0.0, lam)
    check_damping(f_return, p, x_r, -p.x_m, "return")
    T2 = lead * t_guess[1] if t_guess else _horizon(f_return, p, x_r, -p.x_m, g + p.f_f)
    t2, w3, tr, xr, vr, v2r, vrk = yield from ret.stroke(w2, T2)
    idx = [DIRECTIONS.index(d) for d in dirs]
    dx_r, dx_l = np.full(len(DIRECTIONS), math.nan), np.full(len(DIRECTIONS), math.nan)
    dx_r[idx] = w1[2::2] / np.array(nom)[idx]
    dx_l[idx] = w3[2::2] / np.array(nom)[idx]
    return CycleRun(lam, free, x_l, float(x_r), float(w3[0]), float(t1), float(t2),
                    dx_r, dx_l, v2p, v2r, float(vpk), float(vrk),
                    np.concatenate([tp, t1 + tr[1:]]), np.concatenate([xp, xr[1:]]),
                    np.concatenate([vp, vr[1:]]), c.calls)


# -- results ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CycleIterate:
    """One iterate of a cycle solver: the unknowns and the turning points they gave.

    Attributes
    ----------
    lam : float
        Bore scale, dimensionless.
    value : float or None
        The free key's value (design problem), None for an operating point.
    x_l, x_r, x_l_next : float
        Left turning point (start), right turning point, next left turning point, m
        (nan where the cycle failed).
    """

    lam: float
    value: float | None
    x_l: float
    x_r: float
    x_l_next: float


@dataclasses.dataclass(frozen=True, eq=False)
class CycleResult:
    """A periodic cycle (design problem or operating point) and how it was found.

    Attributes
    ----------
    method, problem : str
        The method, and ``"design"`` or ``"operating_point"``.
    free : str or None
        The design problem's second unknown (None for an operating point).
    free_value : float or None
        Its value, in its unit.
    lam : float
        Bore scale, dimensionless.
    x_l, x_r, x_l_next : float
        Left and right turning points of the cycle and the next left turning point, m.
    residual : tuple of float
        ``(x_r - x_r_target, x_l_next - x_l)`` (design) or ``(x_l_next - x_l,)``, m,
        from the re-check simulation.
    converged : bool
        Every residual ``<= tol`` in magnitude, from the re-check, never from a solver's status.
    cause : Cause
        A :class:`~linear_engine.results.Cause` value.
    message : str
        What happened; on failure, the cause and what to try.
    iterations, n_sim : int
        The method's iterations, and cycles simulated (the re-check included).
    time_s : float
        Wall time, s.
    history : tuple of CycleIterate
    tol : float
        Tolerance on the residuals, m.
    lam0, start : float
        The starts of ``lam`` and of the free key (for an operating point ``lam0`` is the
        given ``lam``, ``start`` is None and ``info["x_l0"]`` the start of ``x_l``).
    t_power, t_return : float
        Durations of the power and return strokes, s.
    frequency : float
        ``1 / (t_power + t_return)``, Hz.
    energy_out : float
        Electrical energy per cycle, ``integral of c_e v^2 dt``, J.
    power : float
        ``energy_out * frequency``, W.
    efficiency : float
        ``energy_out / q_in``, dimensionless.
    friction_losses : float
        ``e_viscous + e_coulomb``, J per cycle.
    e_viscous, e_coulomb : float
        ``integral of c_f v^2 dt`` and ``f_f`` times the distance travelled, J per cycle.
    heat_work : float
        Work of the heat term over the power stroke, J (the invariant's right side).
    v_peak_power, v_peak_return, v_peak : float
        Largest speeds on the power stroke, the return stroke and the cycle, m/s.
    p_peak_l : float
        Combustion-chamber pressure at ``x_l`` right after the heat release, Pa.
    p_peak_r : float
        Kickback-chamber pressure at ``x_r``, Pa.
    compression_ratio_l, compression_ratio_r : float
        ``(x_m + x_r) / (x_m + x_l)`` and ``(x_mr - x_l) / (x_mr - x_r)``, dimensionless.
    mu : float
        Multiplier ``d x_l_next / d x_l`` of the return map at fixed ``lam`` and keys
        (from the sensitivities), dimensionless.
    stable : bool
        ``|mu| < 1``.
    t, x, v : ndarray
        Trajectory of both strokes (s, m, m/s).
    info : dict
        Method-specific details.
    """

    method: str
    problem: str
    free: str | None
    free_value: float | None
    lam: float
    x_l: float
    x_r: float
    x_l_next: float
    residual: tuple
    converged: bool
    cause: Cause
    message: str
    iterations: int
    n_sim: int
    time_s: float
    history: tuple
    tol: float
    lam0: float
    start: float | None
    t_power: float = math.nan
    t_return: float = math.nan
    frequency: float = math.nan
    energy_out: float = math.nan
    power: float = math.nan
    efficiency: float = math.nan
    friction_losses: float = math.nan
    e_viscous: float = math.nan
    e_coulomb: float = math.nan
    heat_work: float = math.nan
    v_peak_power: float = math.nan
    v_peak_return: float = math.nan
    v_peak: float = math.nan
    p_peak_l: float = math.nan
    p_peak_r: float = math.nan
    compression_ratio_l: float = math.nan
    compression_ratio_r: float = math.nan
    mu: float = math.nan
    stable: bool = False
    t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    x: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    v: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    info: dict = dataclasses.field(default_factory=dict)

    def to_dict(self, trajectory: bool = True) -> dict:
        """JSON-ready fields (history as dicts, arrays as lists, nan as None)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["history"] = [dataclasses.asdict(h) for h in self.history]
        if not trajectory:
            for k in ("t", "x", "v"):
                d.pop(k)
        return jsonable(d)


def cycle_outputs(p: EngineParams, run: CycleRun) -> dict:
    """The engineering outputs of a simulated cycle (the fields of :class:`CycleResult`)."""
    x_mr = kick_head(p)
    e_out = p.c_e * (run.v2_power + run.v2_return)
    e_visc = p.c_f * (run.v2_power + run.v2_return)
    e_coul = p.f_f * ((run.x_r - run.x_l) + (run.x_r - run.x_l_next))
    period = run.t_power + run.t_return
    A = p.area
    return dict(
        lam=run.lam, x_l=run.x_l, x_r=run.x_r, x_l_next=run.x_l_next,
        t_power=run.t_power, t_return=run.t_return, frequency=1.0 / period,
        energy_out=e_out, power=e_out / period,
        efficiency=e_out / p.q_in if p.q_in > 0 else math.nan,
        friction_losses=e_visc + e_coul, e_viscous=e_visc, e_coulomb=e_coul,
        heat_work=heat_work(p, run.x_l, run.x_r),
        v_peak_power=run.v_peak_power, v_peak_return=run.v_peak_return,
        v_peak=max(run.v_peak_power, run.v_peak_return),
        p_peak_l=float(model.pressure_left(p, run.x_l))
        + p.q_in * (p.n - 1) / (A * (p.x_m + run.x_l)),
        p_peak_r=float(model.pressure_kick(p, run.x_r)),
        compression_ratio_l=(p.x_m + run.x_r) / (p.x_m + run.x_l),
        compression_ratio_r=(x_mr - run.x_l) / (x_mr - run.x_r),
        mu=run.mu, stable=bool(abs(run.mu) < 1), t=run.t, x=run.x, v=run.v)
