"""Fuzz campaign: every method at the default tol on random valid parameter sets,
judged against a reference computed here, independently of the solvers.

Distribution (a plain NumPy generator, ``numpy.random.default_rng(SEED)``; the
ranges of ``tests/test_properties.py``): ``x_s`` log-uniform in [2e-3, 0.2] m;
``x_m = x_s (1 + r)``, ``r`` log-uniform in [1e-2, 3]; ``x0 = -x_m + (x_m + x_s) u``,
``u`` uniform in [1e-4, 0.999] (non-symmetric); ``b_l`` log-uniform in [5e-3, 0.5] m;
``p_l``, ``p_r`` log-uniform in [1e4, 1e7] Pa; ``q_in`` 0 (probability 1/4) or
log-uniform in [1e-3, 1e3] J; ``n`` uniform in [1.01, 1.67]; ``m_s`` log-uniform
in [1e-3, 1e3] kg; ``p_l_at``, ``p_r_at`` ``x_m`` times uniform in [-0.99, 0.99];
``f_f`` 0 (probability 1/2) or the mean driving force over ``[x0, x_s]`` times
uniform in [1e-3, 0.9]; the closed-form root ``lam*`` of the set without load
must lie in [1e-4, 1e4]; ``lam_min = lam* a``, ``lam_max = lam* b`` with ``a``
uniform in [0.2, 0.95] and ``b`` in [1.05, 5] (probability 0.8), else both
bounds on one side of ``lam*`` (the root outside); ``c_e`` 0 (probability 1/2)
or the critical load ``2 sqrt(k m_s)`` at the rest point of ``lam*`` times
log-uniform in [1e-3, 0.5] (the load moves the root down, sometimes below
``lam_min``). A set the library refuses (``ParameterError`` from
``EngineParams`` or ``check_resolvable``) is redrawn. Every method starts
from ``lam0`` log-uniform in ``[lam_min, lam_max]`` (the same for all).

Reference: ``c_e = 0``: the closed form (:mod:`linear_engine.reference`,
NumPy only); ``c_e > 0``: SciPy ``solve_ivp`` (DOP853, rtol 1e-13) with a
terminal ``v = 0`` event on a right-hand side written here (checked against
the closed form on the unloaded sets below), a stroke into the head
counting as ``x_max = x_m`` and one that creeps without turning as its last
``x``. "Root in bounds": ``x_max(lam_min) >= x_s >= x_max(lam_max)`` by that
reference (``x_max`` falls with ``lam``).

Table, per method: converged and correct (``|x_max(lam) - x_s| <= 10 tol`` by
the reference), converged and wrong, not converged with a root in bounds
(split by cause), not converged without one, exceptions. Of the failures with
a root in bounds two kinds are counted apart: newton's and the heuristic's
failures of the tolerance re-check (issue 11 item 1), and those where the
re-check's own stroke at the returned ``lam`` is off by more than tol by the
reference (tol finer than the integrator resolves there: honest). Targets:
no wrong answer; no other failure with a root in bounds (item 1's included)
for newton, heuristic, ipopt and scipy; at most 1% for shooting and
collocation.

CI runs ``N_CI`` sets. ``LINEAR_ENGINE_FUZZ=N`` runs N sets instead and
writes the table (its numbers as ``.json``, one JSON line per failure as
``.jsonl``) to ``LINEAR_ENGINE_FUZZ_OUT`` (default ``fuzz_table.txt`` in the
current folder); ``LINEAR_ENGINE_FUZZ_SHARD=i/k`` runs every k-th of those
sets from the i-th (k processes; the JSON counts add up).
"""
from __future__ import annotations

import collections
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import linear_engine as le
from linear_engine import reference
from linear_engine.limits import HEAD_GAP, check_resolvable
from test_properties import _critical_load as critical_load

