"""What every cycle method shares: the problem, counted cycle simulations, the outcome."""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from ..cycle import CycleFailure, CycleIterate, CycleRun, cycle_steps, run_steps
from ..params import EngineParams, ParameterError
from ..results import Cause
from ..stroke import SimOptions

#: An operating point's ``x_L`` this close to the left head (in units of ``x_m``) is a
#: head strike: there the drift shrinks only because the stroke does (a pseudo-root every
#: method would converge to), and the cycles take ever more steps.
NEAR_HEAD = 1e-4
#: The causes of a failed cycle that mark the edge of the region where the cycle exists.
EDGE_CAUSES = frozenset((Cause.INTO_HEAD, Cause.STICKS, Cause.OVERDAMPED))
#: An operating point's search whose trial cycles failed this often at that edge is
#: creeping along it (each step halved until it no longer crosses, ever closer and ever
#: slower near a head): further trials fail at once, with the last edge failure.
MAX_EDGE_FAILURES = 4


@dataclasses.dataclass
class CycleProblem:
    """The design problem (``free`` set) or the operating point (``free`` None).

    Attributes
    ----------
    p : EngineParams
    free : str or None
        The design problem's second unknown.
    x_l, x_r : float
        Design: the targets, m. Operating point: ``x_l`` is the start, ``x_r`` nan.
    tol : float
        Tolerance on the residuals, m.
    options : SimOptions
    n_sim : int
        Cycles simulated so far.
    """

    p: EngineParams
    free: str | None
    x_l: float
    x_r: float
    tol: float
    options: SimOptions
    n_sim: int = 0
    t_guess: tuple | None = None
    lam: float = math.nan       # the operating point's lam (for methods that need it)
    edge: list = dataclasses.field(default_factory=list)   # the edge failures so far

    def at_edge(self) -> CycleFailure | None:
        """The failure every further trial of an operating point's search reports once
        ``MAX_EDGE_FAILURES`` of its cycles failed at the edge (EDGE_CAUSES), else None."""
        if self.free is not None or len(self.edge) < MAX_EDGE_FAILURES:
            return None
        last = self.edge[-1]
        return CycleFailure(last.cause, f"{len(self.edge)} trial cycles failed at the edge "
                            f"of the region where the cycle exists, the last: {last.reason}")

    def params(self, value: float | None) -> EngineParams:
        """``p`` with the free key set to ``value`` (validated)."""
        if self.free is None or value is None:
            return self.p
        return self.p.replace(**{self.free: float(value)})

    def run(self, lam: float, value: float | None = None, x_l: float | None = None,
            directions: tuple = ()) -> CycleRun:
        """One counted cycle with the sensitivities ``directions`` (see ``simulate_cycle``),
        warm-started from the last one's stroke times."""
        return run_steps(self.steps(lam, value, x_l, directions))

    def steps(self, lam: float, value: float | None = None, x_l: float | None = None,
              directions: tuple = ()):
        """:meth:`run` as a generator of integration requests (``cycle.cycle_steps``)."""
        self.n_sim += 1
        r = yield from cycle_steps(self.params(value), lam, self.x_l if x_l is None else x_l,
                                   free=self.free or "c_e", options=self.options,
                                   t_guess=self.t_guess, directions=directions)
        self.t_guess = (r.t_power, r.t_return)
        return r


@dataclasses.dataclass
class CycleOutcome:
    """What a method returns to the dispatcher (which re-checks it by simulating).

    ``lam``, ``value`` and ``x_l`` are the method's answer; ``failure`` its own
    reason for stopping (None when it believes it converged) with ``cause``.
    """

    lam: float
    value: float | None
    x_l: float
    iterations: int
    history: list
    failure: str | None = None
    cause: Cause | None = None
    info: dict = dataclasses.field(default_factory=dict)


def record(history: list, lam, value, run: CycleRun | None, x_l: float) -> None:
    history.append(CycleIterate(float(lam), None if value is None else float(value), float(x_l),
                                run.x_r if run else math.nan, run.x_l_next if run else math.nan))


