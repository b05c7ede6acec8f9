"""Every design method of the periodic cycle on one problem, side by side.

    c = le.compare_cycle(p, free="c_e")
    for r in c.results: print(r.method, r.lam, r.free_value, c.invariant_error(r))

Each method solves the same design problem (``lam`` and the key ``free`` of
the cycle turning at ``x_l`` and ``x_r``) from the same starts with the same
``tol``; each answer is re-checked by ``solve_cycle`` (a fresh simulation).
Two checks that share no code with the methods come with it:

- the **energy invariant** of each answer (docs/cycle.md), exact at
  periodicity, with ``E_e + E_cf`` from the result's own quadrature of ``v^2``
  and the heat's work written here from the model;
- where it exists, a **closed-form reference**: with no velocity-proportional
  load (``c_e = c_f = 0``) and the paper's stroke ``x_l = -x_s``,
  ``x_r = +x_s``, freeing ``f_f`` (or ``q_in``) the invariant gives the free
  value directly, ``2 f_f (x_R - x_L) = q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1))``,
  and the power stroke is the stroke problem from ``x0 = -x_s`` with that value,
  whose ``lam*`` is :func:`linear_engine.reference.lam_star` (NumPy only).
"""
from __future__ import annotations

import dataclasses
import math

from . import reference
from .cycle_solvers import CYCLE_METHODS, DEFAULT_CYCLE_TOL, solve_cycle
from .params import EngineParams, ParameterError

__all__ = ["CycleComparison", "compare_cycle", "closed_form_design", "invariant_error"]


def _heat_work(p: EngineParams, x_l: float, x_r: float) -> float:
    """``q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1))``, J: the heat's work over the power stroke."""
    return p.q_in * (1.0 - ((p.x_m + x_l) / (p.x_m + x_r)) ** (p.n - 1.0))


def invariant_error(p: EngineParams, r) -> float:
    """Relative error of the energy invariant at the answer ``r`` of a design solve.

    ``(E_e + E_cf + 2 f_f (x_R - x_L)) / (q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1))) - 1``
    with ``p`` at the answer's free value; nan where ``r`` has no cycle.
    """
    if r.free_value is None or not math.isfinite(r.free_value) or r.free_value < 0 \
            or not math.isfinite(r.energy_out):
        return math.nan
    q = p.replace(**{r.free: r.free_value})
    heat = _heat_work(q, r.x_l, r.x_r)
    losses = r.energy_out + r.e_viscous + 2.0 * q.f_f * (r.x_r - r.x_l)
    return losses / heat - 1.0


def closed_form_design(p: EngineParams, free: str, x_l: float, x_r: float
                       ) -> tuple[float, float] | None:
    """``(lam, free value)`` of the design in closed form, or None where none exists.

    It exists with ``c_e = c_f = 0``, ``x_l = -x_s``, ``x_r = +x_s`` and ``free``
    one of ``f_f`` (needs ``q_in > 0``) or ``q_in`` (needs ``f_f > 0``): the
    invariant gives the free value, the stroke's closed form ``lam*``.
    """
    if p.c_e != 0 or p.c_f != 0 or free not in ("f_f", "q_in") \
            or x_l != -p.x_s or x_r != p.x_s:
        return None
    ratio = 1.0 - ((p.x_m + x_l) / (p.x_m + x_r)) ** (p.n - 1.0)
    span = x_r - x_l
    value = p.q_in * ratio / (2.0 * span) if free == "f_f" else 2.0 * p.f_f * span / ratio
    if not value > 0:
        return None
    try:
        lam = reference.lam_star(p.replace(**{free: value}, x0=-p.x_s))
    except (ValueError, ParameterError):
        return None
    return lam, value