SEED = 20261215
N_CI = 30
TOL = 1e-12                 # solve's default
WRONG = 10 * TOL
METHODS = ("newton", "heuristic", "ipopt", "shooting", "collocation", "scipy")
#: The methods allowed 1% of failures with a root in bounds (the others: none).
LENIENT = ("shooting", "collocation")
COLUMNS = ("correct", "wrong", "nc_root", "nc_root_tol_recheck", "nc_root_unresolvable",
           "nc_no_root", "exception")


# -- the distribution --------------------------------------------------------------------
def _lu(rng, lo, hi):
    return 10.0 ** rng.uniform(math.log10(lo), math.log10(hi))


def draw(rng) -> tuple[le.EngineParams, float] | None:
    """One set and its start ``lam0``, or None if the library would refuse the draw."""
    x_s = _lu(rng, 2e-3, 0.2)
    x_m = x_s * (1.0 + _lu(rng, 1e-2, 3.0))
    values = dict(
        b_l=_lu(rng, 5e-3, 0.5), p_l=_lu(rng, 1e4, 1e7), p_r=_lu(rng, 1e4, 1e7),
        q_in=0.0 if rng.random() < 0.25 else _lu(rng, 1e-3, 1e3), x_s=x_s,
        n=rng.uniform(1.01, 1.67), x_m=x_m, m_s=_lu(rng, 1e-3, 1e3),
        x0=-x_m + (x_m + x_s) * rng.uniform(1e-4, 0.999),
        p_l_at=x_m * rng.uniform(-0.99, 0.99), p_r_at=x_m * rng.uniform(-0.99, 0.99),
        f_f=0.0, c_e=0.0, lam_min=1e-6, lam_max=1e6)
    u_f, u_bounds, u_side, a, b = (rng.random(), rng.random(), rng.random(),
                                   rng.uniform(0.2, 0.95), rng.uniform(1.05, 5.0))
    u_load, load, u_lam0 = rng.random(), _lu(rng, 1e-3, 0.5), rng.random()
    share = rng.uniform(1e-3, 0.9)
    try:
        p = le.EngineParams(**values)
        w = reference.work_terms(p, x_s)
        if u_f >= 0.5:
            p = p.replace(f_f=share * (w["left"] + w["heat"]) / (x_s - p.x0))
        lam_star = reference.lam_star(p)
        if not 1e-4 < lam_star < 1e4:
            return None
        if u_bounds < 0.8:
            lo, hi = lam_star * a, lam_star * b
        elif u_side < 0.5:          # both above the root, or both below it
            lo, hi = lam_star * b, lam_star * b * 4.0
        else:
            lo, hi = lam_star * a / 4.0, lam_star * a
        p = p.replace(lam_min=lo, lam_max=hi)
        if u_load >= 0.5:
            p = p.replace(c_e=load * critical_load(p, lam_star))
        check_resolvable(p, target=True)
    except (le.ParameterError, ValueError, OverflowError, StopIteration, ZeroDivisionError):
        return None
    lam0 = 10.0 ** (math.log10(lo) + u_lam0 * (math.log10(hi) - math.log10(lo)))
    return p, min(max(lam0, lo), hi)


def draws(n: int, seed: int = SEED) -> list[tuple[le.EngineParams, float]]:
    """The first ``n`` valid draws of the seeded generator (the same for every n)."""
    rng, out = np.random.default_rng(seed), []
    while len(out) < n:
        d = draw(rng)
        if d is not None:
            out.append(d)
    return out


