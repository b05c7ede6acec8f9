"""Parametric design optimization with exact first derivatives (docs/optimization.md).

    maximize (or minimize)  O(lam, k_free, k_1 .. k_n)
    over lam, the free key and the varied keys k_1 .. k_n (within their bounds)
    subject to    x_R = x_R*,  x_L' = x_L              (the periodic cycle)
                  or x_max = x_s                       (problem="stroke")
                  c_i(...) <= or >= value_i            (any cycle output)

``lam`` and the free key are unknowns of the NLP with the varied keys: no inner
solve. Every function of the NLP comes from one simulated cycle, and its
Jacobian from forward sensitivities through both strokes in the directions of
every unknown (:func:`~linear_engine.sensitivities.cycle_point`), embedded in
CasADi's ``nlpsol`` (IPOPT) as a Callback with a Jacobian, as
:mod:`linear_engine.xmax` does for ``x_max(lam)``. The Hessian is IPOPT's
limited-memory approximation (second-order sensitivities would cost the
directions squared per iteration). The answer is re-checked by solving the
optimal design's cycle afresh (or solving its stroke): ``converged`` is
that re-check plus the constraints, never IPOPT's status alone.

``method="slsqp"`` is the baseline a user writes by hand: SciPy's SLSQP on the
same scaled NLP with finite-difference gradients of plain simulations.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import sys
import time

import casadi as ca
import numpy as np

from .cycle import CycleFailure
from .limits import IntegrationError
from .params import EngineParams, ParameterError
from .io import jsonable
from .results import Cause
from .statuses import IPOPT_SUCCESS, ipopt_status
from .sensitivities import (CYCLE_OUTPUTS, KEYS, STROKE_OUTPUTS, PEAKS, cycle_point,
                            key_directions, outputs_of, stroke_point)
from .stroke import SimOptions

__all__ = ["optimize", "OptimizationResult", "OBJECTIVES"]

#: Objectives the issue names; any output of the problem may be one.
OBJECTIVES = ("power", "efficiency", "energy_out", "frequency")
_OPS = ("<=", ">=")
#: Tolerance on the periodicity (or stroke) residuals at the optimum, m.
DEFAULT_TOL = 1e-10


@dataclasses.dataclass(frozen=True, eq=False)
class OptimizationResult:
    """An optimal design and how it was found.

    Attributes
    ----------
    method : str
        ``"ipopt"`` or ``"slsqp"``.
    problem : str
        ``"cycle"`` or ``"stroke"``.
    objective_name : str
    sense : str
        ``"maximize"`` or ``"minimize"``.
    objective : float
        The objective's value at the optimum, in its unit.
    optimum : dict
        Every key at the optimum (the free key and the varied keys set), SI units.
    lam : float
        Bore scale at the optimum, dimensionless.
    free : str or None
        The cycle's free key (None for the stroke).
    varied : dict
        The varied keys' optimal values.
    outputs : dict
        Every output of the optimal cycle (or stroke) from the re-check solve.
    constraints : dict
        ``name -> (op, value, achieved)``.
    binding : tuple of str
        Constraints and varied-key bounds active at the optimum (``"x_m>=0.024"``).
    multipliers : dict
        For each binding name, ``d objective / d bound``: how much the optimal
        objective moves per unit of the bound (objective's unit per the bound's).
    iterations : int
    n_sim : int
        Cycles (or strokes) simulated, the re-check included (the durations
        formulation: fixed-horizon cycles).
    n_jacobian : int
        Jacobian evaluations: the sensitivity equations integrated along a cycle
        (counted in ``n_sim`` only when the cycle was not simulated already).
    time_s : float
    converged : bool
        The method stopped at an optimum, the re-check solve of the optimal design
        converged to the same ``lam``, and every constraint holds.
    cause : Cause
        A :class:`~linear_engine.results.Cause` value.
    message : str
    history : tuple of float
        The objective at each iteration's accepted point.
    check : object
        The re-check (CycleResult or SolveResult).
    """

    method: str
    problem: str
    objective_name: str
    sense: str
    objective: float
    optimum: dict
    lam: float
    free: str | None
    varied: dict
    outputs: dict
    constraints: dict
    binding: tuple
    multipliers: dict
    iterations: int
    n_sim: int
    n_jacobian: int
    time_s: float
    converged: bool
    cause: Cause
    message: str
    history: tuple
    check: object = None

    def to_dict(self) -> dict:
        """JSON-ready fields (the re-check as its own dict without trajectory)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "check"}
        d["outputs"] = {k: v for k, v in self.outputs.items() if not isinstance(v, np.ndarray)}
        return jsonable(d)


