"""What every solver method sees and returns."""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from ..params import EngineParams, kick_head
from ..params import check_int, check_positive  # noqa: F401  (the methods import them from here)
from ..results import Iterate
from ..limits import HEAD_GAP, IntegrationError, free_stroke_reaches_head

if TYPE_CHECKING:       # CasADi only where it is used: the SciPy baseline imports this module
    from ..stroke import SimResult
    from ..xmax import XmaxEvaluator


@dataclasses.dataclass(frozen=True)
class Problem:
    """One root-finding problem ``x_max(lam) = x_s`` on ``[lam_min, lam_max]``.

    Attributes
    ----------
    p : EngineParams
    lam0 : float
        Start, dimensionless.
    tol : float
        Tolerance on ``|x_max - x_s|``, m.
    ev : XmaxEvaluator
        Counted, cached strokes: methods that evaluate ``x_max`` go through it.
    """

    p: EngineParams
    lam0: float
    tol: float
    ev: XmaxEvaluator

    def x_max(self, lam: float) -> tuple[float, SimResult | None]:
        """``(x_max, stroke)`` at ``lam``; ``(x_limit, None)`` for a stroke without
        a resolvable turning point whose supremum of ``x`` is known.

        simulate raises ``IntegrationError`` with ``x_limit`` when the piston
        comes within ``HEAD_GAP x_m`` of the kickback head (``x_limit = x_m``
        to that precision: beyond ``x_s`` unless ``x_s`` itself lies that
        close, so the root lies at a larger ``lam``) or when the load
        overdamps the stroke (it creeps to its rest point ``x_limit``). Either
        tells a bracketing method on which side the root lies. Any other
        failure is raised.
        """
        try:
            s = self.ev(lam)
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
    info : dict
        Method-specific details for ``SolveResult.info``.
    n_sim_extra : int
        Trajectory integrations done outside ``Problem.ev``.
    """

    lam: float
    iterations: int
    history: list = dataclasses.field(default_factory=list)
    failure: str | None = None
    info: dict = dataclasses.field(default_factory=dict)
    n_sim_extra: int = 0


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


def flat_branch_start(prob: Problem) -> float:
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


def _reaches_head(prob: Problem, lam: float) -> bool:
    """Whether the stroke at ``lam`` reaches the kickback head (see ``Problem.x_max``).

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


def _off_the_head(prob: Problem, lam: float) -> float:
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
