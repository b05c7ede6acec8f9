"""What every solver method sees and returns."""
from __future__ import annotations

import dataclasses
import math

from ..params import EngineParams, ParameterError
from ..result import Iterate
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

    def residual(self, lam: float) -> float:
        """``x_max(lam) - x_s``, m."""
        return self.ev(lam).x_max - self.p.x_s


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


def record(history: list, lam: float, x_max: float) -> None:
    """Append an iterate, filling in the previous one's step."""
    if history:
        prev = history[-1]
        history[-1] = dataclasses.replace(prev, step=lam - prev.lam)
    history.append(Iterate(float(lam), float(x_max)))


def check_positive_int(name: str, value, low: int = 1) -> None:
    """Validate an integer option (``ParameterError`` naming it otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ParameterError(name, value, f"must be an integer >= {low}")


def check_positive(name: str, value) -> None:
    """Validate a finite positive number option."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise ParameterError(name, value, "must be a finite number > 0")