# -- input checks -------------------------------------------------------------------
def _number(key, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ParameterError(key, value, "must be a finite number")
    return float(value)


def _check_vary(p: EngineParams, vary, free) -> dict:
    if not isinstance(vary, dict) or not vary:
        raise ParameterError("vary", vary, "must map at least one key to its bounds (lo, hi)")
    out = {}
    for key, bounds in vary.items():
        if key == "lam":
            raise ParameterError("vary", key, "lam is always an unknown of the problem; vary keys")
        if key not in KEYS:
            raise ParameterError("vary", key, f"unknown key; valid keys: {', '.join(KEYS)}")
        if free is not None and key == free:
            raise ParameterError("vary", key, f"is the free key (free={free!r}): a key cannot be "
                                 "both free and varied; free another key or do not vary it")
        try:
            lo, hi = bounds
        except (TypeError, ValueError):
            raise ParameterError(f"vary {key}", bounds, "must be two bounds (lo, hi)") from None
        lo, hi = _number(f"vary {key} lo", lo), _number(f"vary {key} hi", hi)
        if not lo < hi:
            raise ParameterError(f"vary {key}", (lo, hi), "must have lo < hi (the bounds are empty)")
        for b in (lo, hi):
            try:
                p.replace(**{key: b})
            except ParameterError as exc:
                raise ParameterError(f"vary {key}", (lo, hi), f"bound {b!r} breaks the key's "
                                     f"rule ({exc.rule})") from None
        out[key] = (lo, hi)
    return out


def _check_name(what: str, name, valid: tuple) -> str:
    if name not in valid:
        raise ParameterError(what, name, f"must be an output of the problem: {', '.join(valid)}")
    return name


def _check_constraints(constraints, valid: tuple) -> dict:
    if constraints is None:
        return {}
    if not isinstance(constraints, dict):
        raise ParameterError("constraints", constraints, "must map output names to (op, value)")
    out = {}
    for name, spec in constraints.items():
        _check_name("constraint", name, valid)
        try:
            op, value = spec
        except (TypeError, ValueError):
            raise ParameterError(f"constraint {name}", spec, "must be (op, value) with op "
                                 "'<=' or '>='") from None
        if op not in _OPS:
            raise ParameterError(f"constraint {name}", op, "op must be '<=' or '>='")
        value = _number(f"constraint {name}", value)
        if value == 0:
            raise ParameterError(f"constraint {name}", value, "must be nonzero (constraints are "
                                 "scaled by their value)")
        out[name] = (op, value)
    return out


# -- the NLP's functions --------------------------------------------------------------
class _Problem:
    """The scaled NLP: unknowns ``z = [lam, free, varied...] / scale``; functions
    ``F(z) = [residuals / x_s, objective / |objective at start|, constraints scaled by
    their values]``, from one simulation per point (memoized), Jacobian on request."""

    def __init__(self, p, problem, free, vary, start, obj, sense, cons, x_l, x_r, opts,
                 progress, durations=None):
        self.p, self.problem, self.free, self.opts = p, problem, free, opts
        #: durations formulation: the strokes' durations are unknowns too, with their
        #: turning conditions v = 0 as equality constraints (no turning-point search)
        self.durations = durations is not None
        self.vary, self.obj, self.sense, self.cons = vary, obj, sense, cons
        self.x_l_given, self.x_r_given = x_l, x_r
        self.names = ["lam"] + ([free] if problem == "cycle" else []) + list(vary)
        self.n_keys = len(self.names)
        if self.durations:
            self.names += ["T1", "T2"] if problem == "cycle" else ["T1"]
            start = list(start) + list(durations)
        self.n_sim = 0
        self.n_jacobian = 0         # sensitivity integrations (both strokes) for Jacobians
        self.t_guess = None
        self.cache: dict = {}
        self.errors: list = []
        self.history: list = []
        self.progress = progress
        self.peaks = any(n in PEAKS for n in [obj, *cons])
        self.scale = np.array([abs(v) if v != 0 else 1.0 for v in start])
        self.obj_scale = 1.0
        self.n_res = (2 if problem == "cycle" else 1) * (2 if self.durations else 1)
        dirs = {"lam"} | ({free} if problem == "cycle" else set())
        for k in vary:
            dirs.add(k)
            if k == "x_m" and p.x_mr is None:
                dirs.add("x_mr")
            if k == "n" and p.n_r is None:
                dirs.add("n_r")
            if k == "x_s" and problem == "cycle" and x_l is None:
                dirs.add("x_l")
        order = ("lam",) + KEYS + (("x_l",) if problem == "cycle" else ())
        self.dirs = tuple(d for d in order if d in dirs)

    # the design at z
    def design(self, z) -> tuple[EngineParams, float, float, float]:
        v = np.asarray(z, dtype=float)[:self.n_keys] * self.scale[:self.n_keys]
        changes = dict(zip(self.names[1:self.n_keys], (float(a) for a in v[1:])))
        q = self.p.replace(**changes)
        x_l = -q.x_s if self.x_l_given is None else self.x_l_given
        x_r = q.x_s if self.x_r_given is None else self.x_r_given
        return q, float(v[0]), x_l, x_r

    def evaluate(self, z, jac: bool):
        key = tuple(float(a) for a in z)
        hit = self.cache.get(key)
        if hit is not None and (hit[1] is not None or not jac):
            return hit
        if self.durations:
            out = self._evaluate_durations(z, jac)
            self.cache[key] = out
            return out
        # a point simulated already: only its sensitivities remain to integrate
        run = hit[3] if hit is not None and len(hit) > 3 else None
        self.n_jacobian += bool(jac)
        try:
            q, lam, x_l, x_r = self.design(z)
            self.n_sim += run is None
            if self.problem == "cycle":
                pt = cycle_point(q, lam, x_l, self.dirs if jac else (), self.opts,
                                 peaks=self.peaks, t_guess=self.t_guess, run=run)
                self.t_guess = (pt.run.t_power, pt.run.t_return)
            else:
                pt = stroke_point(q, lam, self.dirs if jac else (), self.opts,
                                  t_guess=self.t_guess, run=run)
                self.t_guess = pt.run.t_turn
        except (CycleFailure, IntegrationError, ParameterError) as exc:
            self.errors.append(exc)
            out = (np.full(self.n_res + 1 + len(self.cons), math.nan), None, {}, None)
            self.cache[key] = out
            return out
        vals, der = outputs_of(self.problem, pt)
        if self.problem == "cycle":
            res = [(pt.y["x_r"] - x_r) / q.x_s, (pt.y["x_l_next"] - x_l) / q.x_s]
        else:
            res = [(pt.y["x_max"] - q.x_s) / q.x_s]
        f = self._scaled(res, vals)
        J = None
        if jac:
            J = np.zeros((len(f), len(self.names)))
            for j, name in enumerate(self.names):
                if name == "lam":
                    e = np.eye(len(self.dirs))[0]
                else:
                    e = key_directions(q, name, self.dirs, self.x_l_given is None)
                t_r = 1.0 if (name == "x_s" and (self.x_r_given is None)) else 0.0
                if self.problem == "cycle":
                    ex = e[self.dirs.index("x_l")] if "x_l" in self.dirs else 0.0
                    dres = [(pt.dy["x_r"] @ e - t_r) / q.x_s, (pt.dy["x_l_next"] @ e - ex) / q.x_s]
                else:
                    dres = [(pt.dy["x_max"] @ e - (1.0 if name == "x_s" else 0.0)) / q.x_s]
                col = dres + self._scaled_outputs({k: der[k] @ e for k in der})
                # residuals scaled by x_s: varying x_s also moves the scale
                if name == "x_s":
                    for i in range(self.n_res):
                        col[i] -= f[i] / q.x_s
                J[:, j] = np.array(col) * self.scale[j]
        out = (f, J, vals, pt.run)
        self.cache[key] = out
        if len(self.cache) > 256:
            self.cache.clear()
            self.cache[key] = out
        return out

    def _evaluate_durations(self, z, jac: bool):
        """The durations formulation: each stroke integrated over its given duration
        (``T1``, ``T2`` unknowns), residuals ``x(T1) - x_R*``, ``v(T1) T1``, ``x(T2) - x_L``,
        ``v(T2) T2`` (scaled by ``x_s``); derivatives by the strokes' sensitivity equations
        (:func:`~linear_engine.sensitivities.eval_stroke`), the return stroke's start chained."""
        from .sensitivities import I_T, I_X0, eval_stroke, theta_cols, Point
        nan = (np.full(self.n_res + 1 + len(self.cons), math.nan), None, {}, None)
        try:
            q, lam, x_l, x_r = self.design(z)
        except ParameterError as exc:
            self.errors.append(exc)
            return nan
        Ts = np.asarray(z, dtype=float)[self.n_keys:] * self.scale[self.n_keys:]
        if not (np.all(Ts > 0) and lam > 0):
            return nan
        self.n_sim += 1
        self.n_jacobian += bool(jac)
        pv = list(q.resolved().values())
        keydirs = tuple(d for d in self.dirs)
        dirs = keydirs + tuple(self.names[self.n_keys:])
        nd = len(dirs)
        phases = ("power", "return") if self.problem == "cycle" else ("stroke",)
        y, dy = {}, {}
        x0 = x_l if self.problem == "cycle" else q.x0
        start_d = np.zeros(nd)          # d(start position)/d dirs
        if self.problem == "cycle" and "x_l" in dirs:
            start_d[dirs.index("x_l")] = 1.0
        elif self.problem == "stroke" and "x0" in dirs:
            start_d[dirs.index("x0")] = 1.0
        ends = []
        for i, ph in enumerate(phases):
            u = np.array([x0, 0.0, Ts[i], lam, x_l if self.problem == "cycle" else 0.0] + pv)
            if jac:
                cols = tuple(sorted({c for d in keydirs for c in theta_cols(d, ph)
                                     if c != I_X0} | {I_X0, I_T}))
                try:
                    out, J = eval_stroke(ph, u, cols, self.opts)
                except RuntimeError as exc:
                    self.errors.append(exc)
                    return nan
                D = np.zeros((3, nd))
                for j, d in enumerate(keydirs):
                    for c in theta_cols(d, ph):
                        if c != I_X0:
                            D[:, j] += J[:, cols.index(c)]
                D += np.outer(J[:, cols.index(I_X0)], start_d)
                D[:, nd - len(phases) + i] += J[:, cols.index(I_T)]
            else:
                try:
                    out, _ = eval_stroke(ph, u, (), self.opts)
                except RuntimeError as exc:
                    self.errors.append(exc)
                    return nan
                D = np.zeros((3, nd))
            if not np.all(np.isfinite(out)):
                return nan
            ends.append((out, D))
            x0, start_d = out[0], D[0]
        if self.problem == "cycle":
            (o1, D1), (o2, D2) = ends
            y = dict(x_r=o1[0], x_l_next=o2[0], t_power=Ts[0], t_return=Ts[1], v2_power=o1[2],
                     v2_return=o2[2])
            dy = dict(x_r=D1[0], x_l_next=D2[0], t_power=np.eye(nd)[nd - 2],
                      t_return=np.eye(nd)[nd - 1], v2_power=D1[2], v2_return=D2[2])
            theta = {"lam": lam, **q.resolved(), "x_l": x_l}
            res = [(o1[0] - x_r) / q.x_s, o1[1] * Ts[0] / q.x_s,
                   (o2[0] - x_l) / q.x_s, o2[1] * Ts[1] / q.x_s]
            dres = [D1[0], D1[1] * Ts[0] + o1[1] * np.eye(nd)[nd - 2],
                    D2[0], D2[1] * Ts[1] + o2[1] * np.eye(nd)[nd - 1]]
        else:
            ((o1, D1),) = ends
            y = dict(x_max=o1[0], t_turn=Ts[0], v2=o1[2])
            dy = dict(x_max=D1[0], t_turn=np.eye(nd)[nd - 1], v2=D1[2])
            theta = {"lam": lam, **q.resolved()}
            res = [(o1[0] - q.x_s) / q.x_s, o1[1] * Ts[0] / q.x_s]
            dres = [D1[0], D1[1] * Ts[0] + o1[1] * np.eye(nd)[nd - 1]]
        pt = Point(y, dy, dirs, theta, None)
        vals, der = outputs_of(self.problem, pt)
        f = self._scaled(res, vals)
        J = None
        if jac:
            J = np.zeros((len(f), len(self.names)))
            for j, name in enumerate(self.names):
                if name == "lam":
                    e = np.eye(nd)[0]
                elif name in ("T1", "T2"):
                    e = np.eye(nd)[dirs.index(name)]
                else:
                    e = np.zeros(nd)
                    e[:len(keydirs)] = key_directions(q, name, keydirs,
                                                      self.x_l_given is None)
                col = [dr @ e for dr in dres]
                if name == "x_s":           # the targets and the residuals' scale move
                    dt = [1.0 if self.x_r_given is None or self.problem == "stroke" else 0.0,
                          0.0, -1.0 if self.x_l_given is None else 0.0, 0.0]
                    col = [c - dt[i] for i, c in enumerate(col)]
                    col = [c / q.x_s - f[i] / q.x_s for i, c in enumerate(col)]
                else:
                    col = [c / q.x_s for c in col]
                col += self._scaled_outputs({k: der[k] @ e for k in der})
                J[:, j] = np.array(col) * self.scale[j]
        return (f, J, vals, None)

    def _scaled_outputs(self, d: dict) -> list:
        """Objective and constraints (or their derivatives) as the NLP scales them."""
        return [self.sense_sign * d[self.obj] / self.obj_scale] + \
            [d[c] / abs(v) for c, (op, v) in self.cons.items()]

    def _scaled(self, res: list, vals: dict) -> np.ndarray:
        """``F(z)``: the residuals, the objective, the constraints minus their values."""
        out = self._scaled_outputs(vals)
        for i, (op, v) in enumerate(self.cons.values()):
            out[1 + i] -= v / abs(v)
        return np.array(res + out)

    @property
    def sense_sign(self) -> float:
        return -1.0 if self.sense == "maximize" else 1.0


class _Design(ca.Callback):
    """The NLP's functions ``F(z)`` (``jac=False``) or their Jacobian (``jac=True``, inputs
    ``z`` and the nominal output), from :meth:`_Problem.evaluate`."""

    def __init__(self, name, prob: _Problem, n, m, opts, jac: bool = False):
        ca.Callback.__init__(self)
        self.prob, self.n, self.m, self.jac = prob, n, m, jac
        self.construct(name, opts)

    def get_n_in(self):
        return 2 if self.jac else 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n if i == 0 else self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, self.n if self.jac else 1)

    def eval(self, arg):
        z = np.array(arg[0]).ravel()
        out = self.prob.evaluate(z, jac=self.jac)
        if not self.jac:
            return [ca.DM(out[0])]
        if out[1] is None:
            return [ca.DM.nan(self.m, self.n)]
        key = tuple(z)
        if key != getattr(self.prob, "last_jac", None):     # grad_f and jac_g share a point
            self.prob.last_jac = key
            self.prob.history.append(float(out[0][self.prob.n_res]))
            if self.prob.progress:
                self.prob.progress(len(self.prob.history), out)
        return [ca.DM(out[1])]

    def has_jacobian(self):
        return not self.jac

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Design(name, self.prob, self.n, self.m, opts, jac=True)
        return self._jac