# -- the reference -------------------------------------------------------------------------
def x_max_ivp(p: le.EngineParams, lam: float) -> float:
    """``x_max`` by solve_ivp (DOP853) with a terminal ``v = 0`` event, m.

    ``x_m`` for a stroke into the head (within ``HEAD_GAP x_m``), ``x0`` for a
    piston that does not move, the last ``x`` for one that creeps without turning.
    """
    A, n, xm = math.pi * p.b_l ** 2 / 4, p.n, p.x_m
    c_push = A * p.p_l * (xm + p.p_l_at) ** n + p.q_in * (n - 1) * (xm - p.x_s) ** (n - 1)
    c_kick = lam ** 2 * A * p.p_r * (xm - p.p_r_at) ** n

    def force(x, v):
        return c_push / (xm + x) ** n - c_kick / (xm - x) ** n - p.f_f - p.c_e * v

    f0 = force(p.x0, 0.0)
    if f0 <= 0:
        return p.x0
    x_head = xm * (1 - HEAD_GAP)
    lo, hi = -xm * (1 - 1e-15), xm * (1 - 1e-15)

    def rhs(t, z):
        # A trial stage beyond a head (of a step DOP853 then rejects) is
        # evaluated just inside it: only accepted steps tell where the piston is.
        return (z[1], force(min(max(z[0], lo), hi), z[1]) / p.m_s)

    def turn(t, z):
        return z[1]
    turn.terminal, turn.direction = True, -1
    t_ff = math.sqrt(2 * p.m_s * (xm - p.x0) / f0)
    v_sc = (xm - p.x0) / t_ff
    t0, z0, horizon = 0.0, [p.x0, 0.0], 4 * t_ff
    for _ in range(40):
        sol = solve_ivp(rhs, (t0, t0 + horizon), z0, method="DOP853", rtol=1e-13,
                        atol=(1e-16 * xm, 1e-16 * v_sc), events=turn)
        if np.max(sol.y[0]) >= x_head:
            return xm
        if sol.status == 1:
            x = float(sol.y_events[0][0][0])
            return xm if x >= x_head else x
        if sol.status != 0:
            raise RuntimeError(f"reference solve_ivp failed: {sol.message}")
        t0, z0, horizon = float(sol.t[-1]), list(sol.y[:, -1]), 2 * horizon
    return float(z0[0])                 # creeps toward its rest point without turning


def ref_x_max(p: le.EngineParams, lam: float) -> float:
    """The reference ``x_max`` at ``lam``, m (``x_m`` for a stroke into the head)."""
    if p.c_e > 0:
        return x_max_ivp(p, lam)
    if not reference.moves(p, lam):
        return p.x0
    try:
        x = reference.x_max(p, lam)
    except ValueError:                  # no turn before the head
        return p.x_m
    return p.x_m if x >= p.x_m * (1 - HEAD_GAP) else x


def root_in_bounds(p: le.EngineParams) -> bool:
    return ref_x_max(p, p.lam_min) >= p.x_s >= ref_x_max(p, p.lam_max)


# -- one campaign -------------------------------------------------------------------------
def cause_of(r) -> str:
    """The result's cause (``SolveResult.cause`` where it exists), else the first words."""
    cause = getattr(r, "cause", None) or r.info.get("cause")
    if cause is not None:
        return getattr(cause, "value", str(cause))
    text = r.message.removeprefix("not converged: ")
    return re.sub(r"[-+]?\d[\d.]*(e[-+]?\d+)?", "#", re.split(r"[;(:]", text)[0]).strip()[:70]


def _tol_recheck(r) -> bool:
    """Newton's/the heuristic's failure of the tighter confirmation (issue 11 item 1)."""
    return cause_of(r) == "tolerance_not_resolvable"


def unresolvable(p: le.EngineParams, lam: float) -> bool:
    """Whether the re-check's own stroke at ``lam`` is off by more than tol by the reference:
    then tol is finer than the integrator resolves there, an honest failure (issue 11)."""
    if not (math.isfinite(lam) and p.lam_min <= lam <= p.lam_max):
        return False
    try:
        x = le.simulate(p, lam).x_max
    except (le.IntegrationError, le.ParameterError):
        return False
    return abs(x - ref_x_max(p, lam)) > TOL


