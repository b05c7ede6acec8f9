"""March: cycle after cycle from a start until the dead-centre drift is below tol.

The way published free-piston simulators find the steady state. Each cycle
starts where the last ended, ``x_L <- x_L'``; near a stable operating point
the deviation falls by ``mu`` a cycle, so the cycles needed grow like
``log(tol) / log(|mu|)``, and the drift ``d = x_L' - x_L`` is only ``(1 - mu)``
times the distance to the fixed point. Where ``mu`` is near 1 the drift
therefore sinks through ``tol`` slowly while the integrator's noise on it
stays the same, so a drift that has just crossed ``tol`` can be over it again
when the cycle is integrated afresh. The march therefore stops only once the
drift, averaged over the last ``1 / (1 - mu)`` cycles (at most a few), is below a
fraction of ``tol`` (:data:`STOP_FRACTION`); where it stops
falling before that (the drift has reached the integrator's noise) it ends at
its smallest drift and says so, with ``mu`` and the distance
``|d| / (1 - mu)`` it implies, for the dispatcher's re-check to judge.
A march is declared unstable only where its drifts alternate in sign while they
grow: a fixed point then lies between every two iterates and repels them. A
drift that grows with one sign is the march crossing a stretch where the return
map expands (``mu > 1`` there, between a start near the left head and a stable
point farther right): it goes on. Each cycle is integrated as the dispatcher's
re-check integrates it, with the sensitivity to ``x_L`` (its ``mu``: without it
CVODES's error test takes longer steps, and the drift it measures differs from
the re-check's by a fraction of tol); a progress bar (tqdm) shows on a terminal.

:func:`settle` is the dispatcher's start for the other methods: the cycles an
engine started at ``x_l0`` runs until its drift has fallen well below the
largest it had (docs/cycle.md, "The two problems").
"""
from __future__ import annotations

import math

from tqdm import tqdm

from ..results import Cause
from .base import CycleOutcome, CycleProblem, record, try_run

#: Successive growing drifts of alternating sign after which the march is declared unstable.
_GROWING = 12
#: :func:`settle` stops once the drift has fallen to this fraction of the largest it had
#: and the travel it still predicts to this fraction of the left head's distance, or after
#: SETTLE_CYCLES cycles.
SETTLE_FRACTION, SETTLE_CYCLES = 0.01, 200
#: The drift at which the march stops, as a fraction of tol: the margin that a fresh
#: integration's noise on the drift needs.
STOP_FRACTION = 0.5
#: Cycles over which the drift is averaged at most.
_WINDOW = 8
#: The noise zone: drifts below this many times the larger of tol and the integrator's
#: resolution ``10 rtol x_m``. There a best drift that has not fallen for as many cycles
#: as should have halved it (at least _MIN_STALL) has reached the integrator's noise.
_NOISE_ZONE, _MIN_STALL = 10.0, 30


def _smoothed(drifts: list, mu: float) -> float:
    """The mean ``|drift|`` over the last ``1 / (1 - |mu|)`` cycles (at most _WINDOW):
    where ``mu`` is near 1 the drift hardly changes over them while the noise averages
    out; where it is small, the last drift alone."""
    w = 1 if not abs(mu) < 1 else min(_WINDOW, max(1, round(1 / (1 - abs(mu)))), len(drifts))
    return sum(abs(d) for d in drifts[-w:]) / w


def _repelled(drifts: list) -> bool:
    """Whether the last drift grew from the one before and has the other sign."""
    return len(drifts) > 1 and abs(drifts[-1]) > abs(drifts[-2]) \
        and drifts[-1] * drifts[-2] < 0