# -- the methods -------------------------------------------------------------------
def _bounds(prob: _Problem):
    p = prob.p
    nT = len(prob.names) - prob.n_keys
    # durations: within a decade of their starts (keeps the first turning point)
    lo = [p.lam_min] + ([0.0] if prob.problem == "cycle" else []) + \
        [b[0] for b in prob.vary.values()] + [0.1 * s for s in prob.scale[prob.n_keys:]]
    hi = [p.lam_max] + ([math.inf] if prob.problem == "cycle" else []) + \
        [b[1] for b in prob.vary.values()] + [10.0 * s for s in prob.scale[prob.n_keys:]]
    del nT
    return np.array(lo) / prob.scale, np.array(hi) / prob.scale


def _g_bounds(prob: _Problem):
    lbg = [0.0] * prob.n_res + [-math.inf if op == "<=" else 0.0 for op, _ in prob.cons.values()]
    ubg = [0.0] * prob.n_res + [0.0 if op == "<=" else math.inf for op, _ in prob.cons.values()]
    return np.array(lbg), np.array(ubg)


def _recheck_cycle(prob: _Problem, q: EngineParams, lam: float, x_l: float, x_r: float,
                   tol: float):
    """Simulate the optimal design's cycle afresh (with ``mu``): a CycleResult whose
    residuals decide ``converged``; its outputs are the library's (``cycle_outputs``)."""
    from .cycle import CycleResult, cycle_outputs, simulate_cycle
    value = getattr(q, prob.free)
    common = dict(method="optimize", problem="design", free=prob.free, free_value=value,
                  lam=lam, x_l=x_l, iterations=0, n_sim=1, time_s=0.0, history=(), tol=tol,
                  lam0=lam, start=value)
    prob.n_sim += 1
    try:
        run = simulate_cycle(q, lam, x_l, free=prob.free, options=prob.opts,
                             directions=("x_l",), t_guess=prob.t_guess)
    except CycleFailure as exc:
        return CycleResult(x_r=math.nan, x_l_next=math.nan, residual=(math.nan, math.nan),
                           converged=False, cause=exc.cause,
                           message=f"the optimal cycle fails: {exc.reason}", **common), \
            {}, False, exc.reason
    out = cycle_outputs(q, run)
    residual = (run.x_r - x_r, run.x_l_next - run.x_l)
    ok = max(abs(r) for r in residual) <= tol
    fields = {k: v for k, v in out.items() if k not in ("lam", "x_l", "x_r", "x_l_next")}
    check = CycleResult(x_r=run.x_r, x_l_next=run.x_l_next, residual=residual, converged=ok,
                        cause=Cause.CONVERGED if ok else Cause.TOL_NOT_RESOLVABLE,
                        message="the optimal cycle is periodic: |x_R - x_R*|, |x_L' - x_L| <= "
                        f"tol = {tol:g} m" if ok else f"the optimal cycle is not periodic: "
                        f"residuals {residual[0]:.3g}, {residual[1]:.3g} m > tol = {tol:g} m",
                        **common, **fields)
    outputs = {k: out[k] for k in CYCLE_OUTPUTS}
    outputs[prob.free] = value
    outputs["mu"], outputs["stable"] = out["mu"], out["stable"]
    return check, outputs, ok, None


