"""Direct collocation of the whole periodic orbit (design problem), solved by IPOPT.

Two phases, each in its own scaled time ``tau = t / T_i`` in ``[0, 1]`` with
a free duration: the power stroke from rest at ``x_L`` to rest at the target
``x_R`` (``T_1``, heat term from ``x_L``: ``model.force_power``), then the
return stroke with the scavenged chamber from rest at ``x_R`` back to rest
at ``x_L`` (``T_2``, ``model.force_return``). Each phase has ``n_mesh``
uniform intervals of ``degree`` Radau IIA points; states scaled to O(1)::

    xs = x / x_m,   vs = v T_i / x_m,   d xs/dtau = vs,   d vs/dtau = T_i^2 F / (m_s x_m)

Unknowns: ``lam``, the free key (scaled by its start), ``T_1``, ``T_2``
(scaled by the start cycle's stroke times) and the free states. The turning
and periodicity conditions ``x(0) = x_L, v(0) = 0, x(T_1) = x_R, v(T_1) = 0``
and ``x(T_2) = x_L, v(T_2) = 0`` (the return phase starting at ``(x_R, 0)``)
are imposed by making those end states constants of the NLP, so they hold
exactly; ``v >= 0`` on the power phase and ``v <= 0`` on the return phase are
bounds. The collocation equations match the unknowns one to one
(``4 n_mesh degree`` each), so the answer is an isolated point of a square
system: objective 0, and IPOPT is a damped Newton method with a barrier for
the bounds. The NLP is built once per ``(free, n_mesh, degree, hessian,
max_iter)`` on symbolic engine parameters (SX), exact Hessian by default.

First guess: one cycle simulated at the starts (``simulate_cycle``), each
stroke stretched linearly onto its target turning points and interpolated
onto the mesh.

Error estimate and refinement. The answer is that of the discretized orbit.
After a solve on ``n`` intervals the orbit is solved again on ``2 n``
(warm-started from the coarse one); ``du`` is the change of ``(lam, key)``
and the estimate, in metres like ``tol``, is ``max |J du|`` with ``J`` the
Jacobian of ``(x_R, x_L')`` in ``(lam, key)`` from one simulated cycle with
sensitivities: the residual the dispatcher's re-check would see at the
coarse answer. The *fine* answer is returned, so the estimate is an upper
bound (Radau IIA's order ``2 degree - 1`` makes the fine error about
``2^(2 degree - 1)`` times smaller). Below ``tol``: done. Above it the mesh
is doubled again, up to ``max_mesh`` intervals per phase; past that cap the
outcome is ``Cause.DISCRETIZATION`` with the estimate and the mesh it would
take (extrapolated with the measured rate). The dispatcher re-checks the
answer by simulating the cycle, as for every method.

``info["orbit"]`` is the collocated orbit at its points (``t, x, v``);
``info["discretization_error"]`` the last estimate, m.

History: the start cycle (simulated), then ``(lam, key)`` of every mesh's
solve (``x_r``, ``x_l_next`` nan: a collocated orbit is not a simulation).
The built solvers are cached: not thread-safe.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import types

import casadi as ca
import numpy as np

from .. import model
from ..cycle import CycleIterate
from ..limits import HEAD_GAP
from ..params import ParameterError, check_int, kick_head
from ..results import Cause
from ..statuses import collocation_status
# as for the stroke: Radau IIA nodes and matrix; T_i within a factor T_RANGE of the start
# cycle's stroke times; positions within X_MARGIN of the way from the targets to the heads
from ..solvers.collocation import T_RANGE, X_MARGIN, radau_nodes
from .base import CycleOutcome, CycleProblem, start_cycle, try_run

__all__ = ["Options", "design"]

@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the cycle's collocation method.

    Attributes
    ----------
    n_mesh : int
        Intervals per phase of the first mesh (>= 2).
    degree : int
        Radau IIA points per interval (1..9); order ``2 degree - 1``.
    max_mesh : int
        Cap on the intervals per phase: the mesh is doubled while the error
        estimate exceeds ``tol`` and the doubled mesh stays within the cap.
    max_iter : int
        Most IPOPT iterations per solve.
    hessian : {"exact", "limited-memory"}
        IPOPT's Hessian: exact (SX, second derivatives) or L-BFGS.
    """

    n_mesh: int = 10
    degree: int = 4
    max_mesh: int = 320
    max_iter: int = 200
    hessian: str = "exact"

    def __post_init__(self):
        check_int("n_mesh", self.n_mesh, 2)
        check_int("degree", self.degree)
        if self.degree > 9:
            raise ParameterError("degree", self.degree, "must be an integer <= 9")
        check_int("max_mesh", self.max_mesh, 2)
        if self.max_mesh < self.n_mesh:
            raise ParameterError("max_mesh", self.max_mesh, f"must be >= n_mesh = {self.n_mesh}")
        check_int("max_iter", self.max_iter)
        if self.hessian not in ("exact", "limited-memory"):
            raise ParameterError("hessian", self.hessian, "must be 'exact' or 'limited-memory'")