def campaign(sets, out: Path | None = None) -> tuple[dict, list, dict, int]:
    """Counts per method and column, the failures (dicts), the causes of nc_root, and
    how many sets have a root in bounds. With ``out``, the table so far is
    written there every 25 sets (a long campaign shows its progress)."""
    counts = {m: collections.Counter() for m in METHODS}
    causes = {m: collections.Counter() for m in METHODS}
    failures, n_root = [], 0
    for k, (i, p, lam0) in enumerate(sets):
        has_root = root_in_bounds(p)
        n_root += has_root
        for m in METHODS:
            row = {"set": i, "method": m, "lam0": lam0, "params": p.to_dict(),
                   "root_in_bounds": has_root}
            try:
                r = le.solve(p, m, lam0=lam0, tol=TOL)
            except Exception as exc:            # noqa: BLE001 (the campaign counts them)
                counts[m]["exception"] += 1
                failures.append({**row, "column": "exception", "error": repr(exc)})
                continue
            if r.converged:
                err = abs(ref_x_max(p, r.lam) - p.x_s)
                col = "correct" if err <= WRONG else "wrong"
                if col == "wrong":
                    failures.append({**row, "column": col, "lam": r.lam, "ref_error": err})
            elif has_root:
                col = "nc_root_unresolvable" if unresolvable(p, r.lam) \
                    else "nc_root_tol_recheck" if m in ("newton", "heuristic") and _tol_recheck(r) \
                    else "nc_root"
                causes[m][cause_of(r)] += 1
                failures.append({**row, "column": col, "lam": r.lam, "cause": cause_of(r),
                                 "message": r.message})
            else:
                col = "nc_no_root"
            counts[m][col] += 1
        if out is not None and (k + 1) % 25 == 0:
            _write(out, counts, causes, k + 1, n_root,
                   f"(partial: {k + 1} of {len(sets)} sets)\n\n")
    return counts, failures, causes, n_root


def table(counts, causes, n: int, n_root: int) -> str:
    head = ("| method | converged, correct | converged, wrong | not converged, root in bounds "
            "| of which: tol re-check (item 1) | of which: integrator error > tol "
            "| not converged, no root | exception |")
    lines = [head, "|" + "---|" * 8]
    for m in METHODS:
        c = counts[m]
        nc = c["nc_root"] + c["nc_root_tol_recheck"] + c["nc_root_unresolvable"]
        lines.append(f"| {m} | {c['correct']} | {c['wrong']} | {nc} | {c['nc_root_tol_recheck']}"
                     f" | {c['nc_root_unresolvable']} | {c['nc_no_root']} | {c['exception']} |")
    lines.append("")
    lines.append(f"{n} sets ({n_root} with a root in bounds), seed {SEED}, tol {TOL:g} m. "
                 "Causes of 'not converged, root in bounds':")
    for m in METHODS:
        if causes[m]:
            lines.append(f"- {m}: " + ", ".join(f"{k} x{v}" for k, v in causes[m].most_common()))
    return "\n".join(lines) + "\n"


def check_targets(counts, n_root: int) -> list[str]:
    bad = []
    for m in METHODS:
        c = counts[m]
        if c["wrong"] or c["exception"]:
            bad.append(f"{m}: {c['wrong']} wrong, {c['exception']} exceptions")
        # A failure the reference confirms (integrator error > tol there) is honest;
        # every other one with a root in bounds, item 1's included, is spurious.
        spurious = c["nc_root"] + c["nc_root_tol_recheck"]
        if spurious > (0.01 * n_root if m in LENIENT else 0):
            bad.append(f"{m}: {spurious} of {n_root} not converged with a root in bounds")
    return bad


# -- the tests -----------------------------------------------------------------------------
def test_the_draws_are_valid_and_reproducible():
    a, b = draws(12), draws(12)
    assert [x[0] for x in a] == [x[0] for x in b]
    assert any(p.c_e > 0 for p, _ in a) and any(p.c_e == 0 for p, _ in a)
    assert any(p.f_f > 0 for p, _ in a) and any(p.x0 != -p.x_s for p, _ in a)
    for p, lam0 in a:
        assert p.lam_min <= lam0 <= p.lam_max