IPOPT_OPTIONS: dict = {}


def _ipopt(prob: _Problem, z0, tol, max_iter):
    n = len(z0)
    m = prob.n_res + 1 + len(prob.cons)
    F = _Design("design", prob, n, m, {"enable_fd": False})
    z = ca.MX.sym("z", n)
    Fz = F(z)
    g = ca.vertcat(Fz[:prob.n_res], Fz[prob.n_res + 1:])
    f = Fz[prob.n_res]
    rtol = 0.1 * tol / prob.p.x_s
    ip = {"print_level": 0, "sb": "yes", "max_iter": max_iter,
          "hessian_approximation": "limited-memory", "nlp_scaling_method": "none",
          "tol": 1e-8, "constr_viol_tol": rtol, "acceptable_iter": 0,
          "bound_relax_factor": 0.0, "mu_strategy": "adaptive",
          # SR1 rather than BFGS updates: on the stroke problem (a Lagrangian stiff in
          # lam) BFGS hit 200 iterations where SR1 took 12; elsewhere equal or fewer
          "limited_memory_update_type": "sr1"}
    ip.update(IPOPT_OPTIONS)
    solver = ca.nlpsol("optimize", "ipopt", {"x": z, "f": f, "g": g},
                       {"ipopt": ip, "print_time": False, "error_on_fail": False,
                        "show_eval_warnings": False})
    lbx, ubx = _bounds(prob)
    lbg, ubg = _g_bounds(prob)
    sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    st = solver.stats()
    status = st.get("return_status", "unknown")
    iters = int(st.get("iter_count", 0))
    ok = status in IPOPT_SUCCESS
    zopt = np.clip(np.array(sol["x"]).ravel(), lbx, ubx)
    lam_g = np.array(sol["lam_g"]).ravel()
    lam_x = np.array(sol["lam_x"]).ravel()
    return zopt, iters, None if ok else ipopt_status(status, f" after {iters} iterations")[1], \
        lam_g, lam_x, status


