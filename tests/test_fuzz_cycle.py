"""Fuzz campaign of the periodic cycle, like the stroke's (``tests/test_fuzz_solvers.py``):
every design method (``le.CYCLE_METHODS``) and every operating-point method
(``le.OPERATING_METHODS``) at the default tol on random parameter sets drawn around
both presets, judged against the independent SciPy-events cycle of
``tests/cycle_reference.py`` (forces written out, ``solve_ivp`` DOP853 with events;
nothing shared with the library).

Distribution (plain NumPy generators: the designs from ``default_rng(SEED)``, the
operating points from ``default_rng(SEED + 1)``; every draw takes the same numbers
from its generator whichever branches it takes). Each set starts from paper-eq3 or
paper-bdc (probability 1/2 each) with:

- ``m_s`` the preset's times log-uniform in [1/4, 4]; ``q_in`` the preset's times
  log-uniform in [1/2, 2];
- ``x_mr`` unset (probability 1/2) or ``x_s + (x_m - x_s) u``, ``u`` log-uniform in
  [0.3, 3]; ``n_r`` unset (1/2) or uniform in [1.1, 1.6]; ``p_r_at`` the preset's
  ``-x_s`` (1/2) or ``x_s`` times uniform in [-0.9, 0.5];
- the dead centres ``x_L = -x_s``, ``x_R = x_s`` (probability 1/4), else
  ``x_L = -(x_s + t_l)``, ``x_R = x_s + t_r`` with ``t_l`` uniform in
  [-0.12 x_s, 0.5 (x_m - x_s)] and ``t_r`` in [-0.12 x_s, 0.5 (x_mr - x_s)]
  (asymmetric);
- ``f_f`` 0 (probability 0.4) or the Coulomb friction that alone would dissipate the
  heat's work, ``F_h = W_h / (2 (x_R - x_L))`` with
  ``W_h = q_in (1 - ((x_m + x_L)/(x_m + x_R))^(n-1))``, times uniform in [0.02, 0.9];
  ``c_f`` 0 (1/2) or the preset's design load ``c_e*`` times uniform in [0.02, 0.8]
  (together they may exceed the heat: no orbit, ``free_key_out_of_bounds``);
- ``[lam_min, lam_max]`` the presets' [0.25, 4] (probability 0.8), else the preset's
  design ``lam*`` times uniform in [0.5, 0.95] and [1.05, 2] (the drawn set's ``lam``
  may fall outside: ``no_periodic_orbit``).

``c_e*``, ``lam*``: the presets' periodic designs through ``-x_s, +x_s``
(:data:`PRESET_DESIGN`; checked against the reference here). A **design** frees
``c_e`` (0 in the set: the library's default start) and every method starts from
the library's defaults. An **operating point** fixes ``c_e = c_e*`` times
log-uniform in [1/3, 3], ``lam = lam*`` times uniform in [0.85, 1.15], and starts
from ``x_l0 = -x_m (1 - u)``, ``u`` uniform in [0.03, 1] (the left half of the
cylinder). A set the
library refuses (``ParameterError`` from ``EngineParams`` or from
``solve_cycle``'s checks) is redrawn.

Classification, per run (tol 1e-12 m, "10 tol" = 1e-11 m):

- **right**: converged, and the reference cycle at the reported answer turns within
  10 tol of both target dead centres (design; with ``lam`` in its bounds and
  ``c_e > 0``) or is periodic within 10 tol (operating point);
- **wrong**: converged otherwise (or the reference cycle there fails);
- **spurious**: not converged where an orbit exists. Design: the reference finds an
  orbit with ``lam`` in ``[lam_min, lam_max]`` and ``c_e > 0`` (known already when
  another method's answer is right; else :func:`cycle_reference.design`, nested
  bracketing of the two monotone conditions). Operating point: the reference
  (:func:`cycle_reference.operating_point`: its own march from ``x_l0``, then Newton
  on its return map) finds a *stable* fixed point, its ``mu`` by central differences,
  farther than ``NEAR_HEAD x_m`` from the left head (nearer, the library's rule makes
  it a head strike: ``within_near_head``, counted with the sets without an orbit);
  for ``march`` only one its own march reached (march cannot reach an unstable orbit,
  nor one across a failing transient);
- **no orbit**: not converged where the reference finds none, split by whether the
  method's cause names a reason (:data:`NAMED`: head, sticks, free key out of bounds,
  no periodic orbit, overdamped, unstable) or not; the reference's own reason
  (``lam_out_of_bounds``, ``free_key_out_of_bounds``, ``sticks``, ``overdamped``,
  ``head``; operating points: ``unstable`` orbit only, or how its march ended) is
  tabulated beside the method's cause;
- **exception**: the call raised.

A call that runs past :data:`TIME_LIMIT` (10 s; march 100 s) is stopped and counted
as a failure with the cause ``timeout`` (spurious where there is an orbit). The
reference gives up after 120 s a design, 60 s an operating point (``gave_up``:
counted with the sets without an orbit, and listed).

Targets: no wrong answer, no exception; spurious failures: none for newton, at most
0.5% (of the designs with an orbit) for ipopt, at most 1% for shooting, collocation
and scipy; at most 0.5% (of the operating points with a stable orbit) for each
operating-point method. Every failure's cause must be non-empty.

CI runs the first ``N_CI`` designs (every method; collocation and scipy on the first
``N_CI_SLOW`` of them) and the first ``N_CI_OP`` operating points (every method);
in a slice of that size every target is 0. ``LINEAR_ENGINE_CYCLE_FUZZ=N`` runs N
designs and N/2 operating points instead and writes the table (markdown) to
``LINEAR_ENGINE_CYCLE_FUZZ_OUT`` (default ``cycle_fuzz_table.txt`` in the current
folder), its numbers as ``.json`` and one JSON line per failure as ``.jsonl`` beside
it, and one JSON line per set (its seconds per method) as ``.progress``;
``LINEAR_ENGINE_CYCLE_FUZZ_SHARD=i/k`` runs every k-th of those sets from the i-th
(k processes), ``LINEAR_ENGINE_CYCLE_FUZZ_PART=design`` or ``operating_point`` one
of the two parts only; the JSON counts add up
(``python tests/test_fuzz_cycle.py a.json b.json`` prints their table)::

    LINEAR_ENGINE_CYCLE_FUZZ=1000 python -m pytest tests/test_fuzz_cycle.py -k campaign -s
"""
from __future__ import annotations

