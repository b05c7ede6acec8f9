"""What a sweep solves at each point: the stroke (``lam*``) or the periodic cycle.

This module is the one place that knows the problem kinds. Each kind says

- its CSV columns after ``index`` and the swept keys (``result_columns``);
- which of a row's values warm-start a neighbour (``warm_keys``: ``lam`` for
  the stroke; ``lam`` and the free key's value for the cycle);
- how its arguments are checked before anything runs (``check``) and what of
  them defines the answers (``definition``, part of the sweep's fingerprint);
- how one point is solved (``solve``), filling the row's result columns.

The rest of the package (points, store, runner, table) asks the kind.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from ..params import EngineParams, ParameterError, check_int, check_positive
from ..results import Cause

__all__ = ["DEFAULT_START", "PROBLEMS", "STROKE_COLUMNS", "cycle_columns", "StrokeSweep", "CycleSweep",
           "problem_of", "problem_of_header"]

#: The start of a stroke point without a solved neighbour when no ``lam0`` is given
#: (clipped into the point's ``[lam_min, lam_max]``).
DEFAULT_START = 1.0

#: The problem kinds of ``sweep(problem=...)`` and ``--problem``.
PROBLEMS = ("stroke", "cycle")

#: The stroke's columns after ``index`` and the swept keys, in CSV order.
STROKE_COLUMNS = ("lam", "x_max", "residual", "converged", "iterations", "n_sim", "energy_out",
                  "power", "t_turn", "frequency", "lam0", "time_s", "cause", "message",
                  "sweep_id")

#: The cycle's columns, ``"{free}"`` standing for the free key (e.g. ``c_e``).
_CYCLE_TEMPLATE = ("lam", "{free}", "x_l", "x_r", "residual", "frequency", "power",
                   "efficiency", "energy_out", "t_power", "t_return", "v_peak", "mu", "stable",
                   "converged", "iterations", "n_sim", "lam0", "start", "time_s", "cause",
                   "message", "sweep_id")


def cycle_columns(free: str) -> tuple[str, ...]:
    """The cycle's columns after ``index`` and the swept keys, with free key ``free``."""
    return tuple(free if c == "{free}" else c for c in _CYCLE_TEMPLATE)


def _cause(result) -> Cause:
    return Cause(result.cause)


@dataclasses.dataclass(frozen=True)
class StrokeSweep:
    """The single stroke from rest: ``lam*`` with ``x_max(lam*) = x_s`` (``le.solve``)."""

    name = "stroke"
    free = None
    result_columns = STROKE_COLUMNS
    warm_keys = ("lam",)

    def definition(self) -> dict:
        """What of the problem defines the answers beyond method, tol and options (none)."""
        return {}

    def check(self, p: EngineParams, grid_keys, method: str, solve_options: dict):
        """``(start, tol, options, sim_options)`` or a ParameterError; pops what it takes."""
        from ..solvers import DEFAULT_TOL, check_inputs
        from ..stroke import SimOptions

        if "start" in solve_options:
            raise ParameterError("start", solve_options["start"], "applies to problem 'cycle' "
                                 "only (the stroke's start is lam0)")
        lam0 = solve_options.pop("lam0", None)
        tol = solve_options.pop("tol", DEFAULT_TOL)
        sim_options = solve_options.pop("sim_options", None)
        if sim_options is not None and not isinstance(sim_options, SimOptions):
            raise ParameterError("sim_options", sim_options, "must be a SimOptions or None")
        start = min(max(DEFAULT_START, p.lam_min), p.lam_max) if lam0 is None else lam0
        check_inputs(p, method, start, tol, solve_options)
        return (float(DEFAULT_START if lam0 is None else lam0),), float(tol), \
            dict(solve_options), sim_options

    def empty(self, start) -> dict:
        nan = math.nan
        return dict(lam=nan, x_max=nan, residual=nan, converged=False, iterations=0, n_sim=0,
                    energy_out=nan, power=nan, t_turn=nan, frequency=nan, lam0=start[0])

    def solve(self, job, q: EngineParams, start, res: dict) -> tuple[str, str]:
        """Solve point ``q`` from ``start`` into ``res``; ``(cause, message)``."""
        from ..solvers import solve

        lam_start = min(max(start[0], q.lam_min), q.lam_max)
        res["lam0"] = lam_start
        r = solve(q, job.method, lam0=lam_start, tol=job.tol, sim_options=job.sim_options,
                  **dict(job.options))
        return self.fill(res, r)

    def solve_many(self, job, qs: list, starts: list, guesses: list, res: list) -> list:
        """Points ``qs`` from ``starts`` by one ``solve_many``: per point a ``SolveResult``
        or the exception ``solve`` would raise (as an object)."""
        from ..batch import solve_many

        lam0s = [min(max(s[0], q.lam_min), q.lam_max) for q, s in zip(qs, starts)]
        for r, lam0 in zip(res, lam0s):
            r["lam0"] = lam0
        return solve_many(qs, lam0s, job.tol, sim_options=job.sim_options, t_guesses=guesses,
                          **dict(job.options))

    @staticmethod
    def time_guess(row: Mapping[str, Any]):
        """The stroke time of a converged row, a neighbour's guess (s)."""
        return row["t_turn"]

    def fill(self, res: dict, r) -> tuple[str, str]:
        """The result columns of ``res`` from ``SolveResult`` ``r``; ``(cause, message)``."""
        res.update(lam=r.lam, x_max=r.x_max, residual=r.residual, converged=bool(r.converged),
                   iterations=int(r.iterations), n_sim=int(r.n_sim), energy_out=r.energy_out,
                   power=r.power if math.isfinite(r.t_turn) else math.nan, t_turn=r.t_turn,
                   frequency=r.frequency)
        return _cause(r), r.message