def _slsqp(prob: _Problem, z0, tol, max_iter):
    from scipy.optimize import minimize

    f_val = lambda z: prob.evaluate(z, jac=False)[0]
    lbx, ubx = _bounds(prob)
    cons = [{"type": "eq", "fun": lambda z: f_val(z)[:prob.n_res]}]
    for i, (op, _) in enumerate(prob.cons.values()):
        j = prob.n_res + 1 + i
        s = -1.0 if op == "<=" else 1.0
        cons.append({"type": "ineq", "fun": (lambda j, s: lambda z: s * f_val(z)[j])(j, s)})
    it = [0]

    def cb(z):
        it[0] += 1
        prob.history.append(float(f_val(z)[prob.n_res]))
        if prob.progress:
            prob.progress(it[0], prob.evaluate(z, jac=False))

    r = minimize(lambda z: f_val(z)[prob.n_res], z0, method="SLSQP",
                 bounds=list(zip(lbx, np.where(np.isfinite(ubx), ubx, None))),
                 constraints=cons, callback=cb,
                 # forward differences with a step ~ sqrt(simulation noise), not the
                 # default 1.5e-8 (which amplifies the integrator's noise ~1e3-fold)
                 options={"ftol": 1e-10, "maxiter": max_iter, "eps": 1e-6})
    zopt = np.clip(r.x, lbx, ubx)
    failure = None if r.success else f"SLSQP: {r.message}"
    return zopt, int(r.nit), failure, None, None, str(r.message)


