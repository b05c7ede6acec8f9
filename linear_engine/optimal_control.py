"""Optimal control of the generator force over the periodic cycle (docs/optimal-control.md).

Instead of the passive load ``c_e v`` the generator force ``u(t)`` is a control:

    maximize    (E_1 + E_2) / (T_1 + T_2),     E_k = integral of u v dt over stroke k
    over        lam, T_1, T_2, u(t), x(t), v(t)
    subject to  m_s x'' = A P_c(x) + H(x; x_L) - lam^2 A P_r(x) - f_f - c_f v - u  (power, 0 <= t <= T_1)
                m_s x'' = A P_c(x) - lam^2 A P_r(x) + f_f - c_f v - u              (return, 0 <= t <= T_2)
                x = x_L, v = 0 at the start of the power stroke and the end of the return
                x = x_R, v = 0 at the end of the power stroke and the start of the return
                v >= 0, 0 <= u <= u_max on the power stroke; v <= 0, -u_max <= u <= 0 on the return

so that ``u v >= 0`` (the generator only takes energy) and ``|u| <= u_max``.
Direct collocation: each stroke is two segments of free durations (so that a
switch of the force can sit on their boundary), each of ``n/2`` equal
intervals of Legendre-Gauss-Radau collocation of degree 3, ``u`` constant on
each interval; CasADi ``Opti`` and IPOPT with the exact Hessian (the NLP is
symbolic). The error estimate is the change of the power when the mesh is
halved (``|P_n - P_{n/2}|``).

With ``f_f = c_f = 0`` the energy per cycle is fixed by the heat (the invariant
of docs/cycle.md): more power means a shorter period, so the optimum coasts and
brakes late and hard; as ``u_max`` grows the gain is bounded (braking by an
impulse at the dead centres).
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import re
import time

import casadi as ca
import numpy as np

from . import model
from .params import EngineParams, ParameterError
from .io import jsonable
from .results import Cause
from .statuses import ipopt_status

__all__ = ["optimal_load", "OptimalLoadResult", "load_gain_curve", "check_u_max",
           "U_MAX_FACTOR"]

_DEGREE = 3

#: The largest accepted ``u_max``, in units of the largest push of the power stroke
#: (:func:`check_u_max`). Far below it the gain has levelled off (the force already
#: brakes in effect as an impulse at the dead centres); above it the scaled control
#: ``u / u_max`` that holds the stroke is too small for the NLP's tolerance, and the
#: power found drifts or IPOPT fails.
U_MAX_FACTOR = 1e4


def check_u_max(p: EngineParams, u_max, x_l: float | None = None, key: str = "u_max") -> float:
    """``u_max`` as a float, after checking it: finite, ``> 0`` and not above
    ``U_MAX_FACTOR`` times the largest push of the power stroke.

    That push is the combustion side's force at ``x_L`` just after the heat
    release, ``A p_c(x_L) + q_in (n - 1) / (x_m + x_L)`` (both terms fall along
    the stroke). The check runs on the parameters alone, before anything is
    solved.

    Parameters
    ----------
    p : EngineParams
    u_max : float
        Bound of the generator force, N.
    x_l : float, optional
        Left turning point, m (default ``-x_s``).
    key : str
        The name the error gives (e.g. ``"gains"`` for a point of a gain curve).

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        Naming ``key``, the value and the rule; or ``x_l`` outside the heads.
    """
    from .cycle_solvers import check_x
    if isinstance(u_max, bool) or not isinstance(u_max, numbers.Real) or \
            not math.isfinite(u_max) or u_max <= 0:
        raise ParameterError(key, u_max, "must be a finite number > 0 (N)")
    x_l = check_x("x_l", -p.x_s if x_l is None else x_l, p)
    push = float(model.area(p) * model.pressure_left(p, x_l) + model.heat_cycle(p, x_l, x_l))
    bound = U_MAX_FACTOR * push
    if u_max > bound:
        raise ParameterError(key, u_max, f"must be <= {bound:.6g} N, {U_MAX_FACTOR:g} times the "
                             f"power stroke's largest push A p_c(x_L) + q_in (n - 1) / (x_m + "
                             f"x_L) = {push:.6g} N at x_L = {x_l:g} m: a larger bound hardly changes "
                             "the gain (the braking is in effect an impulse already), and the "
                             "scaled force u / u_max falls below the collocation NLP's "
                             "resolution")
    return float(u_max)


@dataclasses.dataclass(frozen=True, eq=False)
class OptimalLoadResult:
    """The optimal generator force over one periodic cycle.

    Attributes
    ----------
    u_max : float
        Bound of the generator force, N.
    lam : float
        Bore scale of the optimal cycle, dimensionless.
    x_l, x_r : float
        Turning points, m.
    t_power, t_return : float
        Durations of the strokes, s.
    frequency : float
        ``1 / (t_power + t_return)``, Hz.
    energy_out : float
        ``integral of u v dt`` over the cycle, J.
    power : float
        Mean electrical power ``energy_out * frequency``, W.
    passive_power : float
        Power of the passive design (``c_e v`` with the ``c_e`` that holds the same stroke,
        from ``solve_cycle``), W.
    passive_c_e, passive_lam : float
        That design's ``c_e`` (N s/m) and ``lam``.
    gain : float
        ``power / passive_power - 1``, dimensionless.
    error_estimate : float
        ``|P_n - P_{n/2}|``: the change of the power when the mesh is halved, W.
    n_intervals : int
        Collocation intervals per stroke.
    t, x, v, u : ndarray
        The optimal trajectory and force at the interval boundaries and collocation
        points of both strokes, the return after the power stroke (s, m, m/s, N);
        ``u`` is constant on each interval.
    t_grid, u_grid : ndarray
        Interval start times (both strokes, s) and the force on each interval, N.
    converged : bool
        IPOPT converged on both meshes and the power beats neither nothing nor physics
        (``power > 0``).
    cause : Cause
    message : str
    iterations : int
        IPOPT iterations on the main mesh.
    time_s : float
    """

    u_max: float
    lam: float
    x_l: float
    x_r: float
    t_power: float
    t_return: float
    frequency: float
    energy_out: float
    power: float
    passive_power: float
    passive_c_e: float
    passive_lam: float
    gain: float
    error_estimate: float
    n_intervals: int
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    t_grid: np.ndarray
    u_grid: np.ndarray
    converged: bool
    cause: Cause
    message: str
    iterations: int
    time_s: float

    def force_at(self, t) -> np.ndarray:
        """The optimal force at times ``t`` (s, within one cycle): the interval's constant."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.t_grid, t, side="right") - 1, 0, len(self.u_grid) - 1)
        return self.u_grid[i]

    def to_dict(self, trajectory: bool = True) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if not trajectory:
            for k in ("t", "x", "v", "u", "t_grid", "u_grid"):
                d.pop(k)
        return jsonable(d)


