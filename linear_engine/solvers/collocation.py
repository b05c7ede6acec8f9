"""Direct collocation of the whole stroke, solved by IPOPT.

Unknowns: the bore scale ``lam``, the stroke time ``T`` and the states on a
uniform mesh of ``n_mesh`` intervals of scaled time ``tau = t/T`` in
``[0, 1]``, with ``degree`` Radau IIA or Gauss-Legendre collocation points
per interval. States are scaled to O(1)::

    xs = x / x_m,   vs = v T / x_m,   d xs/dtau = vs,   d vs/dtau = T^2 F / (m_s x_m)

The boundary conditions ``x(0) = x0, v(0) = 0, x(T) = x_s, v(T) = 0`` are
imposed by making those end states constants of the NLP (not variables), so
they hold exactly; ``v >= 0`` is a bound on every free velocity (the points
where the stroke is moving), ``lam`` lies in ``[lam_min, lam_max]`` and ``T``
within a factor 50 of the first guess.

Objective: none (``f = 0``). The collocation and continuity equations
match the unknowns one to one (``2 n_mesh degree`` of each for Radau), so the
solution is an isolated point of a square system: any objective would be
irrelevant there, and a zero one makes IPOPT a damped Newton method on the
collocation equations with a barrier for the bounds.

The NLP is built once per ``(n_mesh, degree, scheme, max_iter)`` on symbolic
engine parameters (SX, exact Hessian), like the stroke integrator.

Accuracy and ``tol``. The answer is the ``lam`` of the discretized stroke:
it differs from the true root by the discretization error (order about
``2 degree - 1`` for Radau, ``2 degree`` for Legendre, in ``1/n_mesh``).
``solve`` re-checks it with ``simulate``, so ``converged`` needs ``tol``
above ``|dx_max/dlam|`` times that error; with the defaults (Radau, degree
4, 20 intervals) ``|lam - lam*|`` measured 4e-10 to 8e-9 (paper-bdc,
``x0 = 0``, an ``x_s != -x0`` case, paper-eq3, ``n = 1.4``), i.e.
``|x_max - x_s|`` about 1e-11 to 3e-10 m, so ``tol=1e-6`` or ``1e-9`` is met but the
default ``tol = 1e-12`` is not. With ``estimate_error`` the stroke is solved
again on ``2 n_mesh`` intervals, warm-started, and ``info`` reports
``discretization_error = |lam(n) - lam(2n)|`` (an estimate of the error of
the returned ``lam(n)``); when that, times ``|dx_max/dlam|``, exceeds ``tol``
the result says to raise ``n_mesh`` or ``degree``.

Symmetry accident (docs/numerics.md, measured here). With ``x0 = -x_s``
and ``f_f = c_e = 0`` (both presets, paper-eq3 *and* paper-bdc: ``p_l_at``
does not matter) the net force at ``lam*`` is odd in ``x``, ``lam*^2`` is
the ratio of the ``(x_m + x)^-n`` and ``(x_m - x)^-n`` coefficients, and the
stroke is point-symmetric in time; any time-symmetric scheme (Gauss-Legendre)
reproduces it exactly at every mesh. Radau IIA is not time-symmetric: it has
its honest ``n_mesh^-(2 degree - 1)`` error there too. That is one reason it
is the default (the others: its last node is the end of the interval, so
``v(T) = 0`` is imposed where the ODE is collocated; it is the usual choice
in direct optimal control). Judge a discretization off that symmetry.

History: ``lam`` at every IPOPT iteration. The first entry carries the
``x_max`` simulated at ``lam0``, the last the collocation's ``x(T)``
(``= x_s`` by construction); the ones between have ``x_max = nan``
(an intermediate iterate is not a stroke). IPOPT calls back in its
restoration phase too, so there can be more entries than ``iter_count + 1``.
The built solvers are cached and share their callback: not thread-safe.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca
import numpy as np

from .. import model
from ..params import EngineParams, ParameterError
from ..limits import IntegrationError
from ..results import Cause
from .base import Outcome, RootProblem, check_int, record

__all__ = ["Options", "run"]

#: T may move this factor either way from its first guess.
_T_RANGE = 50.0
#: Position bounds: halfway from the stroke ends to the heads (inactive at the
#: solution; they only keep the power laws away from the heads).
_X_MARGIN = 0.5


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the collocation method.

    Attributes
    ----------
    n_mesh : int
        Uniform mesh intervals over the stroke (>= 2). The default 40 (with
        Radau degree 4) measured |lam - lam*| <= 5.2e-11 and |x_max - x_s|
        <= 8.7e-13 m on paper-eq3, paper-bdc and a non-symmetric case, so
        the default tol of ``solve`` is met; 20 gave up to 6.1e-9 in lam.
    degree : int
        Collocation points per interval (1..9).
    scheme : {"radau", "legendre"}
        Radau IIA (end point is a collocation point; order 2 degree - 1) or
        Gauss-Legendre (order 2 degree).
    max_iter : int
        Most IPOPT iterations per solve.
    estimate_error : bool
        Also solve on ``2 n_mesh`` intervals (warm-started) and report the
        discretization error estimate ``|lam(n) - lam(2n)|``.
    """

    n_mesh: int = 40
    degree: int = 4
    scheme: str = "radau"
    max_iter: int = 200
    estimate_error: bool = True

    def __post_init__(self):
        check_int("n_mesh", self.n_mesh, 2)
        check_int("degree", self.degree)
        if self.degree > 9:
            raise ParameterError("degree", self.degree, "must be an integer <= 9")
        if self.scheme not in ("radau", "legendre"):
            raise ParameterError("scheme", self.scheme, "must be 'radau' or 'legendre'")
        check_int("max_iter", self.max_iter)
        if not isinstance(self.estimate_error, bool):
            raise ParameterError("estimate_error", self.estimate_error, "must be true or false")


