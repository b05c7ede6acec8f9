"""What every solver method sees and returns."""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from ..params import EngineParams, ParameterError, kick_head
from ..params import check_int, check_positive  # noqa: F401  (the methods import them from here)
from ..results import Cause, Iterate
from ..limits import HEAD_GAP, IntegrationError, free_stroke_reaches_head

if TYPE_CHECKING:       # CasADi only where it is used: the SciPy baseline imports this module
    from ..stroke import SimResult
    from ..xmax import XmaxEvaluator


@dataclasses.dataclass(eq=False)
class RootProblem:
    """One root-finding problem ``x_max(lam) = x_s`` on ``[lam_min, lam_max]``.

    Attributes
    ----------
    p : EngineParams
    lam0 : float
        Start, dimensionless.
    tol : float
        Tolerance on ``|x_max - x_s|``, m.
    ev : XmaxEvaluator
        Counted, cached strokes at the integrator tolerances the user chose:
        methods that evaluate ``x_max`` go through it.
    levels : tuple of XmaxEvaluator
        The integrator levels of :class:`Schedule`, loosest first (``ev``
        among them, then ``ev``'s tolerances / 10, the confirmation level,
        and / 100, the level a failed confirmation escalates to). Built from
        ``ev`` when not given.
    escalated : bool
        Whether :meth:`escalate` made the finest level the decisive one.
    """

    p: EngineParams
    lam0: float
    tol: float
    ev: XmaxEvaluator
    levels: tuple = ()
    escalated: bool = False

    def __post_init__(self):
        if not self.levels:
            self.levels = _levels(self.p, self.ev)

    @property
    def n_sim(self) -> int:
        """Strokes integrated so far at every level."""
        return sum(ev.n_sim for ev in self.levels)

    @property
    def decisive(self) -> XmaxEvaluator:
        """The loosest level whose ``x_max`` may decide ``|x_max - x_s| <= tol``
        (its error far below tol: ``tol >= TRUSTED_BELOW rtol x_m``), else the
        confirmation level; the finest once :meth:`escalate` has run."""
        if self.escalated:
            return self.levels[-1]
        for ev in self.levels[:-1]:
            if self.tol >= TRUSTED_BELOW * ev.options.rtol * self.p.x_m:
                return ev
        return self.levels[-2]

    def escalate(self) -> bool:
        """Make the finest level decisive, if it is not already; whether it changed.

        For a decisive level whose own error estimate reached tol: that is the
        integrator's limit at that level, not the method's (``TRUSTED_BELOW``
        is conservative, but a long stroke from near the left head can reach
        it: docs/numerics.md, "Tolerance schedule").
        """
        if self.escalated or self.decisive is self.levels[-1]:
            return False
        self.escalated = True
        return True

    def stroke(self, lam: float, ev: XmaxEvaluator | None = None) -> SimResult:
        """``ev(lam)`` (default ``self.ev``); a level's first stroke starts its
        horizon search from another level's last turning time (a stroke
        without one starts from an estimate, at a higher cost)."""
        ev = ev or self.ev
        if ev.t_guess is None:
            ev.t_guess = next((e.t_guess for e in self.levels if e.t_guess is not None), None)
        return ev(lam)

    def x_max(self, lam: float, ev: XmaxEvaluator | None = None
              ) -> tuple[float, SimResult | None]:
        """``(x_max, stroke)`` at ``lam``; ``(x_limit, None)`` for a stroke without
        a resolvable turning point whose supremum of ``x`` is known.

        simulate raises ``IntegrationError`` with ``x_limit`` when the piston
        comes within ``HEAD_GAP x_m`` of the kickback head (``x_limit = x_m``
        to that precision: beyond ``x_s`` unless ``x_s`` itself lies that
        close, so the root lies at a larger ``lam``) or when the load
        overdamps the stroke (it creeps to its rest point ``x_limit``). Either
        tells a bracketing method on which side the root lies. Any other
        failure is raised. ``ev`` is the level to integrate at (default ``ev``).
        """
        try:
            s = self.stroke(lam, ev)
        except IntegrationError as exc:
            if exc.x_limit is not None and \
                    (not exc.reaches_head or self.p.x_s < kick_head(self.p) * (1.0 - HEAD_GAP)):
                return exc.x_limit, None
            raise
        return s.x_max, s