def _collocation(n: int):
    """Radau nodes, derivative matrix and end weights (shared with the collocation solver),
    and the quadrature weights ``B_j = integral of L_j over [0, 1]``."""
    from .solvers.collocation import radau_nodes
    tau, C, D = radau_nodes(_DEGREE, "radau")
    V = np.vander(tau, increasing=True).T           # V[i, j] = tau_j^i
    B = np.linalg.solve(V, 1.0 / np.arange(1, _DEGREE + 2))
    return tau, C, D, B


def _solve(p: EngineParams, u_max: float, x_l: float, x_r: float, n: int, guess: dict):
    """One collocation NLP; returns a dict of the solution (or raises RuntimeError)."""
    tau, C, D, B = _collocation(n)
    q = p.replace(c_e=0.0)           # the generator force replaces c_e v
    xm = p.x_m
    v_ref, T_ref = guess["v_ref"], guess["T_ref"]
    opti = ca.Opti()
    lam = opti.variable()
    # each stroke is two segments of n/2 intervals with free durations (units T_ref):
    # a switch of the force can then sit exactly on the segment boundary
    Ts = opti.variable(2, 2)
    energy, out = 0, {}
    forces = (lambda x, v, lam: model.force_power(q, x, v, lam, x_l),
              lambda x, v, lam: model.force_return(q, x, v, lam))
    for k, (sign, F) in enumerate(zip((1.0, -1.0), forces)):
        X = opti.variable(2, n * (_DEGREE + 1) + 1)      # scaled [x/x_m, v/v_ref]
        U = opti.variable(1, n)                            # u / u_max
        start, end = (x_l, x_r) if k == 0 else (x_r, x_l)
        opti.subject_to(X[:, 0] == ca.vertcat(start / xm, 0))
        opti.subject_to(X[:, -1] == ca.vertcat(end / xm, 0))
        opti.subject_to(opti.bounded(0, sign * U, 1))
        E = 0
        for i in range(n):
            h = Ts[k, 0 if i < n // 2 else 1] * T_ref / (n // 2)
            i0 = i * (_DEGREE + 1)
            Xk = X[:, i0]
            Xc = [X[:, i0 + j] for j in range(1, _DEGREE + 1)]
            Xall = [Xk] + Xc
            for j in range(1, _DEGREE + 1):
                xp = sum(C[r, j] * Xall[r] for r in range(_DEGREE + 1))   # C[r, j] = L_r'(tau_j)
                xx, vv = xm * Xc[j - 1][0], v_ref * Xc[j - 1][1]
                acc = (F(xx, vv, lam) - u_max * U[i]) / p.m_s
                opti.subject_to(xp == h * ca.vertcat(vv / xm, acc / v_ref))
                opti.subject_to(sign * Xc[j - 1][1] >= 0)
                E += B[j] * h * u_max * U[i] * vv
            Xend = sum(D[r] * Xall[r] for r in range(_DEGREE + 1))
            opti.subject_to(X[:, i0 + _DEGREE + 1] == Xend)
        energy += E
        out[k] = (X, U)
        opti.set_initial(X, guess["X"][k])
        opti.set_initial(U, guess["U"][k])
    period = ca.sum1(ca.sum2(Ts)) * T_ref
    power = energy / period
    opti.minimize(-power / guess["P_ref"])
    opti.subject_to(opti.bounded(p.lam_min, lam, p.lam_max))
    opti.subject_to(opti.bounded(0.01, ca.vec(Ts), 20.0))
    opti.set_initial(lam, guess["lam"])
    opti.set_initial(Ts, guess["Ts"])
    opti.solver("ipopt", {"print_time": False, "show_eval_warnings": False},
                {"print_level": 0, "sb": "yes", "max_iter": 500, "tol": 1e-10})
    sol = opti.solve()
    st = sol.stats()
    res = {"lam": float(sol.value(lam)), "Ts": np.array(sol.value(Ts)) * T_ref,
           "power": float(sol.value(power)), "energy": float(sol.value(energy)),
           "iterations": int(st.get("iter_count", 0)),
           "X": [np.array(sol.value(out[k][0])) for k in (0, 1)],
           "U": [np.atleast_1d(np.array(sol.value(out[k][1]))).ravel() for k in (0, 1)],
           "tau": tau}
    return res


def _guess_from_passive(c, p: EngineParams, n: int) -> dict:
    """Initial guess: the passive design's trajectory sampled on the collocation points,
    and its force ``c_e v``."""
    tau = np.append(0, ca.collocation_points(_DEGREE, "radau"))
    T = (c.t_power, c.t_return)
    v_ref = max(c.v_peak, 1e-6)
    Xs, Us = [], []
    for k in (0, 1):
        t0 = 0.0 if k == 0 else c.t_power
        mask = (c.t <= c.t_power) if k == 0 else (c.t >= c.t_power)
        tt, xx, vv = c.t[mask] - t0, c.x[mask], c.v[mask]
        pts = np.concatenate([[(i + tj) / n for tj in tau] for i in range(n)] + [[1.0]]) * T[k]
        xs = np.interp(pts, tt, xx) / p.x_m
        vs = np.interp(pts, tt, vv) / v_ref
        Xs.append(np.vstack([xs, vs]))
        mid = (np.arange(n) + 0.5) / n * T[k]
        Us.append(c.free_value * np.interp(mid, tt, vv))
    Tr = c.t_power + c.t_return
    return {"X": Xs, "U": Us, "v_ref": v_ref, "T_ref": Tr, "lam": c.lam,
            "Ts": np.array([[T[0] / 2, T[0] / 2], [T[1] / 2, T[1] / 2]]) / Tr, "P_ref": c.power}


def _guess_from(res: dict, n_new: int, T_ref: float, v_ref: float, P_ref: float,
                xm: float) -> dict:
    """A guess on another mesh from a solution (linear interpolation in scaled time)."""
    tau = res["tau"]
    n_old = len(res["U"][0])
    Xs, Us = [], []
    for k in (0, 1):
        old = np.concatenate([[(i + tj) / n_old for tj in tau] for i in range(n_old)] + [[1.0]])
        new = np.concatenate([[(i + tj) / n_new for tj in tau] for i in range(n_new)] + [[1.0]])
        X = res["X"][k]
        Xs.append(np.vstack([np.interp(new, old, X[0]), np.interp(new, old, X[1])]))
        mid = (np.arange(n_new) + 0.5) / n_new
        idx = np.minimum((mid * n_old).astype(int), n_old - 1)
        Us.append(res["U"][k][idx])
    return {"X": Xs, "U": Us, "v_ref": v_ref, "T_ref": T_ref, "lam": res["lam"],
            "Ts": res["Ts"] / T_ref, "P_ref": P_ref}


def optimal_load(p: EngineParams, u_max: float, x_l: float | None = None,
                 x_r: float | None = None, n_intervals: int = 40,
                 passive=None) -> OptimalLoadResult:
    """The generator force ``u(t)`` (``u v >= 0``, ``|u| <= u_max``) that maximizes the
    mean electrical power of the periodic cycle turning at ``x_l`` and ``x_r``.

    Parameters
    ----------
    p : EngineParams
        Its ``c_e`` is ignored (the control replaces the passive load).
    u_max : float
        Bound of the generator force, N, ``> 0``.
    x_l, x_r : float, optional
        Turning points, m (default ``-x_s``, ``+x_s``).
    n_intervals : int
        Collocation intervals per stroke, a multiple of 4: two segments of free
        duration with ``n_intervals / 2`` each; the error estimate halves it.
    passive : CycleResult, optional
        The passive design (``solve_cycle(p, free="c_e", x_l, x_r)``), if solved already.

    Returns
    -------
    OptimalLoadResult

    Raises
    ------
    ParameterError
        On a ``u_max`` that :func:`check_u_max` refuses (``<= 0``, or too large
        for the problem's scaling), bad targets, or an odd/too small ``n_intervals``.
    """
    from .cycle_solvers import check_x, solve_cycle
    t0 = time.perf_counter()
    u_max = check_u_max(p, u_max, x_l)
    if isinstance(n_intervals, bool) or not isinstance(n_intervals, numbers.Integral) or \
            n_intervals < 8 or n_intervals % 4:
        # two segments a stroke, on this mesh and on the halved one of the error estimate
        raise ParameterError("n_intervals", n_intervals, "must be a multiple of 4, >= 8")
    x_l = check_x("x_l", -p.x_s if x_l is None else x_l, p)
    x_r = check_x("x_r", p.x_s if x_r is None else x_r, p)
    if not x_l < x_r:
        raise ParameterError("x_l", x_l, f"must be < x_r = {x_r!r}")
    c = passive if passive is not None else solve_cycle(p, free="c_e", x_l=x_l, x_r=x_r)
    if not c.converged:
        raise ParameterError("p", "passive design", f"no passive design holds this stroke: "
                             f"{c.message}")
    pc = p.replace(c_e=0.0)
    nan = math.nan
    cause, message, res, coarse = Cause.CONVERGED, "", None, None
    # Without viscous friction every cycle with these turning points hands the
    # generator the same energy, the passive design's (the heat's work less
    # the Coulomb friction's), and |u| <= u_max takes at most u_max a metre.
    u_least = c.energy_out / (2.0 * (x_r - x_l)) if p.c_f == 0 else 0.0
    if u_max < u_least:
        cause = Cause.NO_PERIODIC_ORBIT
        message = (f"not converged ({cause.value}): no cycle with |u| <= u_max = {u_max:g} N "
                   f"holds x_l = {x_l:g} m and x_r = {x_r:g} m: the generator must take "
                   f"{c.energy_out:.6g} J a cycle over 2 (x_r - x_l) = {2 * (x_r - x_l):.6g} m "
                   f"of travel, which needs u_max >= {u_least:.6g} N (raise u_max)")
    else:
        try:
            g = _guess_from_passive(c, pc, n_intervals // 2)
            coarse = _solve(pc, float(u_max), x_l, x_r, n_intervals // 2, g)
            g2 = _guess_from(coarse, n_intervals, g["T_ref"], g["v_ref"], g["P_ref"], p.x_m)
            res = _solve(pc, float(u_max), x_l, x_r, n_intervals, g2)
        except RuntimeError as exc:
            cause = Cause.SOLVER_FAILURE
            line = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            # Opti.solve raises on failure and names IPOPT's status only in its message
            status = re.search(r"return_status is '(\w*)'", str(exc))
            if status:
                cause, line = ipopt_status(status.group(1))
            message = (f"not converged ({cause.value}): IPOPT did not solve the collocation "
                       f"NLP ({line}); u_max = {u_max:g} N may be too small to stop the piston "
                       "at the targets (raise u_max), or try other n_intervals")
    if res is None:
        return OptimalLoadResult(float(u_max), nan, x_l, x_r, nan, nan, nan, nan, nan, c.power,
                                 c.free_value, c.lam, nan, nan, n_intervals, *([np.zeros(0)] * 6),
                                 False, cause, message, 0, time.perf_counter() - t0)
    seg = res["Ts"]
    T1, T2 = seg.sum(axis=1)
    tau = res["tau"]
    n = n_intervals
    ts, xs, vs, us, tg, ug = [], [], [], [], [], []
    for k, off in enumerate((0.0, T1)):
        Ta, Tb = seg[k]
        starts = np.concatenate([np.arange(n // 2) * Ta / (n // 2),
                                 Ta + np.arange(n // 2) * Tb / (n // 2)])
        widths = np.concatenate([np.full(n // 2, Ta / (n // 2)), np.full(n // 2, Tb / (n // 2))])
        pts = np.concatenate([starts[i] + tau * widths[i] for i in range(n)] + [[Ta + Tb]])
        X = res["X"][k]
        ts.append(off + pts)
        xs.append(X[0] * p.x_m)
        vs.append(X[1] * g["v_ref"])
        # within IPOPT's constraint tolerance of its bounds: clip to them exactly
        sign = 1.0 if k == 0 else -1.0
        Uk = sign * np.clip(sign * res["U"][k], 0.0, 1.0) * u_max
        us.append(np.append(np.repeat(Uk, _DEGREE + 1), Uk[-1]))
        tg.append(off + starts)
        ug.append(Uk)
    power = res["power"] * 1.0
    err = abs(power - coarse["power"])
    ok = power > 0
    if ok:
        message = (f"converged: the optimal force gives {power:.6g} W against the passive "
                   f"design's {c.power:.6g} W (gain {power / c.power - 1:+.2%}); collocation "
                   f"error estimate {err:.2g} W (mesh halved)")
    else:
        cause = Cause.SOLVER_FAILURE
        message = f"not converged ({cause.value}): the collocation power {power:g} W is not positive"
    return OptimalLoadResult(
        u_max=float(u_max), lam=res["lam"], x_l=x_l, x_r=x_r, t_power=float(T1),
        t_return=float(T2), frequency=1.0 / (T1 + T2), energy_out=res["energy"], power=power,
        passive_power=c.power, passive_c_e=c.free_value, passive_lam=c.lam,
        gain=power / c.power - 1.0, error_estimate=err, n_intervals=n,
        t=np.concatenate(ts), x=np.concatenate(xs), v=np.concatenate(vs), u=np.concatenate(us),
        t_grid=np.concatenate(tg), u_grid=np.concatenate(ug), converged=bool(ok),
        cause=cause, message=message, iterations=res["iterations"],
        time_s=time.perf_counter() - t0)


def load_gain_curve(p: EngineParams, u_max_values, x_l: float | None = None,
                    x_r: float | None = None, n_intervals: int = 40) -> list[OptimalLoadResult]:
    """:func:`optimal_load` at each of ``u_max_values`` (N), sharing the passive design."""
    from .cycle_solvers import solve_cycle
    c = solve_cycle(p, free="c_e", x_l=x_l, x_r=x_r)
    return [optimal_load(p, u, x_l=x_l, x_r=x_r, n_intervals=n_intervals, passive=c)
            for u in u_max_values]
