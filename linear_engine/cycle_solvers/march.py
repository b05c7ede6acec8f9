"""March: cycle after cycle from a start until the dead-centre drift is below tol.

The way published free-piston simulators find the steady state. Each cycle
starts where the last ended, ``x_L <- x_L'``; near a stable operating point
the deviation falls by ``mu`` a cycle, so the cycles needed grow like
``log(tol) / log(|mu|)``. Integrates without sensitivities; a progress bar
(tqdm) shows on a terminal.
"""
from __future__ import annotations

from tqdm import tqdm

from ..results import Cause
from .base import CycleOutcome, CycleProblem, record, try_run

#: Successive growing drifts after which the march is declared unstable.
_GROWING = 12


def operating_point(prob: CycleProblem, lam: float, x_l0: float,
                    max_cycles: int = 5000, progress: bool | None = None) -> CycleOutcome:
    """March from ``x_l0`` until ``|x_L' - x_L| <= tol`` (``max_cycles`` at most).

    ``progress``: True shows a tqdm bar, False never, None (default) on a terminal only.
    """
    x = x_l0
    history: list = []
    drifts: list = []
    growing = 0
    bar = tqdm(total=max_cycles, desc="march", unit="cycle", leave=False,
               disable=None if progress is None else not progress)
    try:
        for n in range(1, max_cycles + 1):
            run, err = try_run(prob, lam, None, x)       # no sensitivities
            record(history, lam, None, run, x)
            bar.update(1)
            if err:
                return CycleOutcome(lam, None, x, n, history, f"cycle {n} failed: {err.reason}",
                                    err.cause, info={"cycles": n, "drifts": drifts})
            d = run.x_l_next - x
            drifts.append(d)
            bar.set_postfix_str(f"drift {abs(d):.2e} m", refresh=False)
            x = run.x_l_next
            if abs(d) <= prob.tol:
                return CycleOutcome(lam, None, x, n, history, info={"cycles": n, "drifts": drifts})
            growing = growing + 1 if len(drifts) > 1 and abs(d) > abs(drifts[-2]) else 0
            if growing >= _GROWING:
                return CycleOutcome(lam, None, x, n, history,
                                    f"the drift grew for {growing} cycles in a row: the march "
                                    "moves away (an unstable operating point, or none near "
                                    "the start)", Cause.UNSTABLE,
                                    info={"cycles": n, "drifts": drifts})
    finally:
        bar.close()
    return CycleOutcome(lam, None, x, max_cycles, history,
                        f"the drift is still {abs(drifts[-1]):.3g} m after {max_cycles} cycles",
                        Cause.MAX_ITERATIONS, info={"cycles": max_cycles, "drifts": drifts})