@dataclasses.dataclass
class Outcome:
    """A method's raw answer, before ``solve`` re-checks it.

    Attributes
    ----------
    lam : float
        Final bore scale (nan if the method produced none).
    iterations : int
    history : list of Iterate
    failure : str or None
        The method's own reason for stopping short (e.g. ``max_iter``
        reached), or None when it believes it succeeded.
    cause : Cause or None
        That reason as data (``Cause.SOLVER_FAILURE`` when a failure gives
        none); None when it believes it succeeded. ``solve`` may replace it
        by what its diagnosis finds (a root outside the bounds, ...).
    info : dict
        Method-specific details for ``SolveResult.info``.
    n_sim_extra : int
        Trajectory integrations done outside ``RootProblem.ev``.
    """

    lam: float
    iterations: int
    history: list = dataclasses.field(default_factory=list)
    failure: str | None = None
    info: dict = dataclasses.field(default_factory=dict)
    n_sim_extra: int = 0
    cause: Cause | None = None

    def __post_init__(self):
        if self.failure is not None and self.cause is None:
            self.cause = Cause.SOLVER_FAILURE


#: A level's ``x_max`` is trusted to decide ``|x_max - x_s| <= tol`` (or the
#: side of the root for a residual that large) when ``tol >= TRUSTED_BELOW
#: rtol x_m``: simulate's error in x_max is of order rtol x_m on the presets,
#: larger with the start near the left head
#: (docs/numerics.md, "Tolerance schedule").
TRUSTED_BELOW = 1e3
#: The loose level: the user's tolerances times this (rtol at most LOOSE_RTOL).
LOOSE_FACTOR, LOOSE_RTOL = 1e3, 1e-9
#: A stroke whose predicted residual is within this factor of tol may be the
#: last: it is run at the decisive level, so that no stroke is spent twice.
FOLD = 1e3
#: The decisive level's error is estimated only from a coarser stroke within
#: this many x_m in x_max: farther, the rule carrying x_max across (and the
#: coarse stroke's derivative error) could exceed the difference sought.
ESTIMATE_WITHIN = 1e-6


def _levels(p: EngineParams, ev: XmaxEvaluator) -> tuple:
    """``(loose, ev, fine, finest)`` evaluators (``loose`` left out where it would equal
    ``ev``): ``fine`` and ``finest`` at ``ev``'s tolerances / 10 and / 100."""
    from ..xmax import XmaxEvaluator
    o = ev.options

    def scaled(f):
        return XmaxEvaluator(p, dataclasses.replace(o, rtol=o.rtol * f, atol=o.atol * f))
    rt = max(o.rtol, min(LOOSE_FACTOR * o.rtol, LOOSE_RTOL))
    finer = (scaled(0.1), scaled(0.01))
    return (ev, *finer) if rt == o.rtol else (scaled(rt / o.rtol), ev, *finer)