import collections
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import linear_engine as le
from linear_engine import ParameterError
from linear_engine.cycle_solvers import design_problem
from linear_engine.cycle_solvers.base import NEAR_HEAD

import cycle_reference as ref
from presets import BDC, EQ3

SEED = 20260607
N_CI, N_CI_SLOW, N_CI_OP = 40, 20, 20
TOL = 1e-12                 # solve_cycle's and operating_point's default
WRONG = 10 * TOL
#: A call running longer than this (s; march: ten times this) is stopped and counted
#: as a failure with the cause ``timeout`` (``LINEAR_ENGINE_CYCLE_FUZZ_TIMEOUT``; 0: no
#: limit). Typical calls take 0.02-2 s; a march of 5000 cycles (its limit) about 50 s.
TIME_LIMIT = float(os.environ.get("LINEAR_ENGINE_CYCLE_FUZZ_TIMEOUT", "10"))
#: The CI slice's limit: only a hang, never a slow machine, may fail the slice (a
#: collocation design that takes about 1 s alone passed 10 s beside another test run).
CI_TIME_LIMIT = 120.0
DESIGN_METHODS = tuple(le.CYCLE_METHODS)
OP_METHODS = tuple(le.OPERATING_METHODS)
SLOW = ("collocation", "scipy")
#: Allowed share of spurious failures (designs: of those with an orbit in bounds;
#: operating points: of those with a stable orbit).
DESIGN_TARGET = {"newton": 0.0, "ipopt": 0.005, "shooting": 0.01, "collocation": 0.01,
                 "scipy": 0.01}
OP_TARGET = {m: 0.005 for m in OP_METHODS}
#: Causes that name why there is no answer.
NAMED = ("stroke_into_head", "sticks", "free_key_out_of_bounds", "no_periodic_orbit",
         "overdamped", "unstable")
PRESETS = {"paper-eq3": EQ3, "paper-bdc": BDC}
#: The presets' periodic designs through -x_s, +x_s (c_e free): (lam*, c_e*).
PRESET_DESIGN = {"paper-eq3": (0.98025937625, 25.55493912),
                 "paper-bdc": (1.41515328732, 19.07434421)}


# -- the distribution --------------------------------------------------------------------
def _lu(rng, lo, hi):
    return 10.0 ** rng.uniform(math.log10(lo), math.log10(hi))


def _heat_work(p, x_l, x_r):
    return p.q_in * (1 - ((p.x_m + x_l) / (p.x_m + x_r)) ** (p.n - 1))