def settle(prob: CycleProblem, lam: float, x_l0: float, history: list):
    """March from ``x_l0`` until the drift has fallen to ``SETTLE_FRACTION`` of the
    largest it had and the travel it predicts to that fraction of the distance to the
    left head (at most ``SETTLE_CYCLES`` cycles): the engine started at ``x_l0`` is then
    near a stable operating point, not creeping into the head.

    Returns ``(x, cycles, failure)``: the dead centre ``x_L'`` the last cycle ended at
    and, where a cycle failed, the outcome that says so (``x`` then that cycle's start).
    """
    x, drifts = x_l0, []
    for n in range(1, SETTLE_CYCLES + 1):
        run, err = try_run(prob, lam, None, x)
        record(history, lam, None, run, x)
        if err:
            return x, n, CycleOutcome(lam, None, x, n, history, f"cycle {n} of the engine "
                                      f"started at x_l0 = {x_l0:.9g} m failed: {err.reason}",
                                      err.cause)
        drifts.append(run.x_l_next - x)
        x = run.x_l_next
        ratio = abs(drifts[-1] / drifts[-2]) if n > 1 and drifts[-2] else math.inf
        # the travel still ahead, |d| r / (1 - r) while the drift falls by r a cycle, is
        # small against the left head's distance: not an engine creeping into the head
        ahead = abs(drifts[-1]) * ratio / (1 - ratio) if ratio < 1 else math.inf
        if abs(drifts[-1]) <= SETTLE_FRACTION * max(abs(d) for d in drifts) \
                and ahead <= SETTLE_FRACTION * (x + prob.p.x_m):
            return x, n, None
    return x, SETTLE_CYCLES, None


def operating_point(prob: CycleProblem, lam: float, x_l0: float,
                    max_cycles: int = 5000, progress: bool | None = None) -> CycleOutcome:
    """March from ``x_l0`` until ``|x_L' - x_L| <= STOP_FRACTION tol`` (``max_cycles`` at
    most).

    ``progress``: True shows a tqdm bar, False never, None (default) on a terminal only.
    The outcome's ``info`` has ``cycles``, ``drifts`` (m) and ``mu_estimate``, the
    multiplier of the last cycle run.
    """
    x = x_l0
    history: list = []
    drifts: list = []
    growing = 0
    mu = math.nan                   # the last cycle's
    best = (math.inf, x, 0)         # smallest |drift| so far: (|d|, its start, its cycle)
    info = {"drifts": drifts}
    zone = _NOISE_ZONE * max(prob.tol, 10 * prob.options.rtol * prob.p.x_m)
    bar = tqdm(total=max_cycles, desc="march", unit="cycle", leave=False,
               disable=None if progress is None else not progress)
    try:
        for n in range(1, max_cycles + 1):
            run, err = try_run(prob, lam, None, x, directions=("x_l",))
            record(history, lam, None, run, x)
            bar.update(1)
            info["cycles"] = n
            if err:
                return CycleOutcome(lam, None, x, n, history, f"cycle {n} failed: {err.reason}",
                                    err.cause, info=info)
            d = run.x_l_next - x
            drifts.append(d)
            bar.set_postfix_str(f"drift {abs(d):.2e} m", refresh=False)
            mu = info["mu_estimate"] = run.mu
            if abs(d) < best[0]:
                best = (abs(d), x, n)
            x = run.x_l_next
            if _smoothed(drifts, mu) <= STOP_FRACTION * prob.tol:
                return CycleOutcome(lam, None, x, n, history, info=info)
            stall = _MIN_STALL if not abs(mu) < 1 else \
                max(_MIN_STALL, math.ceil(math.log(0.5) / math.log(abs(mu))))
            if best[0] <= zone and n - best[2] >= stall:
                # the re-check of the best start (whose drift was measured) judges it
                where = (f"with mu = {mu:.4g} the fixed point is about "
                         f"{best[0] / (1 - mu):.3g} m away" if abs(mu) < 1 else
                         f"mu = {mu:.4g}")
                return CycleOutcome(
                    lam, None, best[1], n, history,
                    f"the drift stopped falling at {best[0]:.3g} m (cycle {best[2]}; none "
                    f"smaller in the {n - best[2]} cycles since), the integrator's noise on it: "
                    f"{where}, and tol = {prob.tol:g} m is not resolved by marching",
                    Cause.TOL_NOT_RESOLVABLE, info=info)
            growing = growing + 1 if _repelled(drifts) else 0
            if growing >= _GROWING:
                return CycleOutcome(lam, None, x, n, history,
                                    f"the drift grew for {growing} cycles in a row, changing "
                                    "its sign every cycle: the march swings away from the "
                                    "operating point between its iterates (unstable, mu < -1)",
                                    Cause.UNSTABLE, info=info)
    finally:
        bar.close()
    return CycleOutcome(lam, None, x, max_cycles, history,
                        f"the drift is still {abs(drifts[-1]):.3g} m after {max_cycles} cycles",
                        Cause.MAX_ITERATIONS, info=info)
