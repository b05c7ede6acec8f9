"""Direct collocation of the whole stroke, solved by IPOPT.

Unknowns: the bore scale ``lam``, the stroke time ``T`` and the states on a
mesh of ``n_mesh`` intervals of scaled time ``tau = t/T`` in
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
engine parameters and interval widths (SX, exact Hessian), like the stroke
integrator.

Accuracy and ``tol``. The answer is the ``lam`` of the discretized stroke:
it differs from the true root by the discretization error (order
``2 degree - 1`` for Radau, ``2 degree`` for Legendre, in ``1/n_mesh``).
``solve`` re-checks it with ``simulate``, so ``converged`` needs ``tol``
above ``|dx_max/dlam|`` times that error. With ``estimate_error`` (the
default) the stroke is solved again with every interval halved,
warm-started, and ``info`` reports ``discretization_error = |lam(n) -
lam(2n)|`` (an estimate of the error of the returned ``lam(n)``) and
``x_max_error_estimate`` (that times ``|dx_max/dlam|``). While the latter
exceeds ``tol / 2`` the mesh is halved again, up to ``max_mesh`` intervals;
past that (or when the scheme's order extrapolates the estimate to a mesh
beyond it) the result is not converged with cause
``discretization_error``, and the message gives the estimate and the mesh
that would be needed (``info["n_mesh_needed"]``). The mesh is graded by
default (finer where the first guess is fast: a start or a turn near a
head). Measured errors against mesh size: ``benchmarks/discretization.py``
and ``benchmarks/README.md``.

Symmetry accident (docs/numerics.md, "The collocation symmetry accident").
With ``x0 = -x_s`` and ``f_f = c_e = 0`` (both presets, paper-eq3 *and*
paper-bdc: ``p_l_at`` does not matter) the net force at ``lam*`` is odd in
``x``, ``lam*^2`` is
the ratio of the ``(x_m + x)^-n`` and ``(x_m - x)^-n`` coefficients, and the
stroke is point-symmetric in time; any time-symmetric scheme (Gauss-Legendre)
reproduces it exactly on every uniform (time-symmetric) mesh. Radau IIA is
not time-symmetric: it has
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

from .. import model, reference
from ..params import EngineParams, ParameterError, kick_head
from ..limits import IntegrationError
from ..results import Cause
from ..statuses import collocation_status
from .base import Outcome, RootProblem, check_int, record
from .shooting import scaled_ode

__all__ = ["Options", "run",
           # for the package's other modules
           "T_RANGE", "X_MARGIN", "radau_nodes"]

#: T may move this factor either way from its first guess.
T_RANGE = 50.0
#: Position bounds: halfway from the stroke ends to the heads (inactive at the
#: solution; they only keep the power laws away from the heads).
X_MARGIN = 0.5


@dataclasses.dataclass(frozen=True)
class Options:
    """Options of the collocation method.

    Attributes
    ----------
    n_mesh : int
        Mesh intervals over the stroke on the first solve (>= 2).
    degree : int
        Collocation points per interval (1..9).
    scheme : {"radau", "legendre"}
        Radau IIA (end point is a collocation point; order 2 degree - 1) or
        Gauss-Legendre (order 2 degree).
    max_iter : int
        Most IPOPT iterations per solve.
    estimate_error : bool
        Also solve on ``2 n_mesh`` intervals (warm-started) and report the
        discretization error estimate ``|lam(n) - lam(2n)|``; while that,
        times ``|dx_max/dlam|``, exceeds half of ``tol``, halve every interval
        and solve again (up to ``max_mesh``).
    max_mesh : int
        The finest mesh the refinement may solve on (intervals). Past it, or
        as soon as the scheme's order extrapolates the estimate to a mesh
        beyond it, the result is not converged with cause
        ``discretization_error`` and the mesh that would be needed.
    mesh : {"graded", "uniform"}
        Interval widths: ``graded`` equidistributes the inverse local time
        scale of the first guess (finer near a head, see :func:`_graded`);
        ``uniform`` is ``1 / n_mesh`` everywhere. Refinement halves every interval.
    """

    n_mesh: int = 40
    degree: int = 4
    scheme: str = "radau"
    max_iter: int = 200
    estimate_error: bool = True
    max_mesh: int = 640
    mesh: str = "graded"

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
        check_int("max_mesh", self.max_mesh, 2)
        if self.mesh not in ("graded", "uniform"):
            raise ParameterError("mesh", self.mesh, "must be 'graded' or 'uniform'")


# -- the transcription -------------------------------------------------------
def radau_nodes(degree: int, scheme: str):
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
    """One built NLP: unknowns ``w = [lam, T/T_ref, (xs, vs) of the free points]``,
    parameters ``[engine parameters, T_ref, the n_mesh interval widths]``."""

    solver: ca.Function
    recorder: _Recorder
    tau_root: np.ndarray
    n_mesh: int
    degree: int
    scheme: str
    nw: int
    ng: int

    @property
    def per(self) -> int:
        """State points per interval after its start."""
        return self.degree if self.scheme == "radau" else self.degree + 1

    @property
    def n_free(self) -> int:
        return self.n_mesh * self.per - 1

    def tau(self, edges: np.ndarray) -> np.ndarray:
        """Every state point in time order on the mesh ``edges`` (both ends included).

        Radau: start, then per interval its d collocation points (the last one
        is the next mesh point). Legendre: start, then per interval d
        collocation points and the next mesh point.
        """
        h = np.diff(edges)
        local = self.tau_root[1:] if self.scheme == "radau" else np.append(self.tau_root[1:], 1.0)
        pts = edges[:-1, None] + h[:, None] * local[None, :]
        return np.concatenate([[0.0], pts.ravel()])


@functools.lru_cache(maxsize=16)
def _transcription(n_mesh: int, degree: int, scheme: str, max_iter: int) -> _Transcription:
    P, pvec = model.symbolic_params()
    T_ref = ca.SX.sym("T_ref")
    h = ca.SX.sym("h", n_mesh)             # interval widths in tau, summing to 1
    tau_root, C, D = radau_nodes(degree, scheme)
    radau = scheme == "radau"
    per = degree if radau else degree + 1
    n_free = n_mesh * per - 1

    lam, That = ca.SX.sym("lam"), ca.SX.sym("That")
    zfree = ca.SX.sym("z", 2, n_free)
    start = ca.vertcat(P.x0 / P.x_m, 0.0)
    end = ca.vertcat(P.x_s / P.x_m, 0.0)
    Z = [start] + [zfree[:, k] for k in range(n_free)] + [end]

    zs = ca.SX.sym("zs", 2)
    rhs = ca.Function("rhs", [zs, lam, That, T_ref, pvec], [scaled_ode(P, zs, lam, T_ref * That)])

    g = []
    for i in range(n_mesh):
        k0 = i * per
        pts = [Z[k0 + j] for j in range(degree + 1)]      # interval start + collocation points
        for r in range(1, degree + 1):
            slope = sum(C[j, r] * pts[j] for j in range(degree + 1)) / h[i]
            g.append(slope - rhs(pts[r], lam, That, T_ref, pvec))
        if not radau:
            g.append(sum(D[j] * pts[j] for j in range(degree + 1)) - Z[k0 + per])
    g = ca.vertcat(*g)
    w = ca.vertcat(lam, That, ca.vec(zfree))
    nlp = {"x": w, "p": ca.vertcat(pvec, T_ref, h), "f": 0, "g": g}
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
    return _Transcription(solver, recorder, tau_root, n_mesh, degree, scheme, nw, ng)


def _bounds(tr: _Transcription, p: EngineParams, T_ref: float):
    xlo = (p.x0 - X_MARGIN * (p.x0 + p.x_m)) / p.x_m
    xhi = (p.x_s + X_MARGIN * (kick_head(p) - p.x_s)) / p.x_m
    zlo = np.tile([xlo, 0.0], tr.n_free)
    zhi = np.tile([xhi, np.inf], tr.n_free)
    lbw = np.concatenate([[p.lam_min, 1.0 / T_RANGE], zlo])
    ubw = np.concatenate([[p.lam_max, T_RANGE], zhi])
    return lbw, ubw


def _solve(tr: _Transcription, p: EngineParams, edges: np.ndarray, lam: float, T: float, xs, vs):
    """Solve from a guess on ``tr.tau(edges)`` (scaled states); returns (sol dict, stats, lams)."""
    T_ref = T
    lbw, ubw = _bounds(tr, p, T_ref)
    z = np.column_stack([xs[1:-1], vs[1:-1]]).ravel()
    w0 = np.concatenate([[lam, 1.0], z])
    w0 = np.minimum(np.maximum(w0, lbw), ubw)
    tr.recorder.lams = []
    pv = list(p.resolved().values()) + [T_ref] + list(np.diff(edges))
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
    out = {"lam": lam, "T": float(w[1] * T_ref), "xs": xs, "vs": vs, "resid": resid,
           "edges": edges}
    return out, st, list(tr.recorder.lams)


def _interpolate(tr: _Transcription, sol: dict, tau_new: np.ndarray):
    """The collocation polynomials of ``sol`` (on ``tr`` and its mesh) at ``tau_new``."""
    d, per, edges = tr.degree, tr.per, sol["edges"]
    out_x, out_v = np.empty(len(tau_new)), np.empty(len(tau_new))
    for m, t in enumerate(tau_new):
        i = min(max(int(np.searchsorted(edges, t, side="right")) - 1, 0), tr.n_mesh - 1)
        s = (t - edges[i]) / (edges[i + 1] - edges[i])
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
    # status and the residual of the collocation equations ourselves. The
    # system is square: a solve that stopped because its step fell below
    # round-off on a fine mesh is a solution if the equations hold to that.
    if st.get("return_status") == "Search_Direction_Becomes_Too_Small":
        return resid <= 1e-10
    return bool(st.get("success", False)) and resid <= 1e-8


def _split(edges: np.ndarray) -> np.ndarray:
    """The mesh with every interval halved."""
    mid = 0.5 * (edges[1:] + edges[:-1])
    return np.insert(edges, np.arange(1, len(edges)), mid)


def order(scheme: str, degree: int) -> int:
    """The order of ``lam`` in ``1/n_mesh``: ``2 degree - 1`` (Radau), ``2 degree`` (Legendre)."""
    return 2 * degree - 1 if scheme == "radau" else 2 * degree


#: The uniform share of the graded mesh's density (see :func:`_graded`).
_BLEND = 1.0


def _graded(prob: RootProblem, n: int) -> np.ndarray:
    """A mesh of ``n`` intervals dense where the guessed stroke is fast.

    The local time scale of a power-law force near a head is about
    ``sqrt(gap / |a|)`` (the gap to the nearer head, the acceleration, both
    scaled): the mesh equidistributes its inverse ``sqrt(|a| / gap)`` along
    the first guess, plus ``_BLEND`` times its mean (so that some intervals
    stay spread over the whole stroke): a start or a turn near a head (a stiff
    bounce) gets the intervals it needs.
    """
    p = prob.p
    tau = np.linspace(0.0, 1.0, 20 * n + 1)
    lam, T, xs, vs, _ = _first_guess(prob, tau)
    x, v = p.x_m * xs, p.x_m * vs / T
    acc = np.abs(T ** 2 * reference.force(p, x, lam, v) / (p.m_s * p.x_m))
    gap = np.maximum(np.minimum(kick_head(p) / p.x_m - xs, 1.0 + xs), 1e-12)
    m = np.sqrt(acc / gap)
    if not np.all(np.isfinite(m)) or not m.max() > 0:
        return np.linspace(0.0, 1.0, n + 1)
    m = m + _BLEND * m.mean()
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(tau))])
    edges = np.interp(np.linspace(0.0, cum[-1], n + 1), cum, tau)
    edges[0], edges[-1] = 0.0, 1.0
    return edges


def run(prob: RootProblem, opts: Options) -> Outcome:
    p = prob.p
    n = opts.n_mesh
    tr = _transcription(n, opts.degree, opts.scheme, opts.max_iter)
    edges = _graded(prob, n) if opts.mesh == "graded" else np.linspace(0.0, 1.0, n + 1)
    lam_g, T_g, xs_g, vs_g, moved = _first_guess(prob, tr.tau(edges))
    x0_sim = prob.x_max(prob.lam0)[0]

    sol, st, lams = _solve(tr, p, edges, lam_g, T_g, xs_g, vs_g)
    ok = _status_ok(st, sol["resid"])
    status = st.get("return_status", "unknown")
    info = {"ipopt_status": status, "ipopt_iter_count": int(st.get("iter_count", 0)),
            "n_mesh": n, "degree": opts.degree, "scheme": opts.scheme,
            "T": sol["T"], "collocation_residual": sol["resid"],
            "guess": "stroke at lam0" if moved else
                     "sine with free-flight time (flat branch or no turning point at lam0)",
            "discretization_error": math.nan, "lam_refined": math.nan, "meshes": [n]}
    history: list = []
    record(history, prob.lam0, x0_sim)
    iterates = lams[1:-1]

    failures, cause = [], None
    if not ok:
        cause, why = collocation_status(status, sol["resid"], 1e-8,
                                        f" after {info['ipopt_iter_count']} iterations")
        failures.append(why)
    elif opts.estimate_error:
        sol, n, more = _refine(prob, opts, tr, edges, sol, iterates, info)
        failures += more
    lam = sol["lam"]
    info.update({"n_mesh": n, "T": sol["T"], "collocation_residual": sol["resid"]})
    for value in iterates:
        record(history, value, math.nan)
    record(history, lam, sol["xs"][-1] * p.x_m if ok else math.nan)
    return Outcome(lam, info["ipopt_iter_count"], history,
                   failure="; ".join(failures) or None, info=info,
                   cause=(cause if cause is Cause.MAX_ITERATIONS else None) if not ok
                   else info.pop("cause", None))


#: Refinement stops when the x_max error estimate is below this share of tol
#: (the re-check by simulation must still find |x_max - x_s| <= tol).
_TARGET = 0.5


def _refine(prob: RootProblem, opts: Options, tr: _Transcription, edges, sol, iterates: list,
            info: dict):
    """Halve every interval until ``|lam(n) - lam(2n)| |dx_max/dlam| <= _TARGET tol``.

    Returns ``(solution on n, n, failures)``: the coarse solution of the last
    pair, whose error the pair estimates (the finer one is in ``info``).
    Stops at ``2 n > max_mesh``, or as soon as the scheme's order extrapolates
    the estimate to a mesh beyond that (the cause is then
    ``discretization_error``).
    """
    p, n, q = prob.p, tr.n_mesh, order(opts.scheme, opts.degree)
    target = _TARGET * prob.tol
    slope = None
    while True:
        fine_edges = _split(edges)
        fine = _transcription(2 * n, opts.degree, opts.scheme, opts.max_iter)
        xs_f, vs_f = _interpolate(tr, sol, fine.tau(fine_edges))
        sol_f, st_f, lams_f = _solve(fine, p, fine_edges, sol["lam"], sol["T"], xs_f, vs_f)
        iterates += lams_f[1:-1]
        info["meshes"].append(2 * n)
        info["refined_ipopt_status"] = st_f.get("return_status", "unknown")
        info["refined_ipopt_iter_count"] = int(st_f.get("iter_count", 0))
        info["ipopt_iter_count"] += info["refined_ipopt_iter_count"]
        if not _status_ok(st_f, sol_f["resid"]):
            info["x_max_error_estimate"] = math.nan      # that of the last pair solved
            why = collocation_status(info["refined_ipopt_status"], sol_f["resid"], 1e-8)[1]
            return sol, n, [f"the refined solve (n_mesh = {2 * n}) failed, so there is no "
                            f"discretization error estimate: {why}"]
        dlam = abs(sol["lam"] - sol_f["lam"])
        if slope is None:
            slope = _slope(prob, sol["lam"])
        est = dlam * slope
        info.update({"lam_refined": sol_f["lam"], "discretization_error": dlam,
                     "x_max_error_estimate": est})
        if not est > target:             # met (or no slope to judge by: the re-check decides)
            return sol, n, []
        need = math.ceil(n * (est / target) ** (1.0 / q))
        if 4 * n > opts.max_mesh or need > opts.max_mesh:
            info["cause"] = Cause.DISCRETIZATION          # taken out of info by run
            info["n_mesh_needed"] = need
            return sol, n, [
                f"discretization error estimate {est:.2g} m at n_mesh = {n} (|lam(n) - "
                f"lam(2n)| = {dlam:.2g}) exceeds {_TARGET:g} tol = {target:g} m; the scheme's "
                f"order {q} extrapolates it to n_mesh = {need} (with {2 * need} for its "
                f"estimate), beyond max_mesh = {opts.max_mesh}: raise max_mesh or degree, "
                "or loosen tol"]
        tr, edges, sol, n = fine, fine_edges, sol_f, 2 * n


def _slope(prob: RootProblem, lam: float) -> float:
    """``|dx_max/dlam|`` at ``lam`` (solve's re-check reuses the stroke), or nan."""
    p = prob.p
    if not p.lam_min <= lam <= p.lam_max:
        return math.nan
    try:
        return abs(prob.ev(lam).dx_max_dlam)
    except (IntegrationError, ParameterError):
        return math.nan
