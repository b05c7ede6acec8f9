"""Design sensitivities: how each solved output moves with every parameter key
(docs/sensitivity.md).

At a solution the solved unknowns ``u`` satisfy ``R(u, k) = 0``: for the
stroke ``u = lam`` and ``R = x_max(lam; k) - x_s``; for the cycle's design
problem ``u = (lam, free key)`` and ``R = (x_R - x_R*, x_L' - x_L)``. By the
implicit function theorem

    du/dk = -(dR/du)^-1 dR/dk,      dO/dk = dO/dk|_u + dO/du du/dk

for every key ``k`` and output ``O``: one linear solve at the solution, no
re-solves. The partial derivatives come from CVODES forward sensitivities
of each stroke in every parameter direction (CasADi differentiates its
integrator), with the turning times implicit too: a stroke of horizon ``T``
ends where ``v(T; theta) = 0``, so ``dT/dtheta = -(dv/dtheta) / (dv/dT)`` and
``dx_turn/dtheta = dx/dtheta`` (``v = 0`` there). The return stroke starts at
``x_R`` and carries ``dx_R/dtheta`` through the chain rule.

The same derivatives serve :mod:`linear_engine.optimization` (its NLP's
exact first derivatives): :func:`cycle_point` and :func:`stroke_point`.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca
import numpy as np

from . import cvodes, model
from .cycle import simulate_cycle
from .params import EngineParams, ParameterError, kick_head
from .stroke import SimOptions, simulate

__all__ = ["sensitivity", "Sensitivity", "CYCLE_OUTPUTS", "STROKE_OUTPUTS", "cycle_point",
           "stroke_point",
           # for the package's other modules
           "PEAKS", "I_X0", "I_V0", "I_T", "I_LAM", "I_XL", "I_K0", "eval_stroke", "theta_cols"]

KEYS = EngineParams.keys()
#: Outputs of the cycle whose derivatives are available (``mu`` would need
#: second-order sensitivities).
CYCLE_OUTPUTS = ("lam", "x_l", "x_r", "x_l_next", "t_power", "t_return", "frequency",
                 "energy_out", "power", "efficiency", "friction_losses", "e_viscous",
                 "e_coulomb", "heat_work", "v_peak_power", "v_peak_return", "v_peak",
                 "p_peak_l", "p_peak_r", "compression_ratio_l", "compression_ratio_r")
#: Outputs of the stroke problem.
STROKE_OUTPUTS = ("lam", "x_max", "t_turn", "energy_out", "power", "frequency")
PEAKS = ("v_peak_power", "v_peak_return", "v_peak")

# Input vector of one stroke's Function: [x0, v0, T, lam, x_l, keys (resolved) ...].
I_X0, I_V0, I_T, I_LAM, I_XL, I_K0 = 0, 1, 2, 3, 4, 5
_N_IN = I_K0 + len(KEYS)


# -- one stroke, differentiable ------------------------------------------------------
def _force(phase: str, P, x, v, lam, xl):
    return {"power": lambda: model.force_power(P, x, v, lam, xl),
            "return": lambda: model.force_return(P, x, v, lam),
            "stroke": lambda: model.force(P, x, v, lam)}[phase]()


@functools.lru_cache(maxsize=256)
def _integrator(phase: str, cols: tuple, opts: SimOptions) -> cvodes.Evaluator:
    """One stroke with its forward sensitivity equations in the input columns ``cols``
    (``I_T`` excluded: the end state's derivative in the horizon is the ODE itself).

    Physical state ``[x, v, S_x1, S_v1, ...]`` (``S_j = dz/du_j nom_j``) scaled to
    ``[x/x_m, v T/x_m, ...]`` over ``tau in [0, 1]`` so that every component is O(1);
    quadratures ``integral v^2 dt`` and its sensitivities ``integral 2 v S_vj dt``.
    Parameters: the input vector (``I_X0`` ...) and the nominal sizes ``nom``.
    """
    P, pvec = model.symbolic_params()
    lam, T, xl = ca.SX.sym("lam"), ca.SX.sym("T"), ca.SX.sym("x_l")
    nom = ca.SX.sym("nom", len(cols))
    u = ca.vertcat(ca.SX.sym("x0"), ca.SX.sym("v0"), T, lam, xl, pvec)
    n = len(cols)
    z = ca.SX.sym("z", 2)
    S = ca.SX.sym("S", 2, n)
    f = ca.vertcat(z[1], _force(phase, P, z[0], z[1], lam, xl) / P.m_s)
    jz = ca.jacobian(f, z)
    dS = ca.horzcat(*[jz @ S[:, j] + ca.jacobian(f, u[c]) * nom[j] for j, c in enumerate(cols)]) \
        if n else ca.SX(2, 0)
    phys = ca.vertcat(z, ca.vec(S))
    rhs = ca.vertcat(f, ca.vec(dS))
    y = ca.SX.sym("y", 2 + 2 * n)
    unscale = ca.repmat(ca.vertcat(P.x_m, P.x_m / T), 1 + n, 1)
    scale = ca.repmat(ca.vertcat(T / P.x_m, T ** 2 / P.x_m), 1 + n, 1)
    dyn = ca.substitute(scale * rhs, phys, unscale * y)
    v = P.x_m * y[1] / T
    sv = [P.x_m * y[3 + 2 * j] / T for j in range(n)]
    quad = T * ca.vertcat(v ** 2, *[2 * v * s for s in sv])
    # the quadratures (energy, power and their sensitivities) under error control too
    cv = {**cvodes.options(opts), "quad_err_con": True}
    return cvodes.Evaluator(ca.integrator(f"sens_{phase}_{n}", "cvodes", {
        "x": y, "p": ca.vertcat(u, nom), "ode": dyn, "quad": quad}, 0.0, [1.0], cv), quad=True)


def _nominal(u: np.ndarray, cols: tuple, x_m: float) -> list:
    nom = []
    for c in cols:
        size = abs(u[c])
        nom.append(x_m if c in (I_X0, I_XL) else size if size > 0 else 1.0)
    return nom


def eval_stroke(phase: str, u: np.ndarray, cols: tuple, opts: SimOptions):
    """``out = [x, v, integral v^2 dt]`` after ``u[I_T]`` seconds from ``(u[I_X0], u[I_V0])``
    and ``J (3, len(cols))``, its derivatives per unit of each input column."""
    u = np.asarray(u, dtype=float)
    sens = tuple(c for c in cols if c != I_T)
    xm, T = u[I_K0 + KEYS.index("x_m")], u[I_T]
    nom = _nominal(u, sens, xm)
    y0 = np.zeros(2 + 2 * len(sens))
    y0[0], y0[1] = u[I_X0] / xm, u[I_V0] * T / xm
    for j, c in enumerate(sens):
        if c == I_X0:
            y0[2 + 2 * j] = nom[j] / xm         # dx(0)/dx0 = 1, in units of nom
        elif c == I_V0:
            y0[3 + 2 * j] = nom[j] * T / xm
    yf, qf = (a.ravel() for a in _integrator(phase, sens, opts)(y0, np.concatenate([u, nom])))
    phys = yf * np.tile([xm, xm / T], 1 + len(sens))
    x, v = phys[0], phys[1]
    out = np.array([x, v, qf[0]])
    J = np.zeros((3, len(cols)))
    for j, c in enumerate(cols):
        if c == I_T:
            m_s = u[I_K0 + KEYS.index("m_s")]
            a = float(_force(phase, _params_of(u), x, v, u[I_LAM], u[I_XL])) / m_s
            J[:, j] = [v, a, v * v]
        else:
            k = sens.index(c)
            J[:, j] = np.array([phys[2 + 2 * k], phys[3 + 2 * k], qf[1 + k]]) / nom[k]
    return out, J


def _params_of(u: np.ndarray):
    """The keys of an input vector as an object with attributes (resolved values)."""
    import types
    return types.SimpleNamespace(**dict(zip(KEYS, (float(a) for a in u[I_K0:]))))


def _turn(phase: str, u: np.ndarray, cols: tuple, opts: SimOptions, accel) -> tuple:
    """The turn of a stroke of horizon ``u[I_T]`` (``v = 0`` there, to the caller's
    accuracy): values ``(x_turn, T, q)`` and their derivatives in ``cols`` (``I_T``
    excluded) with ``T`` implicit: ``dT = -(dv/dc) / a``."""
    full = tuple(cols) + (I_T,)
    out, J = eval_stroke(phase, u, full, opts)
    a = float(accel(out[0], out[1]))
    dT = -J[1, :-1] / J[1, -1] if J[1, -1] != 0 else np.full(len(cols), math.nan)
    dx = J[0, :-1] + J[0, -1] * dT
    dq = J[2, :-1] + J[2, -1] * dT
    return out, a, dx, dT, dq


def _peak_time(phase: str, u: np.ndarray, t0: float, opts: SimOptions, accel, jerk) -> float:
    """The time of the largest speed (``a = 0``) near ``t0``, by Newton."""
    t = t0
    for _ in range(20):
        w = u.copy()
        w[I_T] = t
        out, _ = eval_stroke(phase, w, (), opts)
        a, j = float(accel(out[0], out[1])), float(jerk(out[0], out[1]))
        if j == 0:
            break
        step = -a / j
        t += step
        # v is stationary at the peak: an error dt in its time moves v by ~ j dt^2 / 2
        if abs(step) <= 1e-8 * t:
            break
    return t


# -- the theta directions -------------------------------------------------------------
def theta_cols(name: str, phase: str) -> tuple:
    """Columns of a stroke's input vector that the direction ``name`` moves."""
    if name == "lam":
        return (I_LAM,)
    if name == "x_l":
        return (I_X0, I_XL) if phase == "power" else ()
    if name == "x0" and phase == "stroke":
        return (I_X0, I_K0 + KEYS.index("x0"))
    return (I_K0 + KEYS.index(name),)


@dataclasses.dataclass(frozen=True, eq=False)
class Point:
    """One evaluated stroke or cycle: values ``y`` and ``dy/dtheta`` in ``dirs``.

    Attributes
    ----------
    y : dict
        ``x_r, x_l_next, t_power, t_return, v2_power, v2_return`` (cycle; with
        ``v_peak_power, v_peak_return`` when asked) or ``x_max, t_turn, v2`` (stroke).
    dy : dict
        For each name of ``y``, an array over ``dirs`` (per unit of each).
    dirs : tuple of str
        ``lam``, resolved keys and (cycle) ``x_l``.
    theta : dict
        The values of every direction at the point.
    run : object
        The library's simulation at the point (CycleRun or SimResult).
    """

    y: dict
    dy: dict
    dirs: tuple
    theta: dict
    run: object


def _combine(J: np.ndarray, cols: tuple, dirs: tuple, phase: str, extra: dict | None = None
             ) -> np.ndarray:
    """Per direction, the sum of the columns it moves (plus ``extra[name]`` columns)."""
    out = np.zeros((J.shape[0], len(dirs)))
    for j, d in enumerate(dirs):
        for c in theta_cols(d, phase):
            out[:, j] += J[:, cols.index(c)]
    return out


def _theta(p: EngineParams, lam: float, x_l: float | None = None) -> dict:
    th = {"lam": float(lam), **p.resolved()}
    if x_l is not None:
        th["x_l"] = float(x_l)
    return th


def cycle_point(p: EngineParams, lam: float, x_l: float, dirs: tuple,
                options: SimOptions | None = None, peaks: bool = False,
                t_guess=None, run=None) -> Point:
    """The cycle from rest at ``x_l`` with the derivatives of its turning points,
    stroke times and ``integral v^2 dt`` of each stroke in the directions ``dirs``
    (names among ``lam``, the keys, ``x_l``; keys as resolved values).

    ``run``: the library's cycle at the same point, if already simulated.
    Raises CycleFailure as :func:`~linear_engine.cycle.simulate_cycle` does.
    """
    opts = options or SimOptions()
    plain = dataclasses.replace(opts, sensitivities=False)
    if run is None:
        run = simulate_cycle(p, lam, x_l, options=plain, t_guess=t_guess)
    pv = list(p.resolved().values())
    acc_p = lambda x, v: float(model.force_power(p, x, v, lam, x_l)) / p.m_s
    acc_r = lambda x, v: float(model.force_return(p, x, v, lam)) / p.m_s
    y = {k: getattr(run, k) for k in _Y_CYCLE[:6]}
    dy = {k: np.zeros(len(dirs)) for k in _Y_CYCLE}
    u1 = np.array([x_l, 0.0, run.t_power, lam, x_l] + pv)
    u2 = np.array([run.x_r, 0.0, run.t_return, lam, x_l] + pv)
    cols1 = tuple(sorted({c for d in dirs for c in theta_cols(d, "power")}))
    cols2 = tuple(sorted({c for d in dirs for c in theta_cols(d, "return")} | {I_X0}))
    cd = lambda arr, ph, cols: _combine(np.atleast_2d(arr), cols, dirs, ph)[0]

    def chain(arr):
        """A return-stroke derivative: direct, plus through its start x_R."""
        return cd(arr, "return", cols2) + arr[cols2.index(I_X0)] * dy["x_r"]

    if dirs:
        _, _, dx1, dT1, dq1 = _turn("power", u1, cols1, opts, acc_p)
        dy["x_r"], dy["t_power"], dy["v2_power"] = (cd(a, "power", cols1)
                                                    for a in (dx1, dT1, dq1))
        _, _, dx2, dT2, dq2 = _turn("return", u2, cols2, opts, acc_r)
        dy["x_l_next"], dy["t_return"], dy["v2_return"] = (chain(a) for a in (dx2, dT2, dq2))
    if peaks:
        # at the peak a = 0, so dv_peak/dtheta = dv/dtheta at the peak's time
        for ph, u, cols, acc, T, key in (("power", u1, cols1, acc_p, run.t_power,
                                          "v_peak_power"),
                                         ("return", u2, cols2, acc_r, run.t_return,
                                          "v_peak_return")):
            s = 1.0 if ph == "power" else -1.0
            k = np.nonzero(run.t <= run.t_power)[0] if ph == "power" else \
                np.nonzero(run.t >= run.t_power)[0]
            i = k[int(np.argmax(s * run.v[k]))]        # the sampled peak: Newton's start
            t0 = run.t[i] - (0.0 if ph == "power" else run.t_power)
            h = 1e-7 * T
            jerk = (lambda acc: lambda x, v: (acc(x + h * v, v + h * acc(x, v))
                                              - acc(x, v)) / h)(acc)
            tp = _peak_time(ph, u, min(max(t0, 1e-9 * T), T), opts, acc, jerk)
            w = u.copy()
            w[I_T] = tp
            out, J = eval_stroke(ph, w, cols if dirs else (), opts)
            y[key] = s * float(out[1])
            if dirs:
                dy[key] = cd(J[1], ph, cols) if ph == "power" else -chain(J[1])
    return Point(y, dy, tuple(dirs), _theta(p, lam, x_l), run)


def stroke_point(p: EngineParams, lam: float, dirs: tuple, options: SimOptions | None = None,
                 t_guess=None, run=None) -> Point:
    """The stroke from rest at ``x0`` with ``dx_max``, ``dt_turn`` and ``d(integral v^2 dt)``
    in the directions ``dirs`` (``lam`` and keys); ``run``: the library's stroke there,
    if already simulated."""
    opts = options or SimOptions()
    if run is None:
        run = simulate(p, lam, options=dataclasses.replace(opts, sensitivities=False),
                       t_guess=t_guess)
    if not run.moves:
        raise ParameterError("lam", lam, "the piston does not move at this lam (net force "
                             "at x0 <= 0): no stroke to differentiate")
    if not dirs:
        v2 = run.energy_out / p.c_e if p.c_e > 0 else 0.0     # only c_e v2 is used then
        return Point({"x_max": run.x_max, "t_turn": run.t_turn, "v2": v2},
                     {k: np.zeros(0) for k in _Y_STROKE}, (), _theta(p, lam), run)
    pv = list(p.resolved().values())
    acc = lambda x, v: float(model.force(p, x, v, lam)) / p.m_s
    u = np.array([p.x0, 0.0, run.t_turn, lam, 0.0] + pv)
    cols = tuple(sorted({c for d in dirs for c in theta_cols(d, "stroke")}))
    out, a, dx, dT, dq = _turn("stroke", u, cols, opts, acc)
    cd = lambda arr: _combine(np.atleast_2d(arr), cols, dirs, "stroke")[0]
    v2 = run.energy_out / p.c_e if p.c_e > 0 else float(out[2])
    return Point({"x_max": run.x_max, "t_turn": run.t_turn, "v2": v2},
                 {"x_max": cd(dx), "t_turn": cd(dT), "v2": cd(dq)}, tuple(dirs),
                 _theta(p, lam), run)


# -- outputs as functions of (theta, y) ---------------------------------------------
_Y_CYCLE = ("x_r", "x_l_next", "t_power", "t_return", "v2_power", "v2_return",
            "v_peak_power", "v_peak_return")
_Y_STROKE = ("x_max", "t_turn", "v2")


@functools.lru_cache(maxsize=4)
def _output_function(problem: str) -> tuple:
    """``(theta, y) -> outputs`` in SX and its Jacobian; the formulas of
    :func:`~linear_engine.cycle.cycle_outputs` (cycle) or of ``SolveResult`` (stroke)."""
    P, pvec = model.symbolic_params()
    lam = ca.SX.sym("lam")
    names_y = _Y_CYCLE if problem == "cycle" else _Y_STROKE
    ys = {n: ca.SX.sym(n) for n in names_y}
    if problem == "cycle":
        xl = ca.SX.sym("x_l")
        theta = ca.vertcat(lam, pvec, xl)
        x_r, x_ln = ys["x_r"], ys["x_l_next"]
        v2 = ys["v2_power"] + ys["v2_return"]
        period = ys["t_power"] + ys["t_return"]
        e_out, e_visc = P.c_e * v2, P.c_f * v2
        e_coul = P.f_f * ((x_r - xl) + (x_r - x_ln))
        A = model.area(P)
        o = dict(lam=lam, x_l=xl, x_r=x_r, x_l_next=x_ln, t_power=ys["t_power"],
                 t_return=ys["t_return"], frequency=1 / period, energy_out=e_out,
                 power=e_out / period, efficiency=e_out / P.q_in,
                 friction_losses=e_visc + e_coul, e_viscous=e_visc, e_coulomb=e_coul,
                 heat_work=P.q_in * (1 - ((P.x_m + xl) / (P.x_m + x_r)) ** (P.n - 1)),
                 v_peak_power=ys["v_peak_power"], v_peak_return=ys["v_peak_return"],
                 v_peak=ca.fmax(ys["v_peak_power"], ys["v_peak_return"]),
                 p_peak_l=model.pressure_left(P, xl) + P.q_in * (P.n - 1) / (A * (P.x_m + xl)),
                 p_peak_r=model.pressure_kick(P, x_r),
                 compression_ratio_l=(P.x_m + x_r) / (P.x_m + xl),
                 compression_ratio_r=(kick_head(P) - xl) / (kick_head(P) - x_r))
        names = CYCLE_OUTPUTS
    else:
        theta = ca.vertcat(lam, pvec)
        e_out = P.c_e * ys["v2"]
        o = dict(lam=lam, x_max=ys["x_max"], t_turn=ys["t_turn"], energy_out=e_out,
                 power=e_out / ys["t_turn"], frequency=0.5 / ys["t_turn"])
        names = STROKE_OUTPUTS
    yv = ca.vertcat(*ys.values())
    out = ca.vertcat(*[o[n] for n in names])
    f = ca.Function(f"outputs_{problem}", [theta, yv],
                    [out, ca.jacobian(out, theta), ca.jacobian(out, yv)])
    return f, names, names_y


def outputs_of(problem: str, point: Point) -> tuple[dict, dict]:
    """Every output's value and its derivative over ``point.dirs`` (arrays), with the
    point's unknowns held fixed (the caller adds the implicit part)."""
    f, names, names_y = _output_function(problem)
    th_names = ("lam",) + KEYS + (("x_l",) if problem == "cycle" else ())
    theta = [point.theta[n] for n in th_names]
    yv = [point.y.get(n, math.nan) for n in names_y]
    val, dth, dyv = (np.array(a) for a in f(theta, yv))
    val = val.ravel()
    # directions that are not parameters (e.g. a stroke's duration) move y only
    direct = np.column_stack([dth[:, th_names.index(d)] if d in th_names
                              else np.zeros(len(val)) for d in point.dirs]) \
        if point.dirs else np.zeros((len(val), 0))
    dyy = np.array([point.dy.get(n, np.full(len(point.dirs), math.nan)) for n in names_y])
    # nan rows of y that an output does not use must not poison it
    contrib = np.where(dyv[:, :, None] == 0, 0.0, dyv[:, :, None] * dyy[None, :, :]).sum(1)
    deriv = direct + contrib
    return dict(zip(names, val)), {n: deriv[i] for i, n in enumerate(names)}


# -- the result ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Sensitivity:
    """Derivatives of a solved problem's outputs with respect to every parameter key.

    Attributes
    ----------
    problem : str
        ``"stroke"`` or ``"cycle"``.
    free : str or None
        The cycle's free key (an output, so not among ``keys``).
    outputs : tuple of str
    keys : tuple of str
        The parameter keys differentiated against.
    values : dict
        Each output's value at the solution (in its unit).
    params : dict
        Each key's value at the solution.
    matrix : ndarray (len(outputs), len(keys))
        ``d output / d key``, in the output's unit per the key's unit.
    solution : object
        The solve the derivatives are taken at (SolveResult or CycleResult).
    """

    problem: str
    free: str | None
    outputs: tuple
    keys: tuple
    values: dict
    params: dict
    matrix: np.ndarray
    solution: object

    def derivative(self, out: str, key: str) -> float:
        """``d out / d key`` (the output's unit per the key's unit)."""
        return float(self.matrix[self._i(out), self._j(key)])

    def elasticity(self, out: str, key: str) -> float:
        """``(d out / d key) (key / out)``, dimensionless; nan where the key's value or
        the output is zero (no relative change is defined)."""
        v, k = self.values[self._o(out)], self.params[self._k(key)]
        if v == 0 or k == 0:
            return math.nan
        return self.derivative(out, key) * k / v

    def table(self) -> list[dict]:
        """One row per (output, key): value, key value, derivative, elasticity."""
        return [dict(output=o, key=k, value=self.values[o], key_value=self.params[k],
                     derivative=self.derivative(o, k), elasticity=self.elasticity(o, k))
                for o in self.outputs for k in self.keys]

    def to_dict(self) -> dict:
        from .io import jsonable
        return jsonable(dict(problem=self.problem, free=self.free, outputs=list(self.outputs),
                             keys=list(self.keys), values=self.values, params=self.params,
                             derivative={o: {k: self.derivative(o, k) for k in self.keys}
                                         for o in self.outputs},
                             elasticity={o: {k: self.elasticity(o, k) for k in self.keys}
                                         for o in self.outputs}))

    def _o(self, out):
        if out not in self.outputs:
            raise ParameterError("output", out, f"must be one of {', '.join(self.outputs)}")
        return out

    def _k(self, key):
        if key not in self.keys:
            raise ParameterError("key", key, f"must be one of {', '.join(self.keys)}")
        return key

    def _i(self, out):
        return self.outputs.index(self._o(out))

    def _j(self, key):
        return self.keys.index(self._k(key))


def key_directions(p: EngineParams, key: str, dirs: tuple, follows_x_s: bool) -> np.ndarray:
    """The direction in ``dirs`` (resolved keys, ``x_l``) that changing ``key`` moves:
    an unset ``x_mr``/``n_r`` follows ``x_m``/``n``; with ``follows_x_s`` the cycle's
    left target ``x_l = -x_s`` follows ``x_s``."""
    e = np.zeros(len(dirs))
    e[dirs.index(key)] = 1.0
    if key == "x_m" and p.x_mr is None:
        e[dirs.index("x_mr")] += 1.0
    if key == "n" and p.n_r is None:
        e[dirs.index("n_r")] += 1.0
    if key == "x_s" and follows_x_s and "x_l" in dirs:
        e[dirs.index("x_l")] -= 1.0
    return e


def _check_outputs(outputs, valid: tuple, default: tuple) -> tuple:
    if outputs is None:
        return default
    if isinstance(outputs, str):
        outputs = (outputs,)
    outputs = tuple(outputs)
    for o in outputs:
        if o not in valid:
            raise ParameterError("outputs", o, f"must be outputs of the problem: "
                                 f"{', '.join(valid)}")
    if not outputs:
        raise ParameterError("outputs", outputs, "must name at least one output")
    return outputs


def sensitivity(p: EngineParams, problem: str = "stroke", outputs=None, *,
                free: str = "c_e", x_l: float | None = None, x_r: float | None = None,
                keys=None, tol: float | None = None, options: SimOptions | None = None,
                solution=None) -> Sensitivity:
    """Derivatives of the solved outputs with respect to every parameter key, by the
    implicit function theorem at the solution (one linear solve, no re-solves).

    Parameters
    ----------
    p : EngineParams
    problem : {"stroke", "cycle"}
        The stroke (``lam`` with ``x_max = x_s``) or the cycle's design problem
        (``lam`` and ``free`` with turning points ``x_l``, ``x_r``).
    outputs : sequence of str, optional
        Default ``("lam", "t_turn")`` (stroke), ``("lam", free, "frequency", "power",
        "efficiency")`` (cycle). See :data:`STROKE_OUTPUTS`, :data:`CYCLE_OUTPUTS`.
    free, x_l, x_r : optional
        The cycle's free key and targets (m), as for :func:`~linear_engine.solve_cycle`;
        with the default targets ``-x_s``, ``+x_s`` the derivative in ``x_s`` moves them.
    keys : sequence of str, optional
        Keys to differentiate against; default every key (but the free one).
    tol : float, optional
        Tolerance of the solve (m); default the solver's.
    options : SimOptions, optional
    solution : SolveResult or CycleResult, optional
        An existing converged solve of the same problem to differentiate at.

    Returns
    -------
    Sensitivity

    Raises
    ------
    ParameterError
        On a bad problem, output or key, or a solve that did not converge (its
        message says why).
    """
    from .cycle_solvers import solve_cycle
    from .solvers import solve
    if problem not in ("stroke", "cycle"):
        raise ParameterError("problem", problem, "must be 'stroke' or 'cycle'")
    opts = options or SimOptions()
    if problem == "cycle":
        outs = _check_outputs(outputs, CYCLE_OUTPUTS + (free,),
                              ("lam", free, "frequency", "power", "efficiency"))
    else:
        outs = _check_outputs(outputs, STROKE_OUTPUTS, ("lam", "t_turn"))
    all_keys = tuple(k for k in KEYS if not (problem == "cycle" and k == free))
    if keys is None:
        keys = all_keys
    keys = tuple([keys] if isinstance(keys, str) else keys)
    for k in keys:
        if k not in all_keys:
            raise ParameterError("keys", k, f"must be keys of the problem: {', '.join(all_keys)}")
    kw = {} if tol is None else {"tol": tol}
    if problem == "stroke":
        sol = solution or solve(p, sim_options=opts, **kw)
        if not sol.converged:
            raise ParameterError("p", "stroke", f"the stroke solve did not converge: {sol.message}")
        dirs = ("lam",) + KEYS
        pt = stroke_point(p, sol.lam, dirs, opts)
        vals, der = outputs_of("stroke", pt)
        R_u = pt.dy["x_max"][0]
        psol = p
        mat = np.zeros((len(outs), len(keys)))
        for j, k in enumerate(keys):
            e = key_directions(p, k, dirs, False)
            dR = pt.dy["x_max"] @ e - (1.0 if k == "x_s" else 0.0)
            du = -dR / R_u
            for i, o in enumerate(outs):
                mat[i, j] = der[o] @ e + der[o][0] * du
    else:
        sol = solution or solve_cycle(p, free=free, x_l=x_l, x_r=x_r, options=opts, **kw)
        if not sol.converged:
            raise ParameterError("p", "cycle", f"the cycle solve did not converge: {sol.message}")
        psol = p.replace(**{free: sol.free_value})
        dirs = ("lam",) + KEYS + ("x_l",)
        peaks = any(o in PEAKS for o in outs)
        pt = cycle_point(psol, sol.lam, sol.x_l, dirs, opts, peaks=peaks,
                         t_guess=(sol.t_power, sol.t_return))
        vals, der = outputs_of("cycle", pt)
        vals[free] = sol.free_value
        iu = [0, dirs.index(free)]
        Jr = np.array([pt.dy["x_r"], pt.dy["x_l_next"] - np.eye(len(dirs))[dirs.index("x_l")]])
        Ju = Jr[:, iu]
        mat = np.zeros((len(outs), len(keys)))
        for j, k in enumerate(keys):
            e = key_directions(psol, k, dirs, x_l is None)
            target = np.array([1.0 if (k == "x_s" and x_r is None) else 0.0, 0.0])
            du = -np.linalg.solve(Ju, Jr @ e - target)
            for i, o in enumerate(outs):
                if o == free:
                    mat[i, j] = du[1]
                else:
                    mat[i, j] = der[o] @ e + der[o][iu] @ du
    return Sensitivity(problem, free if problem == "cycle" else None, outs, keys,
                       {o: float(vals[o]) for o in outs},
                       {k: float(psol.resolved()[k]) for k in keys}, mat, sol)
