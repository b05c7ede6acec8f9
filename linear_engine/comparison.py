"""Every method on one problem, side by side."""
from __future__ import annotations

import dataclasses
import math

from . import reference
from .params import EngineParams
from .results import Cause
from .solvers import DEFAULT_TOL, METHODS, default_start, solve

__all__ = ["Comparison", "compare", "PAPER_LAM"]

#: The bore scale the paper reports (its Figs. 2 a, b), dimensionless.
PAPER_LAM = 1.461


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Results of several methods on one parameter set.

    Attributes
    ----------
    results : tuple of SolveResult
    lam_ref : float
        Closed-form ``lam*`` (nan where it does not apply, e.g. ``c_e > 0``).
    lam0, tol : float
    """

    results: tuple
    lam_ref: float
    lam0: float
    tol: float

    @property
    def all_converged(self) -> bool:
        """Every method that applies converged (``Cause.NOT_APPLICABLE`` results aside)."""
        return all(r.converged or r.cause is Cause.NOT_APPLICABLE for r in self.results)

    def to_dict(self) -> dict:
        return {"lam_ref": None if math.isnan(self.lam_ref) else self.lam_ref,
                "lam0": self.lam0, "tol": self.tol, "paper_lam": PAPER_LAM,
                "all_converged": self.all_converged,
                "results": [r.to_dict() for r in self.results]}


def compare(p: EngineParams, lam0: float | None = None, tol: float = DEFAULT_TOL,
            methods: tuple = METHODS, options: dict | None = None,
            sim_options=None) -> Comparison:
    """Run ``methods`` from the same ``lam0`` with the same ``tol``.

    ``lam0 = None`` is ``solve``'s default start
    (:func:`~linear_engine.solvers.default_start`). A method that does not
    apply (``analytic`` with ``c_e > 0``) gives its result with
    ``Cause.NOT_APPLICABLE`` like any other. ``options`` maps a method name
    to its keyword options; ``sim_options`` (a ``SimOptions``) applies to
    every method's strokes.
    """
    options = options or {}
    start = default_start(p) if lam0 is None else lam0
    results = tuple(solve(p, m, lam0=start, tol=tol, sim_options=sim_options,
                          **options.get(m, {})) for m in methods)
    return Comparison(results, reference.lam_star_or_nan(p), float(start), float(tol))