@dataclasses.dataclass(frozen=True)
class CycleSweep:
    """The periodic cycle's design problem at each point (``le.solve_cycle``): ``lam`` and
    the key ``free`` whose cycle turns at ``x_l`` and ``x_r`` (default ``-x_s``, ``+x_s``
    of each point)."""

    free: str = "c_e"
    x_l: float | None = None
    x_r: float | None = None

    name = "cycle"

    @property
    def result_columns(self) -> tuple[str, ...]:
        return cycle_columns(self.free)

    @property
    def warm_keys(self) -> tuple[str, ...]:
        return ("lam", self.free)

    def definition(self) -> dict:
        return {"problem": self.name, "free": self.free, "x_l": repr(self.x_l),
                "x_r": repr(self.x_r)}

    def check(self, p: EngineParams, grid_keys, method: str, solve_options: dict):
        from ..cycle_solvers import CYCLE_METHODS, DEFAULT_CYCLE_TOL, check_free, check_x
        from ..stroke import SimOptions

        if method not in CYCLE_METHODS:
            raise ParameterError("method", method, f"must be one of {', '.join(CYCLE_METHODS)} "
                                 "(the cycle's design methods)")
        if self.free in grid_keys:
            raise ParameterError("free", self.free, "is swept by the grid: the free key is an "
                                 "unknown of each point; sweep other keys")
        check_free(p, self.free)
        for key in ("x_l", "x_r"):
            value = getattr(self, key)
            if value is not None:
                check_x(key, value, p)
        if self.x_l is not None and self.x_r is not None and not self.x_l < self.x_r:
            raise ParameterError("x_l", self.x_l, f"must be < x_r = {self.x_r!r}")
        lam0 = solve_options.pop("lam0", None)
        start = solve_options.pop("start", None)
        tol = solve_options.pop("tol", DEFAULT_CYCLE_TOL)
        sim_options = solve_options.pop("sim_options", None)
        if sim_options is not None and not isinstance(sim_options, SimOptions):
            raise ParameterError("sim_options", sim_options, "must be a SimOptions or None")
        check_positive("tol", tol)
        if lam0 is not None:
            check_positive("lam0", lam0)
        if start is not None:
            check_positive("start", start)
        for key, value in solve_options.items():
            if key != "max_iter" or method not in ("newton", "ipopt", "shooting"):
                raise ParameterError(key, value, f"unknown option of method {method!r}")
            check_int(key, value)
        none = math.nan                         # no start given: solve_cycle's own estimate
        return (none if lam0 is None else float(lam0), none if start is None else float(start)), \
            float(tol), dict(solve_options), sim_options

    def empty(self, start) -> dict:
        nan = math.nan
        return {"lam": nan, self.free: nan, "x_l": nan, "x_r": nan, "residual": nan,
                "frequency": nan, "power": nan, "efficiency": nan, "energy_out": nan,
                "t_power": nan, "t_return": nan, "v_peak": nan, "mu": nan, "stable": False,
                "converged": False, "iterations": 0, "n_sim": 0, "lam0": start[0],
                "start": start[1]}

    @staticmethod
    def _starts(q: EngineParams, start) -> tuple:
        """``(lam0, start)`` of ``solve_cycle`` from a point's warm values (None: its own)."""
        lam0, value0 = start
        lam0 = None if not math.isfinite(lam0) else min(max(lam0, q.lam_min), q.lam_max)
        return lam0, value0 if math.isfinite(value0) and value0 > 0 else None

    def solve(self, job, q: EngineParams, start, res: dict) -> tuple[str, str]:
        from ..cycle_solvers import solve_cycle

        lam0, value0 = self._starts(q, start)
        r = solve_cycle(q, free=self.free, x_l=self.x_l, x_r=self.x_r, lam0=lam0,
                        start=value0, method=job.method, tol=job.tol,
                        options=job.sim_options, **dict(job.options))
        return self.fill(res, r)

    def solve_many(self, job, qs: list, starts: list, guesses: list, res: list) -> list:
        """Points ``qs`` from ``starts`` by one ``solve_cycle_many`` (Newton): per point a
        ``CycleResult`` or the ParameterError ``solve_cycle`` would raise (as an object)."""
        from ..cycle_batch import solve_cycle_many

        lam0s, values = zip(*(self._starts(q, s) for q, s in zip(qs, starts)))
        return solve_cycle_many(qs, self.free, x_l=self.x_l, x_r=self.x_r, lam0s=lam0s,
                                starts=values, tol=job.tol, options=job.sim_options,
                                t_guesses=guesses, **dict(job.options))

    @staticmethod
    def time_guess(row: Mapping[str, Any]):
        """The stroke times of a converged row, a neighbour's guess (s)."""
        return (row["t_power"], row["t_return"])

    def fill(self, res: dict, r) -> tuple[str, str]:
        """The result columns of ``res`` from ``CycleResult`` ``r``; ``(cause, message)``."""
        res.update({"lam": r.lam, self.free: math.nan if r.free_value is None else r.free_value,
                    "x_l": r.x_l, "x_r": r.x_r,
                    "residual": max((abs(v) for v in r.residual), default=math.nan),
                    "frequency": r.frequency, "power": r.power, "efficiency": r.efficiency,
                    "energy_out": r.energy_out, "t_power": r.t_power, "t_return": r.t_return,
                    "v_peak": r.v_peak, "mu": r.mu, "stable": bool(r.stable),
                    "converged": bool(r.converged), "iterations": int(r.iterations),
                    "n_sim": int(r.n_sim), "lam0": r.lam0,
                    "start": math.nan if r.start is None else r.start})
        return _cause(r), r.message


