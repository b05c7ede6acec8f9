"""Every method on one problem, side by side."""
from __future__ import annotations

import dataclasses
import math

from . import reference
from .params import EngineParams
from .results import SolveResult
from .solvers import DEFAULT_TOL, METHODS, solve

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
        return all(r.converged for r in self.results)

    def to_dict(self) -> dict:
        return {"lam_ref": None if math.isnan(self.lam_ref) else self.lam_ref,
                "lam0": self.lam0, "tol": self.tol, "paper_lam": PAPER_LAM,
                "all_converged": self.all_converged,
                "results": [r.to_dict() for r in self.results]}


def reference_lam(p: EngineParams) -> float:
    """Closed-form ``lam*``, or nan where it does not apply."""
    try:
        return reference.lam_star(p)
    except ValueError:
        return math.nan


def compare(p: EngineParams, lam0: float = 1.0, tol: float = DEFAULT_TOL,
            methods: tuple = METHODS, options: dict | None = None,
            sim_options=None) -> Comparison:
    """Run ``methods`` from the same ``lam0`` with the same ``tol``.

    ``analytic`` is skipped where the closed form does not apply (``c_e > 0``).
    ``options`` maps a method name to its keyword options; ``sim_options``
    (a ``SimOptions``) applies to every method's strokes.
    """
    options = options or {}
    results: list[SolveResult] = []
    for m in methods:
        if m == "analytic" and p.c_e > 0:
            continue
        results.append(solve(p, m, lam0=lam0, tol=tol, sim_options=sim_options,
                             **options.get(m, {})))
    return Comparison(tuple(results), reference_lam(p), float(lam0), float(tol))
