"""The solver study: every method over the problem collection, scored against
each case's reference ``lam*``.

:func:`run_study` solves each case with each method (``solve``'s defaults:
its tolerance schedule, the method's default options, ``lam0 = 1``) and
keeps one :class:`Record` per run; :class:`StudyResult` summarizes them per
method (solved, median strokes and time, failures by cause) and gives the
Dolan-More performance profiles and data profiles of
:func:`performance_profile` and :func:`data_profile`.

A run is *solved* when ``solve`` reports convergence (its own re-check by
simulating) **and** the reference confirms it: ``|x_max(lam) - x_s| <= 10 tol``
with ``x_max`` from the closed form (``c_e = 0``), else ``x_s +
dx_max/dlam (lam - lam*)`` at the SciPy reference. A run that converged but
fails that check is counted as the cause ``"wrong_answer"``.

Strokes: ``SolveResult.n_sim``, the integrations of the run including
``solve``'s re-check. ipopt counts the strokes its ``x_max`` callback
integrates; scipy counts its ``solve_ivp`` calls; collocation integrates
nothing while it iterates (its ``n_sim`` is the re-check only), so it is
left out of the stroke profiles and kept in the time ones.
"""
from __future__ import annotations

import dataclasses
import math
import statistics
import sys
from typing import Callable, Iterable, Sequence

import numpy as np

from . import reference
from .collection import Case
from .params import ParameterError, check_positive
from .results import Cause, jsonable
from .solvers import DEFAULT_TOL, METHODS, solve
from .stroke import simulate

__all__ = ["Record", "StudyResult", "run_study", "STUDY_METHODS", "performance_profile",
           "data_profile", "reference_residual"]

#: Every iterating method (``analytic`` is one closed-form evaluation, not a solver to profile).
STUDY_METHODS = tuple(m for m in METHODS if m != "analytic")
#: Methods whose ``n_sim`` is not a count of the strokes they iterated on.
NOT_STROKE_BASED = ("collocation",)
#: A converged run whose reference residual exceeds this many tol is a wrong answer.
WRONG_FACTOR = 10.0
WRONG_ANSWER = Cause.WRONG_ANSWER

def reference_residual(case: Case, lam: float, slope: float | None = None) -> float:
    """``x_max(lam) - x_s`` by the reference, m (nan outside the bounds).

    ``c_e = 0``: the closed form. Otherwise linearized at the stored
    ``lam*``: ``slope (lam - lam*)`` with ``slope = dx_max/dlam`` there.
    """
    p = case.params
    if not (math.isfinite(lam) and p.lam_min <= lam <= p.lam_max):
        return math.nan
    if p.c_e == 0:
        try:
            return reference.x_max(p, lam) - p.x_s
        except ValueError:          # a stroke into the head
            return p.x_m - p.x_s
    if slope is None:
        slope = simulate(p, case.lam_star).dx_max_dlam
    return slope * (lam - case.lam_star)


@dataclasses.dataclass(frozen=True)
class Record:
    """One method on one case.

    Attributes
    ----------
    case, method : str
    lam0, tol : float
        Start (dimensionless) and tolerance on ``|x_max - x_s|`` (m).
    converged : bool
        ``solve``'s verdict (re-checked by simulating).
    solved : bool
        ``converged`` and confirmed by the reference (see the module docstring).
    cause : Cause
        ``solve``'s, or ``Cause.WRONG_ANSWER`` where the reference contradicts it.
    lam, lam_error : float
        The answer and ``|lam - lam*|``, dimensionless.
    ref_residual : float
        ``x_max(lam) - x_s`` by the reference, m.
    n_sim, iterations : int
    time_s : float
        Wall time of the solve, s.
    lam_iterates : tuple of float
        The history's ``lam``.
    message : str
    """

    case: str
    method: str
    lam0: float
    tol: float
    converged: bool
    solved: bool
    cause: Cause
    lam: float
    lam_error: float
    ref_residual: float
    n_sim: int
    iterations: int
    time_s: float
    lam_iterates: tuple
    message: str

    def to_dict(self) -> dict:
        return jsonable(dataclasses.asdict(self))


