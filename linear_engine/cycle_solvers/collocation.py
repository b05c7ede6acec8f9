"""Direct collocation of the whole periodic orbit, solved by IPOPT (design problem).

Two phases, the power stroke and the return stroke, each on its own uniform
mesh of ``n_mesh`` intervals of scaled time ``tau = t/T_i`` in ``[0, 1]``
with ``degree`` Radau IIA points per interval, and its own free duration
``T_i``. States are scaled to O(1) as in the stroke's collocation::

    xs = x / x_m,   vs = v T_i / x_m,   d xs/dtau = vs,   d vs/dtau = T_i^2 F_i / (m_s x_m)

with ``F_1`` the power stroke's force (heat released at the target ``x_L``)
and ``F_2`` the return stroke's (docs/cycle.md). Unknowns: ``lam``, the free
key ``k`` (scaled by its start), ``T_1``, ``T_2`` (scaled by the first
guess's) and every state point of both phases, their ends included.
Constraints, besides the collocation equations:

    turning points:   v_1(0) = 0, v_1(T_1) = 0, v_2(0) = 0, v_2(T_2) = 0
    targets:          x_1(0) = x_L, x_1(T_1) = x_R
    scavenging:       x_2(0) = x_1(T_1)
    periodicity:      x_2(T_2) = x_1(0)

and the bounds ``v >= 0`` on the power stroke, ``v <= 0`` on the return
stroke, ``lam`` in ``[lam_min, lam_max]``, ``k >= 0`` and each ``T_i``
within a factor 50 of its guess. The equations match the unknowns one to
one (a square system: no objective, IPOPT is a damped Newton method with a
barrier for the bounds). The NLP is built once per ``(free, n_mesh, degree,
max_iter)`` on symbolic engine parameters (SX, exact Hessian).

First guess: one simulated cycle at the starts, each stroke stretched so
that it ends at its target (same shape, same duration).

Accuracy: the answer is that of the discretized orbit. With
``estimate_error`` the orbit is solved again on ``2 n_mesh`` intervals,
warm-started from the coarse solution's polynomials, and ``info`` reports
``discretization_error``, the larger relative change of ``lam`` and ``k``;
the refined answer is the one returned (the coarse one is in ``info``). The
dispatcher re-checks it by simulating the cycle: ``converged`` needs ``tol``
above what the remaining discretization error leaves in the turning points.
"""
from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from .. import model
from ..cycle import CycleIterate
from ..results import Cause
from ..solvers.collocation import _nodes as _stroke_nodes
from .base import CycleOutcome, CycleProblem, try_run

__all__ = ["design", "N_MESH", "DEGREE"]

#: Mesh intervals per stroke, and Radau points per interval (the defaults).
N_MESH, DEGREE = 20, 5
#: Each T_i may move this factor either way from its guess.
_T_RANGE = 50.0
#: Position bounds: this fraction of the way from the targets to the heads.
_X_MARGIN = 0.5


def _nodes(degree: int):
    """Local Radau nodes [0, c_1..c_d] and the derivative matrix C of their Lagrange basis
    (the stroke's collocation builds them)."""
    tau, C, _ = _stroke_nodes(degree, "radau")
    return tau, C


def _tau(n_mesh: int, degree: int) -> np.ndarray:
    """Every state point of one phase in time order (start, then d points per interval)."""
    root = _nodes(degree)[0]
    h = 1.0 / n_mesh
    return np.concatenate([[0.0]] + [i * h + h * root[1:] for i in range(n_mesh)])