# -- the transcription -------------------------------------------------------
def _nodes(degree: int, scheme: str):
    """Local nodes [0, c_1..c_d], derivative matrix C and end weights D."""
    tau = np.array([0.0] + list(ca.collocation_points(degree, scheme)))
    C = np.zeros((degree + 1, degree + 1))
    D = np.zeros(degree + 1)
    for j in range(degree + 1):
        L = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                L *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = L(1.0)
        dL = np.polyder(L)
        C[j] = dL(tau)
    return tau, C, D


class _Recorder(ca.Callback):
    """IPOPT iteration callback: keeps ``lam`` (the first unknown) of every iterate."""

    def __init__(self, name: str, nx: int, ng: int):
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.lams: list[float] = []
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.lams.append(float(arg[0][0]))
        return [0]


@dataclasses.dataclass(frozen=True, eq=False)
class _Transcription:
    """One built NLP: unknowns ``w = [lam, T/T_ref, (xs, vs) of the free points]``."""

    solver: ca.Function
    recorder: _Recorder
    tau: np.ndarray          # every state point in time order, both ends included
    tau_root: np.ndarray
    n_mesh: int
    degree: int
    scheme: str
    nw: int
    ng: int

    @property
    def n_free(self) -> int:
        return len(self.tau) - 2


@functools.lru_cache(maxsize=16)
def _transcription(n_mesh: int, degree: int, scheme: str, max_iter: int) -> _Transcription:
    P, pvec = model.symbolic_params()
    T_ref = ca.SX.sym("T_ref")
    tau_root, C, D = _nodes(degree, scheme)
    radau = scheme == "radau"
    h = 1.0 / n_mesh

    # State points in time order. Radau: start, then per interval its d
    # collocation points (the last one is the next mesh point). Legendre:
    # start, then per interval d collocation points and the next mesh point.
    taus = [0.0]
    for i in range(n_mesh):
        taus += list(i * h + h * tau_root[1:])
        if not radau:
            taus.append((i + 1) * h)
    n_pts = len(taus)
    n_free = n_pts - 2

    lam, That = ca.SX.sym("lam"), ca.SX.sym("That")
    zfree = ca.SX.sym("z", 2, n_free)
    start = ca.vertcat(P.x0 / P.x_m, 0.0)
    end = ca.vertcat(P.x_s / P.x_m, 0.0)
    Z = [start] + [zfree[:, k] for k in range(n_free)] + [end]
    T = T_ref * That

    zs = ca.SX.sym("zs", 2)
    x, v = P.x_m * zs[0], P.x_m * zs[1] / T
    rhs = ca.Function("rhs", [zs, lam, That, T_ref, pvec],
                      [ca.vertcat(zs[1], T ** 2 * model.force(P, x, v, lam) / (P.m_s * P.x_m))])

    g = []
    per = degree if radau else degree + 1      # points per interval after its start
    for i in range(n_mesh):
        k0 = i * per
        pts = [Z[k0 + j] for j in range(degree + 1)]      # interval start + collocation points
        for r in range(1, degree + 1):
            slope = sum(C[j, r] * pts[j] for j in range(degree + 1)) / h
            g.append(slope - rhs(pts[r], lam, That, T_ref, pvec))
        if not radau:
            g.append(sum(D[j] * pts[j] for j in range(degree + 1)) - Z[k0 + per])
    g = ca.vertcat(*g)
    w = ca.vertcat(lam, That, ca.vec(zfree))
    nlp = {"x": w, "p": ca.vertcat(pvec, T_ref), "f": 0, "g": g}
    nw, ng = int(w.numel()), int(g.numel())
    if nw != ng:                       # the square system (an internal invariant)
        raise RuntimeError(f"collocation NLP is not square: {nw} unknowns, {ng} equations")
    recorder = _Recorder(f"colloc_rec_{n_mesh}_{degree}_{scheme}", nw, ng)
    opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-12,
                      "constr_viol_tol": 1e-12, "acceptable_iter": 0,
                      # Keep the (good) first guess where it is: the bounds are
                      # inactive at the solution, only v >= 0 sits near the ends.
                      "bound_push": 1e-6, "bound_frac": 1e-6, "mu_init": 1e-4},
            "print_time": False, "error_on_fail": False, "iteration_callback": recorder}
    solver = ca.nlpsol(f"colloc_{n_mesh}_{degree}_{scheme}", "ipopt", nlp, opts)
    return _Transcription(solver, recorder, np.array(taus), tau_root, n_mesh, degree, scheme,
                          nw, ng)


