"""What every cycle method shares: the problem, counted cycle simulations, the outcome."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..cycle import CycleFailure, CycleIterate, CycleRun, simulate_cycle
from ..params import EngineParams
from ..results import Cause
from ..stroke import SimOptions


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

    def params(self, value: float | None) -> EngineParams:
        """``p`` with the free key set to ``value`` (validated)."""
        if self.free is None or value is None:
            return self.p
        return self.p.replace(**{self.free: float(value)})

    def run(self, lam: float, value: float | None = None, x_l: float | None = None,
            directions: tuple = ()) -> CycleRun:
        """One counted cycle with the sensitivities ``directions`` (see ``simulate_cycle``),
        warm-started from the last one's stroke times."""
        self.n_sim += 1
        r = simulate_cycle(self.params(value), lam, self.x_l if x_l is None else x_l,
                           free=self.free or "c_e", options=self.options, t_guess=self.t_guess,
                           directions=directions)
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
    try:
        return prob.run(*args, **kw), None
    except CycleFailure as exc:
        return None, exc


def max_abs(r) -> float:
    return float(np.max(np.abs(r)))