class Schedule:
    """Integrator tolerances per stroke for an iterative method (docs/numerics.md,
    "Tolerance schedule").

    Each stroke runs at the loosest level of ``RootProblem.levels`` trusted for
    the residual predicted there (``TRUSTED_BELOW``); a stroke predicted
    within ``FOLD tol`` of the root runs at the decisive level
    (``RootProblem.decisive``), so that the stroke that converges is its own
    confirmation. Convergence is declared only on a decisive stroke, with
    ``|x_max - x_s| + err <= tol``, where ``err`` estimates that level's own
    error from the change against the last coarser stroke (:meth:`_estimate`).
    An iterate that misses is just not converged yet: the method goes on at
    the decisive level.
    """

    def __init__(self, prob: RootProblem):
        self.prob = prob
        self.err: float | None = None          # the decisive level's error estimate, m
        self._coarse: SimResult | None = None   # the last stroke below the decisive level
        self._coarse_ev: XmaxEvaluator | None = None
        self.n_again = 0                        # strokes repeated at the decisive level
        self._last: SimResult | None = None     # the last decisive stroke

    @property
    def decisive(self) -> XmaxEvaluator:
        """The level whose strokes may end the iteration (:attr:`RootProblem.decisive`)."""
        return self.prob.decisive

    def level(self, predicted: float) -> XmaxEvaluator:
        """The level for a stroke whose residual is predicted to be ``predicted`` m."""
        prob = self.prob
        if predicted <= FOLD * prob.tol:
            return self.decisive
        for ev in prob.levels:
            if ev is self.decisive or predicted >= TRUSTED_BELOW * ev.options.rtol * prob.p.x_m:
                return ev
        return self.decisive

    def x_max(self, lam: float, predicted: float = math.inf, sure: bool = False
              ) -> tuple[float, SimResult | None, XmaxEvaluator]:
        """``RootProblem.x_max`` at the level for ``predicted``, and that level.

        With ``sure``, a residual below the error of its level (see
        :meth:`trusted`: the prediction missed) is integrated again at the
        decisive level, so that the caller may act on its sign.
        """
        ev = self.level(predicted)
        x, s = self.prob.x_max(lam, ev)
        if sure and not self.trusted(x - self.prob.p.x_s, ev):
            self.n_again += 1
            return self.x_max(lam, 0.0)
        if s is not None and s.moves and math.isfinite(s.dx_max_dlam):
            if ev is self.decisive:
                self._estimate(s)
                self._last = s
            else:
                self._coarse, self._coarse_ev = s, ev
        return x, s, ev

    def _estimate(self, s: SimResult) -> None:
        """``err`` from the last coarser stroke ``c``: ``x_max`` there carried to
        ``s.lam`` by the trapezoid rule on both derivatives (error O(dlam^3))
        differs from ``s.x_max`` by the two levels' errors, the coarser one's
        ~rtol_c / rtol_s times larger; ``err = |diff| min(1, 10 rtol_s / rtol_c)``.
        Only from a stroke within ``ESTIMATE_WITHIN x_m`` in ``x_max``.
        """
        c = self._coarse
        if c is None or abs(s.x_max - c.x_max) > ESTIMATE_WITHIN * self.prob.p.x_m:
            return          # none, or too far for the rule's error (and the derivatives')
        carried = c.x_max + 0.5 * (c.dx_max_dlam + s.dx_max_dlam) * (s.lam - c.lam)
        ratio = self.decisive.options.rtol / self._coarse_ev.options.rtol
        self.err = abs(s.x_max - carried) * min(1.0, 10.0 * ratio)
        self._coarse = None

    def converged(self, r: float, ev: XmaxEvaluator) -> bool:
        """``|r| + err <= tol`` on a decisive stroke."""
        return ev is self.decisive and abs(r) + (self.err or 0.0) <= self.prob.tol

    def trusted(self, r: float, ev: XmaxEvaluator) -> bool:
        """Whether the sign of ``r`` from a stroke at ``ev`` is beyond that level's error."""
        return ev is self.decisive or abs(r) >= TRUSTED_BELOW * ev.options.rtol * self.prob.p.x_m

    def unresolvable(self) -> str | None:
        """Why tol cannot be resolved (a TOL_NOT_RESOLVABLE failure) once ``err >= tol``
        at the finest level. At a coarser one the finest becomes decisive
        (:meth:`RootProblem.escalate`), its error estimated from the last
        decisive stroke, and the method goes on: None."""
        if self.err is None or self.err < self.prob.tol:
            return None
        coarser = self.decisive
        if self.prob.escalate():
            self._coarse, self._coarse_ev, self.err = self._last, coarser, None
            return None
        o = self.decisive.options
        return (f"simulate's own error in x_max at rtol {o.rtol:g} is ~{self.err:.2g} m "
                f"(from the change against a coarser stroke), not below tol = "
                f"{self.prob.tol:g} m: loosen tol (or tighten sim_options)")

    def info(self) -> dict:
        """What the schedule did, for ``SolveResult.info``."""
        return {"decisive_rtol": self.decisive.options.rtol, "integrator_error_estimate":
                self.err, "strokes_per_level": [ev.n_sim for ev in self.prob.levels],
                "n_again": self.n_again}


def history_since(ev: XmaxEvaluator, start: int) -> list:
    """The strokes ``ev`` integrated since ``ev.log[start]``, as a solver history."""
    history: list = []
    for r in ev.log[start:]:
        record(history, r.lam, r.x_max)
    return history


def record(history: list, lam: float, x_max: float) -> None:
    """Append an iterate, filling in the previous one's step."""
    if history:
        prev = history[-1]
        history[-1] = dataclasses.replace(prev, step=lam - prev.lam)
    history.append(Iterate(float(lam), float(x_max)))