def _median(values) -> float:
    values = [v for v in values if math.isfinite(v)]
    return statistics.median(values) if values else math.nan


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """Every record of a study, with per-method summaries and profiles.

    Attributes
    ----------
    records : tuple of Record
    methods : tuple of str
    cases : tuple of str
    tol : float
    """

    records: tuple
    methods: tuple
    cases: tuple
    tol: float

    def of(self, method: str) -> list:
        return [r for r in self.records if r.method == method]

    def summary(self) -> dict:
        """Per method: ``solved`` (count), ``n`` (cases), ``median_strokes`` and
        ``median_ms`` over its solved cases, ``failures`` ({cause: count})."""
        out = {}
        for m in self.methods:
            rs = self.of(m)
            ok = [r for r in rs if r.solved]
            failures: dict = {}
            for r in rs:
                if not r.solved:
                    failures[r.cause] = failures.get(r.cause, 0) + 1
            out[m] = {"n": len(rs), "solved": len(ok),
                      "median_strokes": _median([float(r.n_sim) for r in ok]),
                      "median_ms": _median([1e3 * r.time_s for r in ok]),
                      "failures": dict(sorted(failures.items())),
                      "stroke_based": m not in NOT_STROKE_BASED}
        return out

    def metric(self, key: str) -> dict:
        """``{method: array over cases}`` of ``"time_s"`` or ``"n_sim"``, inf where unsolved
        (``n_sim``: only the stroke-based methods)."""
        methods = [m for m in self.methods if key != "n_sim" or m not in NOT_STROKE_BASED]
        table = {(r.case, r.method): r for r in self.records}
        out = {}
        for m in methods:
            vals = []
            for c in self.cases:
                r = table.get((c, m))
                vals.append(float(getattr(r, key)) if r is not None and r.solved else math.inf)
            out[m] = np.array(vals)
        return out

    def table(self) -> str:
        """The summary as aligned text."""
        head = ("method", "solved", "median strokes", "median ms", "failures by cause")
        rows = [head]
        for m, s in self.summary().items():
            fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "-"
            strokes = (f"{s['median_strokes']:.0f}" if math.isfinite(s["median_strokes"]) else "-") \
                if s["stroke_based"] else "n/a"
            ms = f"{s['median_ms']:.1f}" if math.isfinite(s["median_ms"]) else "-"
            rows.append((m, f"{s['solved']}/{s['n']}", strokes, ms, fails))
        widths = [max(len(r[i]) for r in rows) for i in range(len(head) - 1)]
        return "\n".join("  ".join([c.ljust(w) if i == 0 else c.rjust(w)
                                    for i, (c, w) in enumerate(zip(row[:-1], widths))] + [row[-1]])
                         for row in rows)

    def to_dict(self) -> dict:
        return jsonable({"tol": self.tol, "methods": list(self.methods), "cases": list(self.cases),
                         "records": [r.to_dict() for r in self.records],
                         "summary": self.summary()})


def performance_profile(metric: dict, taus: Sequence[float] | None = None):
    """Dolan-More profile: ``(taus, {method: rho(tau)})``.

    ``rho_s(tau)`` is the fraction of problems on which method ``s`` is within
    a factor ``tau`` of the best method on that problem (``metric``: ``{method:
    array over problems}``, ``inf`` where unsolved). Problems no method
    solved are kept (they count against everyone).
    """
    names = list(metric)
    m = np.vstack([metric[k] for k in names])
    best = np.min(m, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isfinite(best) & (best > 0), m / np.where(best > 0, best, 1), np.inf)
        ratio = np.where(np.isfinite(m) & (best == 0), np.where(m == 0, 1.0, np.inf), ratio)
    if taus is None:
        finite = ratio[np.isfinite(ratio)]
        top = max(2.0, float(finite.max()) * 1.05) if finite.size else 2.0
        taus = np.geomspace(1.0, top, 200)
    taus = np.asarray(taus, dtype=float)
    n = m.shape[1]
    return taus, {k: np.array([(ratio[i] <= t).sum() / n for t in taus])
                  for i, k in enumerate(names)}