def _common(rng):
    """The keys both kinds of draw share: (preset name, set without c_e, x_L, x_R)."""
    name = ("paper-eq3", "paper-bdc")[int(rng.integers(2))]
    u = rng.random(10)
    m_s, q_in, x_mr_u = _lu(rng, 0.25, 4.0), _lu(rng, 0.5, 2.0), _lu(rng, 0.3, 3.0)
    n_r, p_r_at_u = rng.uniform(1.1, 1.6), rng.uniform(-0.9, 0.5)
    t_l, t_r = rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)
    ff, cf = rng.uniform(0.02, 0.9), rng.uniform(0.02, 0.8)
    b_lo, b_hi = rng.uniform(0.5, 0.95), rng.uniform(1.05, 2.0)
    base = PRESETS[name]
    x_s, x_m = base.x_s, base.x_m
    lam_star, c_star = PRESET_DESIGN[name]
    keys = dict(m_s=base.m_s * m_s, q_in=base.q_in * q_in)
    x_mr = x_m if u[0] < 0.5 else x_s + (x_m - x_s) * x_mr_u
    if u[0] >= 0.5:
        keys["x_mr"] = x_mr
    if u[1] >= 0.5:
        keys["n_r"] = n_r
    if u[2] >= 0.5:
        keys["p_r_at"] = x_s * p_r_at_u
    if u[3] < 0.25:
        x_l, x_r = -x_s, x_s
    else:
        x_l = -(x_s + (-0.12 * x_s + t_l * (0.12 * x_s + 0.5 * (x_m - x_s))))
        x_r = x_s + (-0.12 * x_s + t_r * (0.12 * x_s + 0.5 * (x_mr - x_s)))
    p = base.replace(**keys)
    if u[4] >= 0.4:
        p = p.replace(f_f=ff * _heat_work(p, x_l, x_r) / (2 * (x_r - x_l)))
    if u[5] >= 0.5:
        p = p.replace(c_f=cf * c_star)
    if u[6] >= 0.8:
        p = p.replace(lam_min=lam_star * b_lo, lam_max=lam_star * b_hi)
    return name, p, x_l, x_r


def draw_design(rng):
    """``(preset, p, x_l, x_r)`` of one design (c_e free), or None if refused."""
    try:
        name, p, x_l, x_r = _common(rng)
        design_problem(p, "c_e", x_l, x_r, None, None, "newton", TOL, None, {})
    except ParameterError:
        return None
    return name, p, x_l, x_r


def draw_operating_point(rng):
    """``(preset, p, lam, x_l0)`` of one operating point, or None if refused."""
    load, lam_f, u0 = _lu(rng, 1 / 3, 3.0), rng.uniform(0.85, 1.15), rng.uniform(0.03, 1.0)
    try:
        name, p, _, _ = _common(rng)
        lam_star, c_star = PRESET_DESIGN[name]
        p = p.replace(c_e=c_star * load)
    except ParameterError:
        return None
    return name, p, lam_star * lam_f, -p.x_m * (1 - u0)


def _first(n, seed, fn):
    rng, out = np.random.default_rng(seed), []
    while len(out) < n:
        d = fn(rng)
        if d is not None:
            out.append(d)
    return out


def designs(n: int) -> list:
    """The first ``n`` valid designs of the seeded generator (the same for every n)."""
    return _first(n, SEED, draw_design)


def operating_points(n: int) -> list:
    """The first ``n`` valid operating points (their own generator, SEED + 1)."""
    return _first(n, SEED + 1, draw_operating_point)


# -- one campaign ---------------------------------------------------------------------------
def _design_check(p, r, x_l, x_r):
    """``None`` if the design ``r`` (converged) is right by the reference, else why not."""
    if r.free != "c_e" or not (r.free_value is not None and r.free_value > 0):
        return f"free key {r.free}={r.free_value}"
    if not p.lam_min <= r.lam <= p.lam_max:
        return f"lam {r.lam} outside [{p.lam_min}, {p.lam_max}]"
    try:
        a, b = ref.cycle(p, r.lam, x_l, c_e=r.free_value)
    except ref.RefFailure as e:
        return f"reference: {e}"
    err = max(abs(a - x_r), abs(b - x_l))
    return None if err <= WRONG else f"reference residual {err:.3g} m"


def _op_check(p, r, lam):
    try:
        _, b = ref.cycle(p, lam, r.x_l)
    except ref.RefFailure as e:
        return f"reference: {e}"
    err = abs(b - r.x_l)
    return None if err <= WRONG else f"reference drift {err:.3g} m"