def flat_edge(p) -> tuple[float, float]:
    """Where the flat branch ends, and the slope of ``x_max`` there.

    The net force at rest at ``x0`` is ``G - lam^2 K``: the piston moves for
    ``lam < lam_f = sqrt(G / K)``. Just below ``lam_f`` it swings about the
    equilibrium near ``x0`` with stiffness ``k = -dF/dx``, so
    ``x_max - x0 ~ 2 F(x0) / k`` and ``dx_max/dlam -> -4 lam_f K / k``:
    a Newton step from the edge without integrating anything.
    Returns ``(lam_f, slope)``, or ``(inf, 0)`` if no lam moves the piston.
    """
    import casadi as ca
    from .. import model
    x = ca.SX.sym("x")
    g = model.force(p, p.x0, 0.0, 0.0)
    k_kick = g - model.force(p, p.x0, 0.0, 1.0)
    if g <= 0 or k_kick <= 0:
        return math.inf, 0.0
    lam_f = math.sqrt(g / k_kick)
    stiff = -float(ca.Function("dF", [x], [ca.jacobian(model.force(p, x, 0.0, lam_f), x)])(p.x0))
    return lam_f, (-4 * lam_f * k_kick / stiff if stiff > 0 else 0.0)


def flat_branch_start(prob: RootProblem) -> float:
    """``lam0``, or, if the piston does not move there, a start on the moving branch.

    On the flat branch (``F(x0) <= 0``, i.e. ``lam0 >= lam_f``) ``x_max = x0``
    and ``dx_max/dlam = 0``: a derivative-based method cannot leave it. Start
    instead from the Newton step off the edge ``lam_f`` (the slope there is
    known without integrating, see :func:`flat_edge`), kept inside
    ``[lam_min, lam_f)``. No stroke is integrated to decide this. A start
    whose stroke reaches the kickback head moves up toward ``lam_max``
    (:func:`_off_the_head`; strokes are integrated for that only when
    ``c_e > 0``).
    """
    p, lam0 = prob.p, prob.lam0
    lam_f, d_f = flat_edge(p)
    if lam0 < lam_f or not math.isfinite(lam_f):
        return _off_the_head(prob, lam0)
    lo = p.lam_min
    new = lam_f - (p.x0 - p.x_s) / d_f if d_f < 0 else math.nan
    if not lo < new < lam_f:
        new = 0.5 * (lo + lam_f) if lo < lam_f else lam0
    return _off_the_head(prob, new)


def _reaches_head(prob: RootProblem, lam: float) -> bool:
    """Whether the stroke at ``lam`` reaches the kickback head (see ``RootProblem.x_max``).

    Decided without integrating unless ``c_e > 0`` and the load-free stroke does.
    """
    from .. import model
    p = prob.p
    if not float(model.force(p, p.x0, 0.0, lam)) > 0 or not free_stroke_reaches_head(p, lam):
        return False
    if p.c_e + p.c_f == 0:
        return True
    try:
        prob.ev(lam)
    except IntegrationError as exc:
        return exc.reaches_head
    return False


def _off_the_head(prob: RootProblem, lam: float) -> float:
    """``lam``, or if its stroke reaches the head, the first midpoint toward ``lam_max`` that does not.

    A start there gives the derivative-based methods no usable value (the
    stroke raises) and IPOPT stops at once with ``Invalid_Number_Detected``.
    If even ``lam_max`` reaches the head, ``lam`` is returned: the method
    then fails and ``solve`` reports the cause.
    """
    hi = prob.p.lam_max
    for _ in range(60):
        if lam >= hi or not _reaches_head(prob, lam):
            return lam
        lam = 0.5 * (lam + hi)
    return lam


# -- a Newton iteration of its own, or CasADi's rootfinder (newton, shooting) ---------
@dataclasses.dataclass(frozen=True)
class RootfinderOptions:
    """The options of a Newton iteration of its own with CasADi's ``rootfinder`` as
    the alternative (shooting's and newton's; their ``Options`` document them)."""

    max_iter: int = 50
    backend: str = "own"
    plugin: str = "newton"

    def __post_init__(self):
        check_int("max_iter", self.max_iter)
        check_rootfinder(self.backend, self.plugin)


def check_rootfinder(backend: str, plugin: str) -> None:
    """Raise ParameterError unless ``backend`` is own/casadi and ``plugin`` newton/kinsol."""
    if backend not in ("own", "casadi"):
        raise ParameterError("backend", backend, "must be 'own' or 'casadi'")
    if plugin not in ("newton", "kinsol"):
        raise ParameterError("plugin", plugin, "must be 'newton' or 'kinsol'")


def rootfinder_options(plugin: str, abstol: float, max_iter: int) -> dict:
    """Options of a silent ``casadi.rootfinder`` that reports failure in its stats.

    kinsol gets its line search: without it kinsol left lam > 0 (docs/numerics.md,
    "CasADi facts").
    """
    opts = {"abstol": abstol, "max_iter": max_iter, "error_on_fail": False,
            "show_eval_warnings": False}
    if plugin == "kinsol":
        opts["strategy"] = "linesearch"
    return opts
