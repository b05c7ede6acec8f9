"""Method ``"analytic"``: the closed form of docs/reference.md, no iteration.

``lam*^2 = (W_left + W_heat - f_f (x_s - x0)) / W_kick(lam = 1)`` over
``[x0, x_s]`` (:func:`linear_engine.reference.lam_star`). It holds only for
``c_e = 0``: with a load the result is ``Cause.NOT_APPLICABLE`` (not
converged, like any other failure). ``lam0`` and ``tol`` are not used
(``solve`` still re-checks the answer by simulation).
"""
from __future__ import annotations

import dataclasses
import math

from .. import reference
from ..results import Cause
from .base import Outcome, RootProblem, record


@dataclasses.dataclass(frozen=True)
class Options:
    """The closed form has no options."""


def run(prob: RootProblem, opts: Options) -> Outcome:
    """``lam*`` from the closed form: one iterate, no iterations
    (``Cause.NOT_APPLICABLE`` if ``c_e > 0``: the closed form needs a load-free stroke)."""
    p = prob.p
    if p.c_e > 0:
        return Outcome(math.nan, 0, [], cause=Cause.NOT_APPLICABLE,
                       failure=f"the closed form holds for c_e = 0 only (c_e = {p.c_e!r} N s/m "
                               "here); use another method, e.g. method='newton'")
    if p.c_f > 0:
        return Outcome(math.nan, 0, [], cause=Cause.NOT_APPLICABLE,
                       failure=f"the closed form holds for c_f = 0 only (c_f = {p.c_f!r} N s/m "
                               "here); use another method, e.g. method='newton'")
    try:
        lam = reference.lam_star(p)
    except ValueError as exc:           # numerator <= 0: friction eats the driving work
        return Outcome(math.nan, 0, [], failure=f"closed form: {exc}")
    history: list = []
    record(history, lam, reference.x_max(p, lam))
    failure = None
    if not p.lam_min <= lam <= p.lam_max:
        failure = (f"root outside bounds: the closed-form lam* = {lam!r} lies outside "
                   f"[lam_min, lam_max] = [{p.lam_min}, {p.lam_max}]")
    return Outcome(lam, 0, history, failure=failure, info={"formula": "docs/reference.md"},
                   cause=failure and Cause.ROOT_OUTSIDE_BOUNDS)
