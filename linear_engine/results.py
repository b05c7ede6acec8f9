"""The result every solver method returns."""
from __future__ import annotations

import dataclasses
import enum
import math

from .io import jsonable


class Cause(str, enum.Enum):
    """Why a solve ended, as data (the ``cause`` of every result: stroke, cycle,
    optimization; the CLI's JSON and sweeps' CSV carry its value). ``message`` says the
    same in words, with what to try. A ``str``: it equals, prints and formats as its value.
    """

    # as its value on every Python (3.12 formats a mixed-in enum by its name otherwise)
    __str__ = str.__str__
    __format__ = str.__format__

    #: ``|x_max(lam) - x_s| <= tol``, re-checked by simulating.
    CONVERGED = "converged"
    #: The root lies outside ``[lam_min, lam_max]`` (both bounds' strokes end on one side of x_s).
    ROOT_OUTSIDE_BOUNDS = "root_outside_bounds"
    #: The piston does not move right for any ``lam`` in the bounds (net force at ``x0 <= 0``).
    FLAT_BRANCH = "flat_branch"
    #: CVODES (or SciPy's integrator) failed on a stroke.
    INTEGRATOR_FAILURE = "integrator_failure"
    #: A stroke runs into the kickback head (within ``HEAD_GAP x_m``).
    INTO_HEAD = "stroke_into_head"
    #: The load overdamps the stroke: it creeps to its rest point and never turns.
    OVERDAMPED = "overdamped"
    #: The method's iteration limit was reached with the root inside the bounds.
    MAX_ITERATIONS = "max_iterations"
    #: ``tol`` is finer than the integrator resolves at the answer.
    TOL_NOT_RESOLVABLE = "tolerance_not_resolvable"
    #: The method does not apply to this problem (e.g. ``analytic`` with ``c_e > 0``).
    NOT_APPLICABLE = "not_applicable"
    #: The method stopped for a reason of its own (e.g. an IPOPT status, a collapsed bracket).
    SOLVER_FAILURE = "solver_failure"
    #: A discretization (collocation) whose error estimate stays above ``tol`` at its finest mesh.
    DISCRETIZATION = "discretization_error"
    #: The cycle: no periodic orbit with the unknowns inside their bounds.
    NO_PERIODIC_ORBIT = "no_periodic_orbit"
    #: The cycle: the piston sticks at a turning point (friction holds it; no stroke starts).
    STICKS = "sticks"
    #: The cycle: the free key would have to leave its bounds (e.g. a load c_e < 0).
    FREE_KEY_OUT_OF_BOUNDS = "free_key_out_of_bounds"
    #: The cycle: the operating point is unstable (|mu| >= 1): marching moves away from it.
    UNSTABLE = "unstable"
    #: The cycle: the iteration (Newton, march) moved away instead of settling.
    DIVERGED = "diverged"
    #: A study: the method converged, but the independent reference says the answer is wrong.
    WRONG_ANSWER = "wrong_answer"
    #: A sweep's point whose parameter set is invalid (a ParameterError: no solve ran).
    INVALID_PARAMETERS = "invalid_parameters"
    #: A sweep's point whose solve raised anything else (its message names the exception).
    EXCEPTION = "exception"


@dataclasses.dataclass(frozen=True)
class Iterate:
    """One iterate of a solver.

    Attributes
    ----------
    lam : float
        Bore scale, dimensionless.
    x_max : float
        Turning point at ``lam``, m (``nan`` where the method has none).
    step : float or None
        The change of ``lam`` that produced the next iterate, where the method has one.
    """

    lam: float
    x_max: float
    step: float | None = None


@dataclasses.dataclass(frozen=True)
class SolveResult:
    """What ``solve`` found and how.

    Attributes
    ----------
    method : str
    lam : float
        Final bore scale, dimensionless.
    x_max : float
        Turning point at ``lam``, re-checked with ``simulate``, m.
    residual : float
        ``x_max - x_s``, m.
    converged : bool
        ``|residual| <= tol``, from the re-check, never from a solver's own status.
    iterations : int
        The method's iterations.
    n_sim : int
        Trajectory integrations (sensitivity runs and the re-check included).
    time_s : float
        Wall time, s.
    message : str
        What happened; on failure, the cause and what to try.
    cause : Cause
        Why the solve ended, as data: ``Cause.CONVERGED`` exactly when
        ``converged``, else one of the other documented values (``to_dict``
        gives its string value).
    history : tuple of Iterate
        One entry per iterate, first to last.
    lam0, tol : float
        Start (dimensionless) and tolerance on ``|x_max - x_s|`` (m).
    t_turn : float
        Stroke time at ``lam``, s.
    energy_out : float
        Electrical energy per stroke, J.
    info : dict
        Method-specific details (solver status, discretization error, ...).
    """

    method: str
    lam: float
    x_max: float
    residual: float
    converged: bool
    iterations: int
    n_sim: int
    time_s: float
    message: str
    cause: Cause
    history: tuple
    lam0: float
    tol: float
    t_turn: float = math.nan
    energy_out: float = math.nan
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def power(self) -> float:
        """Mean electrical power over the stroke, W (nan without a stroke)."""
        return self.energy_out / self.t_turn if self.t_turn > 0 else math.nan

    @property
    def frequency(self) -> float:
        """Estimated cycle frequency ``1 / (2 t_turn)``, Hz (two strokes a cycle; nan without a stroke)."""
        return 0.5 / self.t_turn if self.t_turn > 0 else math.nan

    def to_dict(self) -> dict:
        """JSON-ready fields (history as a list of dicts; nan as None)."""
        d = dataclasses.asdict(self)
        d["cause"] = self.cause.value
        d["power"], d["frequency"] = self.power, self.frequency
        return jsonable(d)