def _bounds(tr: _Transcription, p: EngineParams, T_ref: float):
    xlo = (p.x0 - _X_MARGIN * (p.x0 + p.x_m)) / p.x_m
    xhi = (p.x_s + _X_MARGIN * (p.x_m - p.x_s)) / p.x_m
    zlo = np.tile([xlo, 0.0], tr.n_free)
    zhi = np.tile([xhi, np.inf], tr.n_free)
    lbw = np.concatenate([[p.lam_min, 1.0 / _T_RANGE], zlo])
    ubw = np.concatenate([[p.lam_max, _T_RANGE], zhi])
    return lbw, ubw


def _solve(tr: _Transcription, p: EngineParams, lam: float, T: float, xs, vs):
    """Solve from a guess on ``tr.tau`` (scaled states); returns (sol dict, stats, lams)."""
    T_ref = T
    lbw, ubw = _bounds(tr, p, T_ref)
    z = np.column_stack([xs[1:-1], vs[1:-1]]).ravel()
    w0 = np.concatenate([[lam, 1.0], z])
    w0 = np.minimum(np.maximum(w0, lbw), ubw)
    tr.recorder.lams = []
    pv = list(p.resolved().values()) + [T_ref]
    sol = tr.solver(x0=w0, p=pv, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    st = tr.solver.stats()
    w = np.array(sol["x"]).ravel()
    resid = float(np.max(np.abs(np.array(sol["g"])))) if tr.ng else 0.0
    zz = w[2:].reshape(-1, 2)
    xs = np.concatenate([[p.x0 / p.x_m], zz[:, 0], [p.x_s / p.x_m]])
    vs = np.concatenate([[0.0], zz[:, 1], [0.0]])
    # IPOPT relaxes bounds by ~1e-8 relative (bound_relax_factor): put lam back
    # inside [lam_min, lam_max] so that solve() re-checks it.
    lam = min(max(float(w[0]), p.lam_min), p.lam_max)
    out = {"lam": lam, "T": float(w[1] * T_ref), "xs": xs, "vs": vs, "resid": resid}
    return out, st, list(tr.recorder.lams)


def _interpolate(tr: _Transcription, sol: dict, tau_new: np.ndarray):
    """The collocation polynomials of ``sol`` (on ``tr``) at ``tau_new``."""
    radau = tr.scheme == "radau"
    d, N = tr.degree, tr.n_mesh
    per = d if radau else d + 1
    out_x, out_v = np.empty(len(tau_new)), np.empty(len(tau_new))
    for m, t in enumerate(tau_new):
        i = min(int(t * N), N - 1)
        s = t * N - i
        idx = [i * per + j for j in range(d + 1)]
        weights = np.ones(d + 1)
        for j in range(d + 1):
            for r in range(d + 1):
                if r != j:
                    weights[j] *= (s - tr.tau_root[r]) / (tr.tau_root[j] - tr.tau_root[r])
        out_x[m] = weights @ sol["xs"][idx]
        out_v[m] = weights @ sol["vs"][idx]
    return out_x, out_v


def _first_guess(prob: RootProblem, tau: np.ndarray):
    """(lam, T, xs, vs) on ``tau`` from one stroke at ``lam0`` (or a sine if it does not move)."""
    p = prob.p
    lam = min(max(prob.lam0, p.lam_min), p.lam_max)
    try:
        s = prob.ev(prob.lam0)
    except IntegrationError as exc:
        if exc.x_limit is None:
            raise
        s = None        # into the head, or creeping (RootProblem.x_max): no shape to stretch
    D = p.x_s - p.x0
    if s is not None and s.moves and s.t_turn > 0 and s.x_max > p.x0:
        # Stretch the stroke at lam0 so that it ends at x_s (same shape, same time).
        T = s.t_turn
        stretch = D / (s.x_max - p.x0)
        x = p.x0 + stretch * (np.interp(tau * T, s.t, s.x) - p.x0)
        v = stretch * np.interp(tau * T, s.t, s.v)
        return lam, T, x / p.x_m, np.maximum(v, 0.0) * T / p.x_m, True
    # Flat branch (or no turning point) at lam0: x = x0 + D (1 - cos(pi tau)) / 2,
    # a half oscillation whose initial acceleration is the driving force (left
    # gas + heat) at x0 alone: a free-flight time T = pi sqrt(m_s D / (2 F_drive)).
    terms = model.force_terms(p, p.x0, 0.0, 1.0)
    drive = float(terms["left"] + terms["heat"])
    T = math.pi * math.sqrt(p.m_s * D / (2.0 * drive))
    x = p.x0 + 0.5 * D * (1.0 - np.cos(math.pi * tau))
    v = 0.5 * D * math.pi / T * np.sin(math.pi * tau)
    return lam, T, x / p.x_m, v * T / p.x_m, False


def _status_ok(st: dict, resid: float) -> bool:
    # nlpsol does not raise on failure (docs/numerics.md): check both the
    # status and the residual of the collocation equations ourselves.
    return bool(st.get("success", False)) and resid <= 1e-8


def run(prob: RootProblem, opts: Options) -> Outcome:
    p = prob.p
    tr = _transcription(opts.n_mesh, opts.degree, opts.scheme, opts.max_iter)
    lam_g, T_g, xs_g, vs_g, moved = _first_guess(prob, tr.tau)
    x0_sim = prob.x_max(prob.lam0)[0]

    sol, st, lams = _solve(tr, p, lam_g, T_g, xs_g, vs_g)
    ok = _status_ok(st, sol["resid"])
    lam = sol["lam"]
    status = st.get("return_status", "unknown")
    info = {"ipopt_status": status, "ipopt_iter_count": int(st.get("iter_count", 0)),
            "n_mesh": opts.n_mesh, "degree": opts.degree, "scheme": opts.scheme,
            "T": sol["T"], "collocation_residual": sol["resid"],
            "guess": "stroke at lam0" if moved else
                     "sine with free-flight time (flat branch or no turning point at lam0)",
            "discretization_error": math.nan, "lam_refined": math.nan}

    history: list = []
    record(history, prob.lam0, x0_sim)
    for value in lams[1:-1]:
        record(history, value, math.nan)
    record(history, lam, sol["xs"][-1] * p.x_m if ok else math.nan)

    failures = []
    if not ok:
        failures.append(f"IPOPT returned {status} (collocation residual {sol['resid']:.3g}) "
                        f"after {info['ipopt_iter_count']} iterations")
    elif opts.estimate_error:
        fine = _transcription(2 * opts.n_mesh, opts.degree, opts.scheme, opts.max_iter)
        xs_f, vs_f = _interpolate(tr, sol, fine.tau)
        sol_f, st_f, _ = _solve(fine, p, lam, sol["T"], xs_f, vs_f)
        info["refined_ipopt_status"] = st_f.get("return_status", "unknown")
        info["refined_ipopt_iter_count"] = int(st_f.get("iter_count", 0))
        if _status_ok(st_f, sol_f["resid"]):
            info["lam_refined"] = sol_f["lam"]
            info["discretization_error"] = abs(lam - sol_f["lam"])
            # x_max error this implies; the re-check of solve() hits the cache.
            if p.lam_min <= lam <= p.lam_max:
                try:
                    slope = abs(prob.ev(lam).dx_max_dlam)
                except (IntegrationError, ParameterError):
                    slope = math.nan
                est = info["discretization_error"] * slope
                info["x_max_error_estimate"] = est
                if est > 2.0 * prob.tol:
                    failures.append(f"discretization error ~ {est:.2g} m (|dlam| ~ "
                                    f"{info['discretization_error']:.2g}) exceeds tol = "
                                    f"{prob.tol:g} m; raise n_mesh or degree")
        else:
            failures.append(f"the refined solve (n_mesh = {2 * opts.n_mesh}) returned "
                            f"{info['refined_ipopt_status']}: no discretization error estimate")
    return Outcome(lam, info["ipopt_iter_count"], history,
                   failure="; ".join(failures) or None, info=info,
                   cause=Cause.MAX_ITERATIONS if not ok and status == "Maximum_Iterations_Exceeded"
                   else Cause.DISCRETIZATION if ok and failures else None)