# -- the dispatcher ----------------------------------------------------------------
def _terminal_progress(name):
    """A one-line progress display on stderr, when it is a terminal (else None)."""
    if not sys.stderr.isatty():
        return None

    def show(i, out):
        f, _, vals = out[:3]
        sys.stderr.write(f"\r  iteration {i:3d}: {name} = {vals.get(name, math.nan):.8g}, "
                         f"periodicity residual {float(np.max(np.abs(f[:2]))):.1e} x_s   ")
        sys.stderr.flush()
    show.terminal = True
    return show


def optimize(p: EngineParams, maximize: str | None = None, minimize: str | None = None, *,
             vary: dict, constraints: dict | None = None, problem: str = "cycle",
             free: str = "c_e", x_l: float | None = None, x_r: float | None = None,
             start: dict | None = None, lam0: float | None = None, method: str = "ipopt",
             tol: float = DEFAULT_TOL, max_iter: int = 200, options: SimOptions | None = None,
             progress=None, formulation: str = "events") -> OptimizationResult:
    """The design that maximizes (or minimizes) an output within bounds and constraints.

    Parameters
    ----------
    p : EngineParams
        The base design; keys not varied keep their values.
    maximize, minimize : str
        Exactly one: the objective, an output of the problem (``power``,
        ``efficiency``, ``energy_out``, ``frequency``, ...; see
        :data:`~linear_engine.sensitivities.CYCLE_OUTPUTS`).
    vary : dict
        ``{key: (lo, hi)}``: the keys the design may change, with bounds inside
        the keys' rules.
    constraints : dict, optional
        ``{output: ("<=" | ">=", value)}``, e.g. ``{"p_peak_l": ("<=", 1e7)}``.
    problem : {"cycle", "stroke"}
        The periodic cycle (recommended) or the single stroke from rest.
    free : str
        The cycle's second unknown (default ``c_e``); it may not also be varied.
    x_l, x_r : float, optional
        The cycle's turning points, m (default ``-x_s``, ``+x_s``, following ``x_s``).
    start : dict, optional
        Starts of the varied keys (default their values in ``p``, which must then lie
        inside the bounds).
    lam0 : float, optional
        Start of ``lam`` (default: the solved design of ``p`` at the starts).
    method : {"ipopt", "slsqp"}
        IPOPT with exact first derivatives, or SciPy SLSQP with finite differences.
    tol : float
        Tolerance on the periodicity (stroke) residuals, m.
    max_iter : int
    options : SimOptions, optional
    progress : callable, optional
        ``progress(iteration, evaluation)``; default a line on stderr when it is a terminal.
    formulation : {"events", "durations"}
        IPOPT's NLP: ``"events"`` simulates each point to its turning points;
        ``"durations"`` makes the strokes' durations unknowns too, with the turning
        conditions ``v = 0`` as constraints (fixed-horizon integrations, no turning-point
        search; cheaper points, more iterations: see benchmarks/optimize.py). Peak-speed
        outputs (``v_peak``...) always use ``"events"``; SLSQP always does.

    Returns
    -------
    OptimizationResult

    Raises
    ------
    ParameterError
        On bad input: no or two objectives, a name that is not an output, a varied key
        that is not a key (or is ``lam`` or the free key), empty bounds or bounds outside
        a key's rule, a start outside its bounds, a bad constraint, an unknown method.
    """
    from .cycle_solvers import check_free, check_x, solve_cycle
    from .solvers import solve

    t0 = time.perf_counter()
    if problem not in ("cycle", "stroke"):
        raise ParameterError("problem", problem, "must be 'cycle' or 'stroke'")
    if method not in ("ipopt", "slsqp"):
        raise ParameterError("method", method, "must be 'ipopt' or 'slsqp'")
    if (maximize is None) == (minimize is None):
        raise ParameterError("maximize", maximize, "give exactly one of maximize= or minimize=")
    sense, obj = ("maximize", maximize) if maximize is not None else ("minimize", minimize)
    if problem == "cycle":
        free = check_free(p, free)
        valid = CYCLE_OUTPUTS + (free,)
    else:
        free = None
        valid = STROKE_OUTPUTS
    valid = tuple(v for v in valid if v not in ("x_l", "x_r", "x_l_next", "x_max"))
    _check_name("objective", obj, valid)
    cons = _check_constraints(constraints, valid)
    vary = _check_vary(p, vary, free)
    starts = {}
    for k, v in (start or {}).items():
        if k not in vary:
            raise ParameterError("start", k, "must name varied keys only")
        starts[k] = _number(f"start {k}", v)
    for k, (lo, hi) in vary.items():
        v = starts.get(k, getattr(p, k) if getattr(p, k) is not None else p.resolved()[k])
        if not lo <= v <= hi:
            raise ParameterError(f"start {k}", v, f"must lie inside the bounds [{lo!r}, {hi!r}]"
                                 + ("" if k in starts else " (the parameter set's value is the "
                                    "default start: give one inside)"))
        starts[k] = v
    if problem == "cycle":
        for name, val in (("x_l", x_l), ("x_r", x_r)):
            if val is not None:
                check_x(name, val, p)
    elif x_l is not None or x_r is not None:
        key = "x_l" if x_l is not None else "x_r"
        raise ParameterError(key, x_l if x_l is not None else x_r,
                             "targets apply to problem='cycle' (the stroke's is x_s)")
    if not (isinstance(tol, numbers.Real) and tol > 0):
        raise ParameterError("tol", tol, "must be a number > 0")
    opts = options or SimOptions()
    q0 = p.replace(**starts)
    # the start: the design solved at the varied keys' starts
    if problem == "cycle":
        c0 = solve_cycle(q0, free=free, x_l=x_l, x_r=x_r, lam0=lam0, options=opts)
        if not (c0.free_value is not None and math.isfinite(c0.free_value) and c0.lam > 0):
            raise ParameterError("start", starts, f"no design cycle at the start: {c0.message}")
        z_start = [c0.lam, c0.free_value if c0.free_value > 0 else 1e-3] + list(starts.values())
        n_start = c0.n_sim
    else:
        s0 = solve(q0, lam0=lam0 or 1.0, sim_options=opts)
        z_start = [s0.lam] + list(starts.values())
        n_start = s0.n_sim
    if progress is None:
        progress = _terminal_progress(obj)
    if formulation not in ("durations", "events"):
        raise ParameterError("formulation", formulation, "must be 'durations' or 'events'")
    peaks = any(n in PEAKS for n in [obj, *cons])
    durations = None
    if method == "ipopt" and formulation == "durations" and not peaks:
        durations = (c0.t_power, c0.t_return) if problem == "cycle" else (s0.t_turn,)
    prob = _Problem(p, problem, free, vary, z_start, obj, sense, cons, x_l, x_r, opts, progress,
                    durations)
    prob.n_sim = n_start
    z0 = np.ones(len(prob.names))
    # the objective's scale: its value at the start's solved design
    first = c0 if problem == "cycle" else s0
    obj0 = float(getattr(first, obj, math.nan)) if obj != free else first.free_value
    prob.obj_scale = abs(obj0) if math.isfinite(obj0) and obj0 != 0 else 1.0
    run = _ipopt if method == "ipopt" else _slsqp
    zopt, iters, failure, lam_g, lam_x, status = run(prob, z0, tol, max_iter)
    if getattr(progress, "terminal", False):
        sys.stderr.write("\n")
    # IPOPT's status as data (its words are in failure); SLSQP's message is its own words
    status_cause = ipopt_status(status)[0] if method == "ipopt" and failure else None
    return _finish(prob, method, zopt, iters, failure, lam_g, lam_x, t0, tol, status_cause)