def try_run(prob: CycleProblem, *args, **kw) -> tuple[CycleRun | None, CycleFailure | None]:
    """``prob.run``, with a failed cycle returned rather than raised."""
    return run_steps(try_steps(prob, *args, **kw))


def try_steps(prob: CycleProblem, *args, **kw):
    """:func:`try_run` as a generator of integration requests; an operating point's
    search at the edge (:meth:`CycleProblem.at_edge`) fails without integrating."""
    edge = prob.at_edge()
    if edge is not None:
        return None, edge
    try:
        return (yield from prob.steps(*args, **kw)), None
    except CycleFailure as exc:
        if exc.cause in EDGE_CAUSES:
            prob.edge.append(exc)
        return None, exc
    except ParameterError as exc:       # a trial value that breaks a key's rule
        return None, CycleFailure(Cause.FREE_KEY_OUT_OF_BOUNDS, f"a trial point is invalid: {exc}")


def start_cycle(prob: CycleProblem, lam0: float, start: float,
                history: list) -> tuple[CycleRun | None, CycleOutcome | None]:
    """The design's start cycle at ``(lam0, start)``, recorded in ``history``; on failure
    ``(None, the outcome that reports it)``."""
    run, err = try_run(prob, lam0, start)
    if err:
        return None, CycleOutcome(lam0, start, prob.x_l, 0, history,
                                  f"at the start: {err.reason}", err.cause)
    history.append(CycleIterate(lam0, start, prob.x_l, run.x_r, run.x_l_next))
    return run, None


def max_abs(r) -> float:
    return float(np.max(np.abs(r)))


class _CycleEval:
    """``(x_R, x_L')`` and their Jacobian in ``(lam, free key)`` from one counted cycle
    with sensitivities, memoized on the last point; a failed cycle gives nan (kept in
    ``errors``) so that a CasADi solver backs off instead of raising through C++."""

    def __init__(self, prob: CycleProblem):
        self.prob, self.key, self.run, self.errors = prob, None, None, []
        self.history: list = []

    def __call__(self, u) -> CycleRun | None:
        key = (float(u[0]), float(u[1]))
        if key != self.key:
            self.key = key
            self.run, err = try_run(self.prob, key[0], key[1], directions=("lam", "free"))
            record(self.history, key[0], key[1], self.run, self.prob.x_l)
            if err:
                self.errors.append(err)
        return self.run

    def value(self, u) -> np.ndarray:
        r = self(u)
        return np.array([r.x_r, r.x_l_next]) if r else np.full(2, math.nan)

    def jacobian(self, u) -> np.ndarray:
        r = self(u)
        return np.array([r.dx_r[:2], r.dx_l_next[:2]]) if r else np.full((2, 2), math.nan)


class Callback(ca.Callback):
    """A CasADi Function of dense column inputs backed by Python: ``f(u) -> ndarray``,
    with the Jacobian ``jac(u)`` (itself such a Function of ``(u, nominal output)``)."""

    def __init__(self, name: str, f, n_in: int, n_out: int, jac=None, extra_in: bool = False):
        ca.Callback.__init__(self)
        self.f, self.jac, self.n, self.m, self.extra = f, jac, n_in, n_out, extra_in
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 2 if self.extra else 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n if i == 0 else self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, self.n if self.extra else 1)

    def eval(self, arg):
        return [self.f(np.array(arg[0]).ravel())]

    def has_jacobian(self):
        return self.jac is not None

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = Callback(name, self.jac, self.n, self.m, extra_in=True)   # kept alive
        return self._jac


def cycle_function(prob: CycleProblem) -> ca.Function:
    """The design problem's cycle ``(lam, k) -> (x_R, x_L')`` (m) as a CasADi Function
    with its Jacobian from the forward sensitivities (one cycle for both), to embed in
    ``nlpsol`` or ``rootfinder``. No second derivatives: use a quasi-Newton Hessian.
    The evaluator is ``.ev`` (its ``history`` and ``errors``)."""
    ev = _CycleEval(prob)
    f = Callback("cycle", ev.value, 2, 2, jac=ev.jacobian)
    f.ev = ev
    return f