@dataclasses.dataclass(frozen=True)
class CycleComparison:
    """Results of several cycle design methods on one parameter set.

    Attributes
    ----------
    p : EngineParams
        The parameters as given (the free key's value found is in each result).
    results : tuple of CycleResult
        One per method, in the order run.
    free : str
        The free key (the second unknown).
    x_l, x_r : float
        Target turning points, m.
    lam0, start : float or None
        The starts given (None: each method's estimate, the same for all).
    tol : float
        Tolerance on the turning points, m.
    lam_ref, free_ref : float
        The closed-form design (:func:`closed_form_design`); nan where none exists.
    """

    p: EngineParams
    results: tuple
    free: str
    x_l: float
    x_r: float
    lam0: float | None
    start: float | None
    tol: float
    lam_ref: float
    free_ref: float

    @property
    def all_converged(self) -> bool:
        return all(r.converged for r in self.results)

    @property
    def has_reference(self) -> bool:
        return math.isfinite(self.lam_ref)

    def invariant_error(self, r) -> float:
        """The energy invariant's relative error at ``r`` (see :func:`invariant_error`)."""
        return invariant_error(self.p, r)

    def errors(self, r) -> tuple[float, float]:
        """``|lam / lam_ref - 1|`` and ``|value / free_ref - 1|`` of ``r`` (nan without a
        reference)."""
        if not self.has_reference or r.free_value is None:
            return math.nan, math.nan
        return abs(r.lam / self.lam_ref - 1.0), abs(r.free_value / self.free_ref - 1.0)

    @property
    def spread(self) -> tuple[float, float]:
        """Largest relative difference of ``lam`` and of the free value between the
        converged methods (nan with fewer than two)."""
        done = [r for r in self.results if r.converged]
        if len(done) < 2:
            return math.nan, math.nan
        lam = [r.lam for r in done]
        val = [r.free_value for r in done]
        return ((max(lam) - min(lam)) / abs(min(lam)), (max(val) - min(val)) / abs(min(val)))

    def to_dict(self) -> dict:
        from .results import jsonable
        rows = []
        for r in self.results:
            d = r.to_dict(trajectory=False)
            e_lam, e_val = self.errors(r)
            d.update(invariant_error=self.invariant_error(r), lam_error=e_lam,
                     free_error=e_val)
            rows.append(d)
        return jsonable({"problem": "cycle", "free": self.free, "x_l": self.x_l,
                         "x_r": self.x_r, "lam0": self.lam0, "start": self.start,
                         "tol": self.tol, "lam_ref": self.lam_ref, "free_ref": self.free_ref,
                         "reference": "closed form" if self.has_reference else None,
                         "spread_lam": self.spread[0], "spread_free": self.spread[1],
                         "all_converged": self.all_converged, "results": rows})


def compare_cycle(p: EngineParams, free: str = "c_e", methods: tuple = CYCLE_METHODS,
                  x_l: float | None = None, x_r: float | None = None,
                  lam0: float | None = None, start: float | None = None,
                  tol: float = DEFAULT_CYCLE_TOL, options=None,
                  method_options: dict | None = None) -> CycleComparison:
    """Run the cycle's design ``methods`` on the same problem from the same starts.

    Parameters
    ----------
    p : EngineParams
    free : str
        The second unknown (``c_e`` by default).
    methods : tuple of str
        Of ``CYCLE_METHODS`` (default all), each once.
    x_l, x_r : float, optional
        Target turning points, m (default ``-x_s``, ``+x_s``).
    lam0, start : float, optional
        Starts of ``lam`` and of the free key (default ``solve_cycle``'s estimate).
    tol : float
        Tolerance on the turning points, m.
    options : SimOptions, optional
        Integrator options of every method.
    method_options : dict, optional
        Method name to its keyword options (e.g. ``{"newton": {"max_iter": 20}}``).

    Returns
    -------
    CycleComparison

    Raises
    ------
    ParameterError
        Before any method runs: an unknown or repeated method, options of a
        method not run, or what ``solve_cycle`` rejects (free key, targets,
        starts, tol).
    """
    if isinstance(methods, str) or not methods:
        raise ParameterError("methods", methods, f"must be a non-empty tuple of "
                             f"{', '.join(CYCLE_METHODS)}")
    methods = tuple(methods)
    for m in methods:
        if m not in CYCLE_METHODS:
            raise ParameterError("methods", m, f"must be one of {', '.join(CYCLE_METHODS)}")
    if len(set(methods)) != len(methods):
        raise ParameterError("methods", methods, "lists a method twice")
    method_options = dict(method_options or {})
    for m, opts in method_options.items():
        if m not in methods:
            raise ParameterError("method_options", m, "names a method that is not run")
        for key, value in dict(opts).items():
            if key != "max_iter" or m == "scipy":      # as solve_cycle, before any method runs
                raise ParameterError(key, value, f"unknown option of method {m!r}")
    results = [solve_cycle(p, free=free, x_l=x_l, x_r=x_r, lam0=lam0, start=start,
                           method=m, tol=tol, options=options, **method_options.get(m, {}))
               for m in methods]
    x_l_used = -p.x_s if x_l is None else float(x_l)
    x_r_used = p.x_s if x_r is None else float(x_r)
    ref = closed_form_design(p, free, x_l_used, x_r_used)
    lam_ref, free_ref = ref if ref is not None else (math.nan, math.nan)
    return CycleComparison(p, tuple(results), free, float(x_l_used), float(x_r_used),
                           None if lam0 is None else float(lam0),
                           None if start is None else float(start), float(tol),
                           float(lam_ref), float(free_ref))