class _TimeLimit(Exception):
    pass


def _call(fn, limit: float | None = None):
    """``(result, exception, seconds)``; the exception ``"timeout"`` when the call ran
    past ``limit`` s (SIGALRM, then every 10 ms until the call returns: an exception
    raised inside CVODES's or IPOPT's callbacks only fails that evaluation, so every
    evaluation must fail for the method to stop)."""
    limit = TIME_LIMIT if limit is None else limit
    use = limit > 0 and hasattr(signal, "setitimer") \
        and threading.current_thread() is threading.main_thread()
    fired, active = [], [True]

    def alarm(signum, frame):
        if active[0]:
            fired.append(time.perf_counter())
            raise _TimeLimit(f"time limit {limit} s")
    if use:
        old = signal.signal(signal.SIGALRM, alarm)
        signal.setitimer(signal.ITIMER_REAL, limit, 0.01)
    t = time.perf_counter()
    try:
        out = fn(), None
    except Exception as exc:            # noqa: BLE001 (the campaign counts them)
        out = None, exc
    while use:                          # an alarm may still land here: retried
        try:
            active[0] = False
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
            break
        except _TimeLimit:
            continue
    if fired:
        out = None, "timeout"
    return (*out, time.perf_counter() - t)


class Tally:
    """Counts per method and column, reference kinds, causes, failures, seconds."""

    def __init__(self, methods):
        self.counts = {m: collections.Counter() for m in methods}
        self.causes = {m: collections.Counter() for m in methods}      # of spurious
        self.no_orbit = {m: collections.Counter() for m in methods}    # "ref kind -> cause"
        self.ref_kinds = collections.Counter()
        self.seconds = collections.Counter()
        self.failures: list = []
        self.n = 0
        self.n_orbit = 0
        self.mu: list = []            # the reference mu of every stable orbit found

    def to_json(self):
        return {"n": self.n, "n_orbit": self.n_orbit, "counts": self.counts,
                "causes": self.causes, "no_orbit": self.no_orbit,
                "ref_kinds": self.ref_kinds, "seconds": self.seconds, "mu": self.mu}

    def add_json(self, d: dict) -> None:
        """Add the numbers of another run (``to_json``: a shard's, a part's)."""
        self.n += d["n"]
        self.n_orbit += d["n_orbit"]
        self.mu += d.get("mu", [])
        for field in ("counts", "causes", "no_orbit"):
            for m, c in d[field].items():
                getattr(self, field).setdefault(m, collections.Counter()).update(c)
        self.ref_kinds.update(d["ref_kinds"])
        self.seconds.update(d["seconds"])


def run_design(i, name, p, x_l, x_r, methods, tally: Tally):
    tally.n += 1
    results = {}
    for m in methods:
        r, exc, dt = _call(lambda: le.solve_cycle(p, free="c_e", x_l=x_l, x_r=x_r,
                                                  method=m, tol=TOL))
        tally.seconds[m] += dt
        results[m] = (r, exc)
    row = {"problem": "design", "set": i, "preset": name, "params": p.to_dict(),
           "x_l": x_l, "x_r": x_r}
    verdict = {}
    for m, (r, exc) in results.items():
        if exc == "timeout":
            verdict[m] = ("failed", "timeout")
        elif exc is not None:
            verdict[m] = ("exception", repr(exc))
        elif r.converged:
            why = _design_check(p, r, x_l, x_r)
            verdict[m] = ("right", None) if why is None else ("wrong", why)
        else:
            verdict[m] = ("failed", None)
    known = any(v[0] == "right" for v in verdict.values())
    d = None
    if any(v[0] == "failed" for v in verdict.values()):
        t = time.perf_counter()
        d = ref.DesignRef("orbit") if known else ref.design(p, x_l, x_r)
        tally.seconds["reference"] += time.perf_counter() - t
    kind = "orbit" if known else (d.kind if d is not None else "unknown")
    tally.ref_kinds[kind] += 1
    tally.n_orbit += kind == "orbit"
    for m, (col, why) in verdict.items():
        r = results[m][0]
        rec = {**row, "method": m, "ref": kind}
        if d is not None and not known:
            rec.update(ref_lam=d.lam, ref_c_e=d.c_e)
        if col == "failed":
            if why == "timeout":
                cause = "timeout"
                rec.update(cause=cause, message="stopped at the time limit")
            else:
                cause = r.cause or ""
                rec.update(cause=cause, message=r.message, lam=r.lam, free_value=r.free_value)
            if kind == "orbit":
                col = "spurious"
                tally.causes[m][cause] += 1
            else:
                col = "no_orbit_named" if cause in NAMED else "no_orbit_other"
                tally.no_orbit[m][f"{kind} -> {cause}"] += 1
        elif col in ("wrong", "exception"):
            rec.update(why=why)
            if r is not None:
                rec.update(cause=r.cause, lam=r.lam, free_value=r.free_value)
        tally.counts[m][col] += 1
        if col != "right":
            tally.failures.append({**rec, "column": col})