def test_the_ivp_reference_meets_the_closed_form():
    """The loaded sets' reference, on the unloaded sets (where the closed form holds)."""
    checked = 0
    # draws(162)[161] turns 3.7% of x_m short of the head: a trial stage beyond
    # the head once made this reference report a stroke into it.
    for p, lam0 in draws(12) + draws(162)[161:]:
        q = p.replace(c_e=0.0)
        for lam in (q.lam_min, lam0, q.lam_max):
            x_cf = ref_x_max(q, lam)
            if x_cf == q.x_m:
                continue
            assert abs(x_max_ivp(q, lam) - x_cf) <= 0.1 * WRONG, (q, lam)
            checked += 1
    assert checked >= 20


def _write(out: Path, counts, causes, n: int, n_root: int, head: str = "") -> None:
    """The table as markdown into ``out`` and its numbers as JSON beside it (shards add up)."""
    out.write_text(head + table(counts, causes, n, n_root))
    out.with_suffix(".json").write_text(json.dumps(
        {"n": n, "n_root": n_root, "counts": counts, "causes": causes}))


def _run_and_check(n: int, out: Path | None, shard: tuple[int, int] = (0, 1)):
    """The first ``n`` draws (those of ``shard = (i, k)``: every k-th from the i-th)."""
    sets = [(i, p, lam0) for i, (p, lam0) in enumerate(draws(n))][shard[0]::shard[1]]
    counts, failures, causes, n_root = campaign(sets, out)
    text = table(counts, causes, len(sets), n_root)
    print("\n" + text)
    if out is not None:
        _write(out, counts, causes, len(sets), n_root)
        with open(out.with_suffix(".jsonl"), "w") as fh:
            for f in failures:
                fh.write(json.dumps(f) + "\n")
    bad = check_targets(counts, n_root)
    assert not bad, (bad, [f for f in failures if f["column"] != "nc_no_root"][:5])


#: The CI slice's failures with a root in bounds, each with its honest cause: the
#: slice must show exactly these (a fixed one is to be removed from here). Fixed:
#: set 11, collocation (a long stroke from near the left head: the confirmation
#: level's error; now polished at the finest level), and set 27, the heuristic
#: (lam* ~ 100 and an absolute first step: now doubled until the first crossing).
KNOWN: dict = {}


@pytest.mark.slow
def test_fuzz_ci_slice():
    if os.environ.get("LINEAR_ENGINE_FUZZ"):
        pytest.skip("the thorough campaign runs instead (LINEAR_ENGINE_FUZZ)")
    sets = [(i, p, lam0) for i, (p, lam0) in enumerate(draws(N_CI))]
    counts, failures, causes, n_root = campaign(sets)
    print("\n" + table(counts, causes, N_CI, n_root))
    for m in METHODS:
        assert counts[m]["wrong"] == counts[m]["exception"] == 0, \
            (m, [f for f in failures if f["method"] == m and f["column"] in ("wrong", "exception")])
    seen = {(f["set"], f["method"]): f["cause"] for f in failures
            if f["column"].startswith("nc_root")}
    assert seen == KNOWN, {k: v for k, v in seen.items() if KNOWN.get(k) != v}


@pytest.mark.skipif(not os.environ.get("LINEAR_ENGINE_FUZZ"),
                    reason="set LINEAR_ENGINE_FUZZ=N (e.g. 1000) for the thorough campaign")
def test_fuzz_campaign():
    n = int(os.environ["LINEAR_ENGINE_FUZZ"])
    i, k = (int(v) for v in os.environ.get("LINEAR_ENGINE_FUZZ_SHARD", "0/1").split("/"))
    _run_and_check(n, Path(os.environ.get("LINEAR_ENGINE_FUZZ_OUT", "fuzz_table.txt")), (i, k))