def data_profile(metric: dict, budgets: Sequence[float]):
    """``(budgets, {method: fraction of problems solved within each budget})``."""
    budgets = np.asarray(budgets, dtype=float)
    return budgets, {k: np.array([(v <= b).mean() for b in budgets]) for k, v in metric.items()}


def _bar(total: int, enabled: bool):
    from tqdm import tqdm
    on = bool(enabled) and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    return tqdm(total=total, unit="run", desc="study", file=sys.stderr, disable=not on,
                dynamic_ncols=True)


def run_study(cases: Iterable[Case], methods: Sequence[str] = STUDY_METHODS,
              tol: float = DEFAULT_TOL, lam0: float | None = None, *, progress: bool = False,
              on_record: Callable[[Record], None] | None = None,
              options: dict | None = None, sim_options: dict | None = None) -> StudyResult:
    """Every method in ``methods`` on every case, scored against the references.

    Parameters
    ----------
    cases : iterable of Case
        E.g. ``collection.cases()`` or ``collection.cases("load")``.
    methods : sequence of str
        Members of ``METHODS`` (``analytic`` runs only where ``c_e = 0``).
    tol : float
        Tolerance on ``|x_max - x_s|``, m (``solve``'s default unless given).
    lam0 : float, optional
        The start of every run, dimensionless, clipped into a case's bounds
        (default 1.0, as ``solve``'s default start).
    progress : bool
        A tqdm bar on stderr when it is a terminal.
    on_record : callable, optional
        Called with each Record as it is made.
    options : dict, optional
        ``{method: {option: value}}``.
    sim_options : dict, optional
        ``{method: SimOptions}`` for its strokes (default ``SimOptions()``, for
        newton-fd too: strokes without sensitivities are less accurate in
        ``x_max``, docs/numerics.md, "What the integrator's settings give").

    Raises
    ------
    ParameterError
        On an unknown method, a bad ``tol`` or ``lam0``, or no cases.
    """
    cases = tuple(cases)
    if not cases:
        raise ParameterError("cases", (), "must name at least one case")
    for m in methods:
        if m not in METHODS:
            raise ParameterError("method", m, f"must be one of {', '.join(METHODS)}")
    check_positive("tol", tol)
    if lam0 is not None:
        check_positive("lam0", lam0)
    options, sim_options = options or {}, sim_options or {}
    records = []
    slopes: dict = {}
    bar = _bar(len(cases) * len(methods), progress)
    try:
        for case in cases:
            p = case.params
            start = min(max(1.0 if lam0 is None else lam0, p.lam_min), p.lam_max)
            for m in methods:
                bar.update(1)
                if m == "analytic" and p.c_e > 0:
                    continue
                r = solve(p, m, lam0=start, tol=tol, sim_options=sim_options.get(m),
                          **options.get(m, {}))
                if p.c_e > 0 and case.name not in slopes:
                    slopes[case.name] = simulate(p, case.lam_star).dx_max_dlam
                res = reference_residual(case, r.lam, slopes.get(case.name))
                confirmed = math.isfinite(res) and abs(res) <= WRONG_FACTOR * tol
                cause = r.cause
                if r.converged and not confirmed:
                    cause = WRONG_ANSWER
                rec = Record(case.name, m, start, tol, r.converged, r.converged and confirmed,
                             cause, r.lam, abs(r.lam - case.lam_star), res, r.n_sim,
                             r.iterations, r.time_s, tuple(h.lam for h in r.history),
                             r.message)
                records.append(rec)
                if on_record is not None:
                    on_record(rec)
    finally:
        bar.close()
    return StudyResult(tuple(records), tuple(methods), tuple(c.name for c in cases), float(tol))