#: The keyword options ``solve_cycle(..., method="collocation", **options)`` accepts.
OPTION_KEYS = tuple(f.name for f in dataclasses.fields(Options))


@dataclasses.dataclass(frozen=True, eq=False)
class _Transcription:
    """One built NLP: ``w = [lam, k/k_ref, T_1/T_1ref, T_2/T_2ref, power states,
    return states]``, states ``(xs, vs)`` at the free points of each phase."""

    solver: ca.Function
    tau: np.ndarray          # one phase's state points in time order, both ends included
    n_mesh: int
    degree: int

    @property
    def n_free(self) -> int:
        return len(self.tau) - 2


@functools.lru_cache(maxsize=16)
def _transcription(free: str, n_mesh: int, degree: int, hessian: str,
                   max_iter: int) -> _Transcription:
    P, pvec = model.symbolic_params()
    x_l, x_r, k_ref = ca.SX.sym("x_l"), ca.SX.sym("x_r"), ca.SX.sym("k_ref")
    T_ref = ca.SX.sym("T_ref", 2)
    lam, khat, That = ca.SX.sym("lam"), ca.SX.sym("khat"), ca.SX.sym("That", 2)
    # The model with the free key an unknown of the NLP.
    Q = types.SimpleNamespace(**{**vars(P), free: khat * k_ref})
    root, C, _ = radau_nodes(degree, "radau")
    h = 1.0 / n_mesh
    taus = np.concatenate([[0.0]] + [i * h + h * root[1:] for i in range(n_mesh)])
    n_free = len(taus) - 2
    zs = ca.SX.sym("zs", 2)
    T = ca.SX.sym("T")
    xx, vv = Q.x_m * zs[0], Q.x_m * zs[1] / T
    forces = (model.force_power(Q, xx, vv, lam, x_l), model.force_return(Q, xx, vv, lam))
    Z = ca.SX.sym("z", 2, 2 * n_free)
    ends = ((x_l, x_r), (x_r, x_l))
    g = []
    for ph in range(2):
        Tp = T_ref[ph] * That[ph]
        rhs = ca.vertcat(zs[1], Tp ** 2 * forces[ph] / (Q.m_s * Q.x_m))
        pts = [ca.vertcat(ends[ph][0] / Q.x_m, 0.0)] + \
            [Z[:, ph * n_free + k] for k in range(n_free)] + [ca.vertcat(ends[ph][1] / Q.x_m, 0.0)]
        for i in range(n_mesh):
            seg = pts[i * degree: i * degree + degree + 1]
            for r in range(1, degree + 1):
                slope = sum(C[j, r] * seg[j] for j in range(degree + 1)) / h
                g.append(slope - ca.substitute(rhs, ca.vertcat(zs, T), ca.vertcat(seg[r], Tp)))
    g = ca.vertcat(*g)
    w = ca.vertcat(lam, khat, That, ca.vec(Z))
    nw, ng = int(w.numel()), int(g.numel())
    if nw != ng:                       # the square system (an internal invariant)
        raise RuntimeError(f"cycle collocation NLP is not square: {nw} unknowns, {ng} equations")
    ip = {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-12,
          "constr_viol_tol": 1e-12, "acceptable_iter": 0,
          # keep the (good) first guess where it is: the bounds are inactive at the answer,
          # only the velocity signs sit at the turning points
          "bound_push": 1e-6, "bound_frac": 1e-6, "mu_init": 1e-4}
    if hessian == "limited-memory":
        ip["hessian_approximation"] = "limited-memory"
    nlp = {"x": w, "p": ca.vertcat(pvec, x_l, x_r, k_ref, T_ref), "f": 0, "g": g}
    solver = ca.nlpsol(f"cycle_colloc_{free}_{n_mesh}_{degree}", "ipopt", nlp,
                       {"ipopt": ip, "print_time": False, "error_on_fail": False})
    return _Transcription(solver, taus, n_mesh, degree)


def _bounds(tr: _Transcription, prob: CycleProblem, k_ref: float):
    p = prob.p
    xlo = (prob.x_l - X_MARGIN * (prob.x_l + p.x_m)) / p.x_m
    xhi = (prob.x_r + X_MARGIN * (kick_head(p) * (1 - HEAD_GAP) - prob.x_r)) / p.x_m
    n = tr.n_free
    # the key's rule is > 0 or >= 0; keep m_s (a divisor) and b_l away from 0
    k_lo = 0.0 if prob.free in ("c_e", "c_f", "f_f", "q_in", "p_l") else 1e-3
    lbw = np.concatenate([[p.lam_min, k_lo, 1 / T_RANGE, 1 / T_RANGE],
                          np.tile([xlo, 0.0], n), np.tile([xlo, -np.inf], n)])
    ubw = np.concatenate([[p.lam_max, np.inf, T_RANGE, T_RANGE],
                          np.tile([xhi, np.inf], n), np.tile([xhi, 0.0], n)])
    return lbw, ubw