def _finish(prob: _Problem, method, zopt, iters, failure, lam_g, lam_x, t0, tol,
            status_cause=None):
    from .solvers import solve

    cause = None
    try:
        q, lam, x_l, x_r = prob.design(zopt)
    except ParameterError as exc:
        q, lam = prob.p, math.nan
        failure = failure or f"the optimum breaks a rule: {exc}"
    check, outputs = None, {}
    if math.isfinite(lam):
        # re-check: the optimal design solved afresh from the optimum
        if prob.problem == "cycle":
            check, outputs, ok, why = _recheck_cycle(prob, q, lam, x_l, x_r, tol)
            if ok:
                q = q.replace(**{prob.free: check.free_value})
                if prob.peaks:      # the peaks as the NLP saw them (Newton on a = 0)
                    ev = cycle_point(q, check.lam, check.x_l, (), prob.opts, peaks=True,
                                     t_guess=(check.t_power, check.t_return))
                    prob.n_sim += 1
                    outputs.update((k, v) for k, v in outputs_of("cycle", ev)[0].items()
                                   if k in PEAKS)
        else:
            check = solve(q, lam0=lam, tol=min(tol, 1e-10), sim_options=prob.opts)
            prob.n_sim += check.n_sim
            ok = check.converged
            if ok:
                outputs = dict(lam=check.lam, x_max=check.x_max, t_turn=check.t_turn,
                               energy_out=check.energy_out, power=check.power,
                               frequency=check.frequency)
        if not ok:
            cause = Cause(check.cause) if hasattr(check, "cause") else Cause.SOLVER_FAILURE
            failure = failure or f"the re-check of the optimal design failed: {check.message}"
    achieved = {}
    for name, (op, v) in prob.cons.items():
        a = float(outputs.get(name, math.nan))
        achieved[name] = (op, v, a)
        viol = (a - v) if op == "<=" else (v - a)
        if not viol <= 1e-7 * abs(v):
            failure = failure or f"constraint {name} {op} {v:g} does not hold at the optimum " \
                f"({name} = {a:.9g}): no design within the bounds meets the constraints " \
                "(infeasible), or the method stopped early"
            cause = cause or Cause.NO_PERIODIC_ORBIT
    # binding constraints and bounds; d objective / d bound from IPOPT's multipliers
    binding, mult = [], {}
    obj_scale = prob.obj_scale
    s = prob.sense_sign
    for i, (name, (op, v)) in enumerate(prob.cons.items()):
        a = achieved[name][2]
        if abs(a - v) <= 1e-6 * abs(v):
            label = f"{name}{op}{v:g}"
            binding.append(label)
            if lam_g is not None:
                mult[label] = float(-s * obj_scale * lam_g[prob.n_res + i] / abs(v))
    lbx, ubx = _bounds(prob)
    for j, name in enumerate(prob.names):
        if name in ("lam", "T1", "T2") or (prob.problem == "cycle" and name == prob.free):
            continue
        for bnd, op in ((lbx[j], ">="), (ubx[j], "<=")):
            if abs(zopt[j] - bnd) <= 1e-9 * max(abs(bnd), 1.0):
                label = f"{name}{op}{bnd * prob.scale[j]:g}"
                binding.append(label)
                if lam_x is not None:
                    mult[label] = float(-s * obj_scale * lam_x[j] / prob.scale[j])
    converged = failure is None and bool(outputs)
    if converged:
        cause = Cause.CONVERGED
        message = (f"converged: {prob.sense} {prob.obj} = {outputs[prob.obj]:.9g} "
                   f"(re-checked by solving the optimal design's "
                   f"{'cycle' if prob.problem == 'cycle' else 'stroke'} afresh)")
    else:
        if prob.errors and cause is None:
            cause = getattr(prob.errors[0], "cause", Cause.SOLVER_FAILURE)
            if not isinstance(cause, Cause):
                cause = Cause.SOLVER_FAILURE
        cause = cause or status_cause or Cause.SOLVER_FAILURE
        if failure and "Infeasible" in failure:
            cause = Cause.NO_PERIODIC_ORBIT
            failure = f"no design within the bounds meets the constraints ({failure})"
        other = "slsqp" if method == "ipopt" else "ipopt"
        message = (f"not converged ({cause.value}): {failure}; try wider bounds, looser "
                   f"constraints, other starts (start=..., lam0=...), or method={other!r}")
    optimum = q.to_dict()
    return OptimizationResult(
        method=method, problem=prob.problem, objective_name=prob.obj, sense=prob.sense,
        objective=float(outputs.get(prob.obj, math.nan)), optimum=optimum,
        lam=float(outputs.get("lam", lam)), free=prob.free,
        varied={k: float(getattr(q, k)) for k in prob.vary}, outputs=outputs,
        constraints=achieved, binding=tuple(binding), multipliers=mult, iterations=iters,
        n_sim=prob.n_sim, n_jacobian=prob.n_jacobian, time_s=time.perf_counter() - t0,
        converged=converged,
        cause=cause, message=message,
        history=tuple(float(prob.sense_sign * h * obj_scale) for h in prob.history),
        check=check)