@functools.lru_cache(maxsize=16)
def _transcription(free: str, n_mesh: int, degree: int, max_iter: int):
    """``(solver, n_pts)``: the NLP in ``w = [lam, k/k_ref, T_1/T1_ref, T_2/T2_ref,
    z_1 (2 x n_pts), z_2 (2 x n_pts)]`` with parameters ``[keys..., x_L, x_R, k_ref,
    T1_ref, T2_ref]``."""
    P, pvec = model.symbolic_params()
    x_l, x_r, k_ref, t1_ref, t2_ref = (ca.SX.sym(n) for n in ("x_L", "x_R", "k_ref", "T1", "T2"))
    root, C = _nodes(degree)
    h = 1.0 / n_mesh
    n_pts = n_mesh * degree + 1
    lam, khat, t1, t2 = (ca.SX.sym(n) for n in ("lam", "khat", "t1", "t2"))
    z1, z2 = ca.SX.sym("z1", 2, n_pts), ca.SX.sym("z2", 2, n_pts)
    T1, T2 = t1_ref * t1, t2_ref * t2

    def rhs(zk, T, power):
        x, v = P.x_m * zk[0], P.x_m * zk[1] / T
        F = model.force_power(P, x, v, lam, x_l) if power else model.force_return(P, x, v, lam)
        return ca.vertcat(zk[1], T ** 2 * F / (P.m_s * P.x_m))

    g = []
    for Z, T, power in ((z1, T1, True), (z2, T2, False)):
        for i in range(n_mesh):
            pts = [Z[:, i * degree + j] for j in range(degree + 1)]
            for r in range(1, degree + 1):
                slope = sum(C[j, r] * pts[j] for j in range(degree + 1)) / h
                g.append(slope - rhs(pts[r], T, power))
    last = n_pts - 1
    g += [z1[0, 0] - x_l / P.x_m, z1[1, 0], z1[0, last] - x_r / P.x_m, z1[1, last],
          z2[0, 0] - z1[0, last], z2[1, 0], z2[0, last] - z1[0, 0], z2[1, last]]
    g = ca.substitute(ca.vertcat(*g), getattr(P, free), k_ref * khat)
    w = ca.vertcat(lam, khat, t1, t2, ca.vec(z1), ca.vec(z2))
    nlp = {"x": w, "p": ca.vertcat(pvec, x_l, x_r, k_ref, t1_ref, t2_ref), "f": 0, "g": g}
    if w.numel() != g.numel():          # the square system (an internal invariant)
        raise RuntimeError(f"cycle collocation NLP is not square: {w.numel()} unknowns, "
                           f"{g.numel()} equations")
    opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-12,
                      "constr_viol_tol": 1e-12, "acceptable_iter": 0,
                      "bound_push": 1e-8, "bound_frac": 1e-8, "mu_init": 1e-6,
                      "bound_relax_factor": 0.0},
            "print_time": False, "error_on_fail": False}
    return ca.nlpsol(f"cycle_colloc_{free}_{n_mesh}_{degree}", "ipopt", nlp, opts), n_pts


def _bounds(prob: CycleProblem, n_pts: int, k_ref: float):
    p = prob.p
    x_mr = p.x_m if p.x_mr is None else p.x_mr
    lo = (prob.x_l - _X_MARGIN * (prob.x_l + p.x_m)) / p.x_m
    hi = (prob.x_r + _X_MARGIN * (x_mr - prob.x_r)) / p.x_m
    lbw = np.concatenate([[p.lam_min, 0.0, 1 / _T_RANGE, 1 / _T_RANGE],
                          np.tile([lo, 0.0], n_pts), np.tile([lo, -np.inf], n_pts)])
    ubw = np.concatenate([[p.lam_max, np.inf, _T_RANGE, _T_RANGE],
                          np.tile([hi, np.inf], n_pts), np.tile([hi, 0.0], n_pts)])
    return lbw, ubw