def run_operating_point(i, name, p, lam, x_l0, methods, tally: Tally):
    tally.n += 1
    results = {}
    for m in methods:
        kw = {"progress": False} if m == "march" else {}
        r, exc, dt = _call(lambda: le.operating_point(p, lam, x_l0=x_l0, method=m,
                                                      tol=TOL, **kw),
                           TIME_LIMIT * (10 if m == "march" else 1))
        tally.seconds[m] += dt
        results[m] = (r, exc)
    row = {"problem": "operating_point", "set": i, "preset": name, "params": p.to_dict(),
           "lam": lam, "x_l0": x_l0}
    verdict = {}
    for m, (r, exc) in results.items():
        if exc == "timeout":
            verdict[m] = ("failed", "timeout")
        elif exc is not None:
            verdict[m] = ("exception", repr(exc))
        elif r.converged:
            why = _op_check(p, r, lam)
            verdict[m] = ("right", None) if why is None else ("wrong", why)
        else:
            verdict[m] = ("failed", None)
    o = None
    if any(v[0] == "failed" for v in verdict.values()):
        t = time.perf_counter()
        o = ref.operating_point(p, lam, x_l0)
        if o.kind == "stable" and o.x_l + p.x_m < NEAR_HEAD * p.x_m:
            # the library's rule: an operating point this close to the head is a strike
            o = dataclasses.replace(o, kind="within_near_head")
        tally.seconds["reference"] += time.perf_counter() - t
        tally.ref_kinds[o.kind] += 1
        if o.kind == "stable":
            tally.n_orbit += 1
            tally.mu.append(o.mu)
    elif any(v[0] == "right" for v in verdict.values()):
        # no failure: the reference's mu at the first right answer
        t = time.perf_counter()
        x = next(results[m][0].x_l for m, v in verdict.items() if v[0] == "right")
        try:
            mu = ref.mu_at(p, lam, x)
            kind = "stable" if abs(mu) < 1 else "unstable"
        except ref.RefFailure:
            mu, kind = math.nan, "unknown"
        tally.seconds["reference"] += time.perf_counter() - t
        tally.ref_kinds[kind] += 1
        tally.n_orbit += kind == "stable"
        if kind == "stable":
            tally.mu.append(mu)
    for m, (col, why) in verdict.items():
        r = results[m][0]
        rec = {**row, "method": m}
        if o is not None:
            rec.update(ref=o.kind, ref_x_l=o.x_l, ref_mu=o.mu, ref_marched=o.marched)
        if col == "failed":
            if why == "timeout":
                cause = "timeout"
                rec.update(cause=cause, message="stopped at the time limit")
            else:
                cause = r.cause or ""
                rec.update(cause=cause, message=r.message, x_l=r.x_l)
            stable = o.kind == "stable" and (m != "march" or o.marched)
            if stable:
                col = "spurious"
                tally.causes[m][cause] += 1
            elif o.kind == "unstable":
                col = "unstable_only"
                tally.no_orbit[m][f"unstable -> {cause}"] += 1
            elif o.kind == "stable":          # march: a stable orbit its march cannot reach
                col = "no_orbit_named" if cause in NAMED else "no_orbit_other"
                tally.no_orbit[m][f"stable, not marched -> {cause}"] += 1
            else:
                col = "no_orbit_named" if cause in NAMED else "no_orbit_other"
                tally.no_orbit[m][f"{o.kind} -> {cause}"] += 1
        elif col in ("wrong", "exception"):
            rec.update(why=why)
            if r is not None:
                rec.update(cause=r.cause, x_l=r.x_l, mu=r.mu)
        tally.counts[m][col] += 1
        if col != "right":
            tally.failures.append({**rec, "column": col})


