"""Method ``"analytic"``: the closed form of docs/reference.md, no iteration.

``lam*^2 = (W_left + W_heat - f_f (x_s - x0)) / W_kick(lam = 1)`` over
``[x0, x_s]`` (:func:`linear_engine.reference.lam_star`). It holds only for
``c_e = 0``; ``lam0`` and ``tol`` are not used (``solve`` still re-checks the
answer by simulation).
"""
from __future__ import annotations

import dataclasses
import math

from .. import reference
from ..params import ParameterError
from .base import Outcome, Problem, record


@dataclasses.dataclass(frozen=True)
class Options:
    """The closed form has no options."""


def run(prob: Problem, opts: Options) -> Outcome:
    """``lam*`` from the closed form: one iterate, no iterations.

    Raises
    ------
    ParameterError
        If ``c_e > 0`` (the closed form needs a load-free stroke).
    """
    p = prob.p
    if p.c_e > 0:
        raise ParameterError("c_e", p.c_e, "the closed form needs c_e = 0; use another method")
    if p.c_f > 0:
        raise ParameterError("c_f", p.c_f, "the closed form needs c_f = 0; use another method")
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
    return Outcome(lam, 0, history, failure=failure, info={"formula": "docs/reference.md"})