def _solve(tr: _Transcription, prob: CycleProblem, refs, guess: dict) -> dict:
    """Solve from ``guess`` (lam, k, T (2,), xs, vs (2, n_pts) scaled on ``tr.tau``)."""
    k_ref, T_ref = refs
    lbw, ubw = _bounds(tr, prob, k_ref)
    z = [np.column_stack([guess["xs"][ph, 1:-1], guess["vs"][ph, 1:-1]]).ravel()
         for ph in range(2)]
    w0 = np.concatenate([[guess["lam"], guess["k"] / k_ref], np.asarray(guess["T"]) / T_ref, *z])
    w0 = np.minimum(np.maximum(w0, lbw), ubw)
    pv = list(prob.p.resolved().values()) + [prob.x_l, prob.x_r, k_ref, *T_ref]
    sol = tr.solver(x0=w0, p=pv, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    st = tr.solver.stats()
    w = np.array(sol["x"]).ravel()
    resid = float(np.max(np.abs(np.array(sol["g"]))))
    xm, n = prob.p.x_m, tr.n_free
    zz = w[4:].reshape(2, n, 2)
    ends = ((prob.x_l, prob.x_r), (prob.x_r, prob.x_l))
    xs = np.array([np.concatenate([[a / xm], zz[ph, :, 0], [b / xm]])
                   for ph, (a, b) in enumerate(ends)])
    vs = np.array([np.concatenate([[0.0], zz[ph, :, 1], [0.0]]) for ph in range(2)])
    status = st.get("return_status", "unknown")
    return {"lam": float(w[0]), "k": float(w[1] * k_ref), "T": w[2:4] * np.asarray(T_ref),
            "xs": xs, "vs": vs, "tau": tr.tau, "resid": resid, "status": status,
            "iterations": int(st.get("iter_count", 0)),
            # nlpsol does not raise on failure: check the status and the residual ourselves
            "ok": bool(st.get("success", False)) and resid <= 1e-8}


def _on_mesh(tau_from: np.ndarray, sol: dict, tau_to: np.ndarray) -> dict:
    """``sol`` interpolated (linearly, a warm start) from one mesh's points to another's."""
    return dict(sol, tau=tau_to, xs=np.array([np.interp(tau_to, tau_from, s) for s in sol["xs"]]),
                vs=np.array([np.interp(tau_to, tau_from, s) for s in sol["vs"]]))


def _orbit(prob: CycleProblem, s: dict) -> dict:
    """The collocated orbit at its points: ``t`` (s), ``x`` (m), ``v`` (m/s), the return
    phase after the power phase (its first point, ``x_R`` at rest, not repeated)."""
    T1, T2 = (float(v) for v in s["T"])
    xm, tau = prob.p.x_m, s["tau"]
    return {"t": np.concatenate([tau * T1, T1 + tau[1:] * T2]),
            "x": np.concatenate([s["xs"][0], s["xs"][1, 1:]]) * xm,
            "v": np.concatenate([s["vs"][0] / T1, s["vs"][1, 1:] / T2]) * xm}


def _first_guess(prob: CycleProblem, run, lam: float, k: float, tau: np.ndarray) -> dict:
    """The start cycle's two strokes, each stretched onto its target turning points."""
    xm = prob.p.x_m
    split = int(np.searchsorted(run.t, run.t_power, side="right"))
    t1, x1, v1 = run.t[:split], run.x[:split], run.v[:split]
    t2, x2, v2 = run.t[split - 1:] - run.t_power, run.x[split - 1:], run.v[split - 1:]
    s1 = (prob.x_r - prob.x_l) / (run.x_r - run.x_l)
    s2 = (prob.x_r - prob.x_l) / (run.x_r - run.x_l_next)
    T = np.array([run.t_power, run.t_return])
    xs = np.array([prob.x_l + s1 * (np.interp(tau * T[0], t1, x1) - run.x_l),
                   prob.x_r + s2 * (np.interp(tau * T[1], t2, x2) - run.x_r)]) / xm
    vs = np.array([np.maximum(s1 * np.interp(tau * T[0], t1, v1), 0.0) * T[0],
                   np.minimum(s2 * np.interp(tau * T[1], t2, v2), 0.0) * T[1]]) / xm
    return {"lam": lam, "k": k, "T": T, "xs": xs, "vs": vs}


def design(prob: CycleProblem, lam0: float, start: float, **options) -> CycleOutcome:
    """Solve the design problem by collocation from ``(lam0, start)``; ``options`` are the
    fields of :class:`Options`."""
    opts = Options(**options)
    history: list = []
    run, failed = start_cycle(prob, lam0, start, history)
    if failed:
        return failed
    refs = (start, (run.t_power, run.t_return))
    n = opts.n_mesh
    tr = _transcription(prob.free, n, opts.degree, opts.hessian, opts.max_iter)
    sol = _solve(tr, prob, refs, _first_guess(prob, run, lam0, start, tr.tau))
    iters = sol["iterations"]
    meshes = [n]
    info = {"degree": opts.degree, "hessian": opts.hessian, "max_mesh": opts.max_mesh,
            "meshes": meshes, "discretization_error": math.nan}

    def outcome(s, failure=None, cause=None):
        history.append(CycleIterate(s["lam"], s["k"], prob.x_l, math.nan, math.nan))
        T1, T2 = (float(v) for v in s["T"])
        info.update(n_mesh=meshes[-1], T_1=T1, T_2=T2, ipopt_status=s["status"],
                    collocation_residual=s["resid"], orbit=_orbit(prob, s))
        lam = min(max(s["lam"], prob.p.lam_min), prob.p.lam_max)   # IPOPT relaxes bounds
        return CycleOutcome(lam, max(s["k"], 0.0), prob.x_l, iters, history, failure, cause,
                            info=info)

    def not_solved(s):
        p = prob.p

        def what(at=""):
            return collocation_status(s["status"], s["resid"], 1e-8,
                                      f" on {meshes[-1]} intervals per phase{at}")
        if min(abs(s["lam"] - p.lam_min), abs(s["lam"] - p.lam_max)) <= 1e-6 * s["lam"]:
            return outcome(s, what(f" with lam = {s['lam']:.6g} at a bound of [lam_min, "
                                   f"lam_max] = [{p.lam_min!r}, {p.lam_max!r}]")[1],
                           Cause.NO_PERIODIC_ORBIT)
        if s["k"] <= 1e-6 * start:
            return outcome(s, what(f" with {prob.free} = {s['k']:.3g} at its bound")[1],
                           Cause.FREE_KEY_OUT_OF_BOUNDS)
        status_cause, why = what()
        return outcome(s, why, Cause.MAX_ITERATIONS
                       if status_cause is Cause.MAX_ITERATIONS else Cause.SOLVER_FAILURE)

    if not sol["ok"]:
        return not_solved(sol)
    J, ests = None, []
    while True:
        if 2 * n > opts.max_mesh:
            if ests:
                rate = ests[-1] / ests[-2] if len(ests) > 1 else 2.0 ** -(2 * opts.degree - 1)
                rate = min(max(rate, 1e-6), 0.5)
                need = n * 2 ** math.ceil(math.log(prob.tol / ests[-1]) / math.log(rate))
                what = (f"error estimate {ests[-1]:.3g} m > tol = {prob.tol:g} m on "
                        f"{n} intervals per phase (cap max_mesh = {opts.max_mesh}); about "
                        f"{need} intervals per phase would be needed")
            else:
                what = (f"no error estimate: a mesh of 2 n_mesh = {2 * n} intervals per phase "
                        f"exceeds the cap max_mesh = {opts.max_mesh}")
            return outcome(sol, what, Cause.DISCRETIZATION)
        fine_tr = _transcription(prob.free, 2 * n, opts.degree, opts.hessian, opts.max_iter)
        fine = _solve(fine_tr, prob, refs, _on_mesh(tr.tau, sol, fine_tr.tau))
        iters += fine["iterations"]
        meshes.append(2 * n)
        if not fine["ok"]:
            return not_solved(fine)
        if J is None:       # the residuals' Jacobian in (lam, key), from one simulated cycle
            jr, err = try_run(prob, fine["lam"], fine["k"], directions=("lam", "free"))
            if err:
                return outcome(fine, f"the cycle at the collocation's answer failed: "
                               f"{err.reason}", err.cause)
            J = np.array([jr.dx_r[:2], jr.dx_l_next[:2]])
        du = np.array([sol["lam"] - fine["lam"], sol["k"] - fine["k"]])
        ests.append(float(np.max(np.abs(J @ du))))
        info.update(discretization_error=ests[-1], lam_change=abs(du[0]), key_change=abs(du[1]),
                    estimates=list(ests))
        history.append(CycleIterate(sol["lam"], sol["k"], prob.x_l, math.nan, math.nan))
        tr, sol, n = fine_tr, fine, 2 * n
        if ests[-1] <= prob.tol:
            return outcome(sol)