def _progress(log, label, i, tally: Tally, before: dict, t_set: float):
    """One line per set: its index, seconds per method (and the reference's), and the
    columns of its runs (a long campaign's progress; ``<out>.progress``)."""
    if log is None:
        return
    secs = {m: round(v - before.get(m, 0.0), 2) for m, v in tally.seconds.items()
            if v - before.get(m, 0.0) > 0}
    cols = {f["method"]: f["column"] for f in tally.failures
            if f["problem"] == label and f["set"] == i}
    log.write(json.dumps({"problem": label, "set": i, "s": round(time.perf_counter() - t_set, 2),
                          "seconds": secs, "failures": cols}) + "\n")
    log.flush()


def campaign(design_sets, op_sets, design_methods=DESIGN_METHODS, op_methods=OP_METHODS,
             slow_designs=None, out: Path | None = None):
    """Run the sets; ``slow_designs``: how many of the design sets the slow methods
    (collocation, scipy) run on (all by default). With ``out`` the tables so far are
    written there every 25 sets, and one line per set to ``<out>.progress``."""
    dt, ot = Tally(design_methods), Tally(op_methods)
    t0 = time.perf_counter()
    log = open(out.with_suffix(".progress"), "w") if out is not None else None
    for k, (i, name, p, x_l, x_r) in enumerate(design_sets):
        ms = tuple(m for m in design_methods
                   if m not in SLOW or slow_designs is None or k < slow_designs)
        before, t_set = dict(dt.seconds), time.perf_counter()
        run_design(i, name, p, x_l, x_r, ms, dt)
        _progress(log, "design", i, dt, before, t_set)
        if out is not None and (k + 1) % 25 == 0:
            _write(out, dt, ot, time.perf_counter() - t0,
                   f"(partial: {k + 1} of {len(design_sets)} designs)\n\n")
    for k, (i, name, p, lam, x_l0) in enumerate(op_sets):
        before, t_set = dict(ot.seconds), time.perf_counter()
        run_operating_point(i, name, p, lam, x_l0, op_methods, ot)
        _progress(log, "operating_point", i, ot, before, t_set)
        if out is not None and (k + 1) % 25 == 0:
            _write(out, dt, ot, time.perf_counter() - t0,
                   f"(partial: all {len(design_sets)} designs, {k + 1} of {len(op_sets)} "
                   "operating points)\n\n")
    if log is not None:
        log.close()
    return dt, ot


# -- the table ----------------------------------------------------------------------------
def _pct(k, n):
    return f"{k} ({100 * k / n:.2g}%)" if k and n else f"{k}"


def table(dt: Tally, ot: Tally, seconds: float | None = None) -> str:
    """The markdown tables (a part that did not run, ``n = 0``, is left out)."""
    lines = []
    if dt.n:
        lines += ["| design method | converged, right | converged, wrong "
                  "| failed, orbit in bounds (spurious) | failed, no orbit: cause names it "
                  "| failed, no orbit: other cause | exception | s per set |",
                  "|" + "---|" * 8]
        for m, c in dt.counts.items():
            n_m = sum(c.values())
            lines.append(f"| {m} | {c['right']} | {c['wrong']} "
                         f"| {_pct(c['spurious'], dt.n_orbit)} | {c['no_orbit_named']} "
                         f"| {c['no_orbit_other']} | {c['exception']} "
                         f"| {dt.seconds[m] / max(n_m, 1):.2f} |")
        lines += ["", f"{dt.n} designs (c_e free), {dt.n_orbit} with an orbit in bounds; "
                  "the others by the reference: "
                  + ", ".join(f"{k} {v}" for k, v in dt.ref_kinds.most_common()
                              if k != "orbit") + ".", ""]
    if ot.n:
        lines += ["| operating-point method | converged, right | converged, wrong "
                  "| failed, stable orbit (spurious) | failed, unstable orbit only "
                  "| failed, no orbit: cause names it | failed, no orbit: other cause "
                  "| exception | s per set |", "|" + "---|" * 9]
        for m, c in ot.counts.items():
            n_m = sum(c.values())
            lines.append(f"| {m} | {c['right']} | {c['wrong']} "
                         f"| {_pct(c['spurious'], ot.n_orbit)} | {c['unstable_only']} "
                         f"| {c['no_orbit_named']} | {c['no_orbit_other']} | {c['exception']} "
                         f"| {ot.seconds[m] / max(n_m, 1):.2f} |")
        mu = np.array(ot.mu)
        lines += ["", f"{ot.n} operating points, {ot.n_orbit} with a stable orbit by the "
                  "reference" + (f" (mu from {mu.min():.3g} to {mu.max():.3g}, median "
                                 f"{np.median(mu):.3g})" if len(mu) else "")
                  + "; the others: " + ", ".join(f"{k} {v}" for k, v in
                                                 ot.ref_kinds.most_common() if k != "stable")
                  + ".", ""]
    lines += [f"Seed {SEED} (designs) and {SEED + 1} (operating points), tol {TOL:g} m"
              + (f", {seconds / 60:.1f} min" if seconds else "") + "."]
    for label, t in (("design", dt), ("operating point", ot)):
        for m in t.counts:
            if t.causes[m]:
                lines.append(f"- {label}, {m}, spurious: "
                             + ", ".join(f"{k} x{v}" for k, v in t.causes[m].most_common()))
    for label, t in (("design", dt), ("operating point", ot)):
        for m in t.counts:
            if t.no_orbit[m]:
                lines.append(f"- {label}, {m}, no orbit (reference -> cause): "
                             + ", ".join(f"{k} x{v}" for k, v in t.no_orbit[m].most_common()))
    return "\n".join(lines) + "\n"