def problem_of(problem: str = "stroke", free: str | None = None, x_l: float | None = None,
               x_r: float | None = None):
    """The problem kind of ``sweep(problem=..., free=..., x_l=..., x_r=...)``.

    Raises
    ------
    ParameterError
        ``problem`` not one of :data:`PROBLEMS`; ``free``, ``x_l`` or ``x_r``
        given with the stroke; ``free`` not a string.
    """
    if problem not in PROBLEMS:
        raise ParameterError("problem", problem, f"must be one of {', '.join(PROBLEMS)}")
    if problem == "stroke":
        for key, value in (("free", free), ("x_l", x_l), ("x_r", x_r)):
            if value is not None:
                raise ParameterError(key, value, "applies to problem 'cycle' only (the stroke "
                                     "has one unknown, lam)")
        return StrokeSweep()
    free = "c_e" if free is None else free
    if not isinstance(free, str):
        raise ParameterError("free", free, "must be one key (lam is the other unknown)")
    if free not in EngineParams.keys() or free == "lam":
        from ..cycle import FREE_KEYS
        raise ParameterError("free", free, f"must be a key of the cycle's model: one of "
                             f"{', '.join(FREE_KEYS)}")
    for key, value in (("x_l", x_l), ("x_r", x_r)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not math.isfinite(value)):
            raise ParameterError(key, value, "must be a finite number (m)")
    return CycleSweep(free, None if x_l is None else float(x_l),
                      None if x_r is None else float(x_r))


def problem_of_header(header) -> tuple[tuple[str, ...], Any] | None:
    """``(swept keys, problem kind)`` of a sweep CSV's header, or None.

    The cycle's ``x_l``/``x_r`` are not in the header: the kind returned has
    them None (they are in the rows).
    """
    from ..cycle import FREE_KEYS
    header = tuple(header)
    kinds = [StrokeSweep()] + [CycleSweep(k) for k in FREE_KEYS]
    for kind in kinds:
        result = kind.result_columns
        keys = header[1: len(header) - len(result)]
        if len(header) > len(result) + 1 and header == ("index", *keys, *result):
            return tuple(keys), kind
    return None


def warm_values(kind, row: Mapping[str, Any]) -> tuple:
    """The values of a converged row that start its neighbours."""
    return tuple(float(row[k]) for k in kind.warm_keys)