def _solve(prob: CycleProblem, n_mesh: int, degree: int, max_iter: int, guess: dict):
    """Solve from ``guess`` (lam, k, T1, T2, z1, z2 on this mesh); the solution dict."""
    solver, n_pts = _transcription(prob.free, n_mesh, degree, max_iter)
    k_ref = guess["k"] if guess["k"] > 0 else 1.0
    pv = list(prob.p.resolved().values()) + [prob.x_l, prob.x_r, k_ref, guess["T1"],
                                             guess["T2"]]
    w0 = np.concatenate([[guess["lam"], guess["k"] / k_ref, 1.0, 1.0],
                         guess["z1"].T.ravel(), guess["z2"].T.ravel()])
    lbw, ubw = _bounds(prob, n_pts, k_ref)
    w0 = np.minimum(np.maximum(w0, lbw), ubw)
    sol = solver(x0=w0, p=pv, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    st = solver.stats()
    w = np.array(sol["x"]).ravel()
    resid = float(np.max(np.abs(np.array(sol["g"]))))
    z = w[4:]
    return {"lam": float(w[0]), "k": float(w[1] * k_ref), "T1": float(w[2] * guess["T1"]),
            "T2": float(w[3] * guess["T2"]), "z1": z[:2 * n_pts].reshape(n_pts, 2).T,
            "z2": z[2 * n_pts:].reshape(n_pts, 2).T, "resid": resid,
            "ok": bool(st.get("success", False)) and resid <= 1e-9,
            "status": st.get("return_status", "unknown"), "iter": int(st.get("iter_count", 0))}


def _interpolate(z: np.ndarray, n_mesh: int, degree: int, tau_new: np.ndarray) -> np.ndarray:
    """The collocation polynomials of the phase states ``z`` (2 x n_pts) at ``tau_new``."""
    root = _nodes(degree)[0]
    out = np.empty((2, len(tau_new)))
    for m, t in enumerate(tau_new):
        i = min(int(t * n_mesh), n_mesh - 1)
        s = t * n_mesh - i
        wts = np.ones(degree + 1)
        for j in range(degree + 1):
            for r in range(degree + 1):
                if r != j:
                    wts[j] *= (s - root[r]) / (root[j] - root[r])
        out[:, m] = z[:, i * degree: i * degree + degree + 1] @ wts
    return out


def _stretched(t, x, v, T, a, b, tau) -> np.ndarray:
    """One simulated stroke from ``x[0]`` to ``x[-1]`` over ``T``, stretched to run from
    ``a`` to ``b``, sampled at ``tau`` (scaled states)."""
    s = (b - a) / (x[-1] - x[0])
    xs = a + s * (np.interp(tau * T, t, x) - x[0])
    vs = s * np.interp(tau * T, t, v) * T
    return np.vstack([xs, vs])


def _first_guess(prob: CycleProblem, run, lam0: float, k0: float, n_mesh: int, degree: int):
    p = prob.p
    tau = _tau(n_mesh, degree)
    t, x, v = np.asarray(run.t), np.asarray(run.x), np.asarray(run.v)
    cut = int(np.searchsorted(t, run.t_power, side="right"))
    t1, x1, v1 = t[:cut], x[:cut], v[:cut]
    t2, x2, v2 = t[cut - 1:] - run.t_power, x[cut - 1:], v[cut - 1:]
    z1 = _stretched(t1, x1, np.maximum(v1, 0), run.t_power, prob.x_l, prob.x_r, tau) / \
        np.array([[p.x_m], [p.x_m]])
    z2 = _stretched(t2, x2, np.minimum(v2, 0), run.t_return, prob.x_r, prob.x_l, tau) / \
        np.array([[p.x_m], [p.x_m]])
    return {"lam": lam0, "k": k0, "T1": run.t_power, "T2": run.t_return, "z1": z1, "z2": z2}


def design(prob: CycleProblem, lam0: float, start: float, n_mesh: int = N_MESH,
           degree: int = DEGREE, max_iter: int = 200,
           estimate_error: bool = True) -> CycleOutcome:
    history: list = []
    run, err = try_run(prob, lam0, start)
    if err:
        return CycleOutcome(lam0, start, prob.x_l, 0, history, f"at the start: {err.reason}",
                            err.cause)
    history.append(CycleIterate(lam0, start, prob.x_l, run.x_r, run.x_l_next))
    guess = _first_guess(prob, run, lam0, start, n_mesh, degree)
    sol = _solve(prob, n_mesh, degree, max_iter, guess)
    info = {"n_mesh": n_mesh, "degree": degree, "scheme": "radau", "ipopt_status": sol["status"],
            "ipopt_iter_count": sol["iter"], "collocation_residual": sol["resid"],
            "T_1": sol["T1"], "T_2": sol["T2"], "discretization_error": math.nan}
    iters = sol["iter"]
    history.append(CycleIterate(sol["lam"], sol["k"], prob.x_l, math.nan, math.nan))
    if not sol["ok"]:
        return CycleOutcome(sol["lam"], sol["k"], prob.x_l, iters, history,
                            f"IPOPT returned {sol['status']} (collocation residual "
                            f"{sol['resid']:.3g}) after {iters} iterations",
                            _cause(prob, sol), info)
    if estimate_error:
        tau_f = _tau(2 * n_mesh, degree)
        fine = {"lam": sol["lam"], "k": sol["k"], "T1": sol["T1"], "T2": sol["T2"],
                "z1": _interpolate(sol["z1"], n_mesh, degree, tau_f),
                "z2": _interpolate(sol["z2"], n_mesh, degree, tau_f)}
        ref = _solve(prob, 2 * n_mesh, degree, max_iter, fine)
        iters += ref["iter"]
        info.update(refined_ipopt_status=ref["status"], refined_ipopt_iter_count=ref["iter"],
                    lam_coarse=sol["lam"], value_coarse=sol["k"])
        if not ref["ok"]:
            return CycleOutcome(sol["lam"], sol["k"], prob.x_l, iters, history,
                                f"the refined solve (n_mesh = {2 * n_mesh}) returned "
                                f"{ref['status']}: no discretization error estimate",
                                Cause.SOLVER_FAILURE, info)
        info["discretization_error"] = max(abs(ref["lam"] / sol["lam"] - 1),
                                           abs(ref["k"] / sol["k"] - 1) if sol["k"] else 0.0)
        info.update(T_1=ref["T1"], T_2=ref["T2"])
        sol = ref
        history.append(CycleIterate(sol["lam"], sol["k"], prob.x_l, math.nan, math.nan))
    return CycleOutcome(sol["lam"], sol["k"], prob.x_l, iters, history, None, None, info)


def _cause(prob: CycleProblem, sol: dict) -> Cause:
    """Why the NLP failed, where its last iterate says so."""
    p = prob.p
    if sol["k"] <= 1e-9 * max(abs(sol["k"]), 1.0):
        return Cause.FREE_KEY_OUT_OF_BOUNDS
    if not p.lam_min < sol["lam"] < p.lam_max:
        return Cause.NO_PERIODIC_ORBIT
    return Cause.SOLVER_FAILURE