def check_targets(dt: Tally, ot: Tally) -> list[str]:
    bad = []
    for label, t, target in (("design", dt, DESIGN_TARGET), ("operating point", ot, OP_TARGET)):
        for m, c in t.counts.items():
            if c["wrong"] or c["exception"]:
                bad.append(f"{label} {m}: {c['wrong']} wrong, {c['exception']} exceptions")
            allowed = math.floor(target[m] * t.n_orbit + 1e-9)
            if c["spurious"] > allowed:
                bad.append(f"{label} {m}: {c['spurious']} of {t.n_orbit} spurious failures "
                           f"(at most {allowed})")
    empty = [f for f in dt.failures + ot.failures if "cause" in f and not f["cause"]
             and f["column"] != "wrong"]
    if empty:
        bad.append(f"{len(empty)} failures without a cause")
    return bad


def _write(out: Path, dt: Tally, ot: Tally, seconds: float, head: str = "") -> None:
    """The table into ``out``, its numbers as ``.json``, the failures as ``.jsonl``."""
    out.write_text(head + table(dt, ot, seconds))
    out.with_suffix(".json").write_text(json.dumps(
        {"seed": SEED, "seconds": seconds, "design": dt.to_json(),
         "operating_point": ot.to_json()}))
    with open(out.with_suffix(".jsonl"), "w") as fh:
        for f in dt.failures + ot.failures:
            fh.write(json.dumps(f, default=str) + "\n")


def _sets(n_design, n_op, shard=(0, 1)):
    ds = [(i, *d) for i, d in enumerate(designs(n_design))][shard[0]::shard[1]]
    os_ = [(i, *o) for i, o in enumerate(operating_points(n_op))][shard[0]::shard[1]]
    return ds, os_


# -- the tests -------------------------------------------------------------------------------
def test_the_draws_are_valid_and_reproducible():
    a, b = designs(16), designs(16)
    assert [(x[1], x[2], x[3]) for x in a] == [(x[1], x[2], x[3]) for x in b]
    ps = [x[1] for x in a]
    assert {x[0] for x in a} == set(PRESETS)
    assert any(p.f_f > 0 for p in ps) and any(p.f_f == 0 for p in ps)
    assert any(p.c_f > 0 for p in ps) and any(p.x_mr is not None for p in ps)
    assert any(p.n_r is not None for p in ps) and all(p.c_e == 0 for p in ps)
    assert any(x_l != -p.x_s or x_r != p.x_s for _, p, x_l, x_r in a)
    for _, p, x_l, x_r in a:
        x_mr = p.x_m if p.x_mr is None else p.x_mr
        assert -p.x_m < x_l < x_r < x_mr
    o = operating_points(12)
    assert [x[1:] for x in o] == [x[1:] for x in operating_points(12)]
    for _, p, lam, x_l0 in o:
        assert p.c_e > 0 and lam > 0 and -p.x_m < x_l0 <= 0


def test_the_reference_meets_test_cycle_and_the_presets():
    """The generalized reference against ``test_cycle.ref_cycle`` (a separate
    implementation) on its cases, and its design of the presets (PRESET_DESIGN)."""
    from test_cycle import CASES, ref_cycle
    for name, (p, x_l, x_r) in CASES.items():
        q = p.replace(c_e=12.0)
        for lam in (1.0, 1.3):
            try:
                a = ref.cycle(q, lam, x_l)
            except ref.RefFailure:
                continue
            b = ref_cycle(q, lam, x_l)
            assert abs(a[0] - b[0]) <= 1e-13 and abs(a[1] - b[1]) <= 1e-13, (name, lam)
    for name, (lam, c_e) in PRESET_DESIGN.items():
        p = PRESETS[name]
        d = ref.design(p, -p.x_s, p.x_s)
        assert d.kind == "orbit"
        assert abs(d.lam / lam - 1) < 1e-9 and abs(d.c_e / c_e - 1) < 1e-7


def test_the_reference_names_why_there_is_no_orbit():
    # friction alone more than the heat's work: the load would have to be negative
    d = ref.design(EQ3.replace(f_f=120.0), -EQ3.x_s, EQ3.x_s)
    assert d.kind in ("free_key_out_of_bounds", "sticks")
    # the orbit at lam ~ 0.98 outside the bounds
    assert ref.design(EQ3.replace(lam_max=0.9), -EQ3.x_s, EQ3.x_s).kind == "lam_out_of_bounds"
    with pytest.raises(ref.RefFailure) as info:
        ref.cycle(EQ3.replace(f_f=1000.0), 1.0, -EQ3.x_s)
    assert info.value.kind == "sticks"
    with pytest.raises(ref.RefFailure) as info:
        ref.cycle(EQ3, 0.05, -EQ3.x_s)
    assert info.value.kind == "head"
    # a stable operating point with the multiplier of the design (test_cycle's check)
    lam, c_e = PRESET_DESIGN["paper-bdc"]
    o = ref.operating_point(BDC.replace(c_e=c_e), lam, -BDC.x_s + 1e-3)
    assert o.kind == "stable" and o.marched and abs(o.x_l + BDC.x_s) < 1e-8
    assert abs(o.mu - 0.88399668) < 1e-6


def _ci_slice(monkeypatch, n_design, n_op):
    if os.environ.get("LINEAR_ENGINE_CYCLE_FUZZ"):
        pytest.skip("the thorough campaign runs instead (LINEAR_ENGINE_CYCLE_FUZZ)")
    monkeypatch.setattr(sys.modules[__name__], "TIME_LIMIT", CI_TIME_LIMIT)
    ds, os_ = _sets(n_design, n_op)
    dt, ot = campaign(ds, os_, slow_designs=N_CI_SLOW)
    print("\n" + table(dt, ot))
    bad = check_targets(dt, ot)
    assert not bad, (bad, [f for f in dt.failures + ot.failures
                           if f["column"] in ("wrong", "exception", "spurious")][:5])


@pytest.mark.slow
def test_fuzz_cycle_ci_slice_designs(monkeypatch):
    _ci_slice(monkeypatch, N_CI, 0)


@pytest.mark.slow
def test_fuzz_cycle_ci_slice_operating_points(monkeypatch):
    _ci_slice(monkeypatch, 0, N_CI_OP)


@pytest.mark.skipif(not os.environ.get("LINEAR_ENGINE_CYCLE_FUZZ"),
                    reason="set LINEAR_ENGINE_CYCLE_FUZZ=N (e.g. 1000) for the thorough campaign")
def test_fuzz_cycle_campaign():
    n = int(os.environ["LINEAR_ENGINE_CYCLE_FUZZ"])
    i, k = (int(v) for v in os.environ.get("LINEAR_ENGINE_CYCLE_FUZZ_SHARD", "0/1").split("/"))
    out = Path(os.environ.get("LINEAR_ENGINE_CYCLE_FUZZ_OUT", "cycle_fuzz_table.txt"))
    part = os.environ.get("LINEAR_ENGINE_CYCLE_FUZZ_PART", "both")
    assert part in ("both", "design", "operating_point"), part
    ds, os_ = _sets(n if part != "operating_point" else 0, n // 2 if part != "design" else 0,
                    (i, k))
    t0 = time.perf_counter()
    dt, ot = campaign(ds, os_, out=out)
    seconds = time.perf_counter() - t0
    print("\n" + table(dt, ot, seconds))
    _write(out, dt, ot, seconds)
    bad = check_targets(dt, ot)
    assert not bad, bad


def merge(paths) -> str:
    """The table of several runs' ``.json`` (shards, or the two parts) added up."""
    dt, ot, seconds = Tally(DESIGN_METHODS), Tally(OP_METHODS), 0.0
    for path in paths:
        d = json.loads(Path(path).read_text())
        dt.add_json(d["design"])
        ot.add_json(d["operating_point"])
        seconds += d["seconds"]
    return table(dt, ot, seconds)


if __name__ == "__main__":      # python tests/test_fuzz_cycle.py a.json b.json ...
    print(merge(sys.argv[1:]), end="")
