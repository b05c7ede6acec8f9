"""An independent reference for the periodic cycle (docs/cycle.md), for the cycle's fuzz.

Nothing is shared with the library but the parameter values (read off an
``EngineParams`` as plain numbers) and the head gap ``HEAD_GAP``: every force is
written out here and each stroke is integrated by SciPy ``solve_ivp`` (DOP853,
rtol 1e-13) from rest to the event ``v = 0``. It generalizes ``ref_cycle`` of
``tests/test_cycle.py``: Coulomb friction ``f_f``, viscous friction ``c_f``, the
load ``c_e``, a kickback head ``x_mr`` and exponent ``n_r`` of their own,
``p_l_at``, ``p_r_at``, any ``x_L``, and the ways a cycle ends short of a turn:

- ``head``: the stroke reaches a head (within ``HEAD_GAP`` of ``-x_m`` or ``x_mr``);
- ``sticks``: the net force from rest does not push the way of the stroke (at
  ``x_L`` after the heat release, ``G + H - f_f <= 0``; at ``x_R``, ``G + f_f >= 0``,
  with the gas force ``G = A P_c - lam^2 A P_r``);
- ``overdamped``: the stroke creeps towards a rest point and never turns.

On top of the cycle: :func:`design` (does a periodic orbit through given dead
centres exist, with ``lam`` in bounds and ``c_e > 0``, and if not, why) and
:func:`operating_point` (a fixed point of the return map near a start, found by
marching and Newton on this map, with its multiplier by central differences).
"""
from __future__ import annotations

import dataclasses
import math
import time

from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from linear_engine.limits import HEAD_GAP

RTOL = 1e-13


class GaveUp(Exception):
    """The reference's search ran out of its time budget (reported as ``gave_up``)."""


class RefFailure(Exception):
    """A stroke that does not end at a turn: ``kind`` is head, sticks or overdamped
    (``x`` where the piston is left: at the head, the sticking point, or creeping)."""

    def __init__(self, kind: str, x: float, phase: str):
        super().__init__(f"{phase} stroke: {kind} at x = {x!r}")
        self.kind, self.x, self.phase = kind, float(x), phase


@dataclasses.dataclass(frozen=True)
class Keys:
    """The values the model uses, as plain floats (unset x_mr, n_r resolved here)."""

    A: float
    p_l: float
    p_r: float
    q_in: float
    n: float
    x_m: float
    x_mr: float
    n_r: float
    m_s: float
    p_l_at: float
    p_r_at: float
    f_f: float
    c: float            # c_e + c_f

    @classmethod
    def of(cls, p, c_e: float | None = None) -> "Keys":
        c_e = p.c_e if c_e is None else c_e
        return cls(A=math.pi * p.b_l ** 2 / 4, p_l=p.p_l, p_r=p.p_r, q_in=p.q_in, n=p.n,
                   x_m=p.x_m, x_mr=p.x_m if p.x_mr is None else p.x_mr,
                   n_r=p.n if p.n_r is None else p.n_r, m_s=p.m_s, p_l_at=p.p_l_at,
                   p_r_at=p.p_r_at, f_f=p.f_f, c=c_e + p.c_f)


def gas(k: Keys, lam: float, x: float) -> float:
    """``G(x) = A P_c(x) - lam^2 A P_r(x)``, N."""
    return (k.A * k.p_l * ((k.x_m + k.p_l_at) / (k.x_m + x)) ** k.n
            - lam ** 2 * k.A * k.p_r * ((k.x_mr - k.p_r_at) / (k.x_mr - x)) ** k.n_r)


def heat(k: Keys, x_l: float, x: float) -> float:
    """The heat release's force ``q_in (n-1) (x_m + x_L)^(n-1) / (x_m + x)^n``, N."""
    return k.q_in * (k.n - 1) * (k.x_m + x_l) ** (k.n - 1) / (k.x_m + x) ** k.n


def stroke(k: Keys, lam: float, x_l: float, x0: float, s: int, rtol: float = RTOL):
    """From rest at ``x0`` in the direction ``s`` (+1 power, -1 return) to ``v = 0``:
    ``(x_turn, integral of v^2 dt, t_turn)``; raises :class:`RefFailure`."""
    phase = "power" if s > 0 else "return"
    lo, hi = -k.x_m * (1 - 1e-15), k.x_mr * (1 - 1e-15)
    x_head = k.x_mr * (1 - HEAD_GAP) if s > 0 else -k.x_m * (1 - HEAD_GAP)

    if s > 0:
        def force(x, v):
            return gas(k, lam, x) + heat(k, x_l, x) - k.f_f - k.c * v
    else:
        def force(x, v):
            return gas(k, lam, x) + k.f_f - k.c * v
    f0 = force(x0, 0.0)
    if s * f0 <= 0:
        raise RefFailure("sticks", x0, phase)

    def rhs(t, y):
        # a trial stage beyond a head (of a step DOP853 then rejects) is evaluated
        # just inside it: only accepted steps tell where the piston is
        return (y[1], force(min(max(y[0], lo), hi), y[1]) / k.m_s, y[1] * y[1])

    def turn(t, y):
        return y[1]
    turn.terminal, turn.direction = True, -s

    def into_head(t, y):
        return y[0] - x_head
    into_head.terminal, into_head.direction = True, s

    span = abs(x_head - x0)
    t_sc = math.sqrt(2 * k.m_s * span / abs(f0))
    v_sc = span / t_sc
    t0, y0, horizon = 0.0, [x0, 0.0, 0.0], 4 * t_sc
    for _ in range(60):
        r = solve_ivp(rhs, (t0, t0 + horizon), y0, method="DOP853", rtol=rtol,
                      atol=(1e-16 * k.x_m, 1e-16 * v_sc, 1e-30), events=(turn, into_head))
        if r.status == 1:
            if len(r.t_events[1]):
                raise RefFailure("head", x_head, phase)
            y = r.y_events[0][0]
            return float(y[0]), float(y[2]), float(r.t_events[0][0])
        if r.status != 0:
            raise RuntimeError(f"reference solve_ivp failed: {r.message}")
        t0, y0 = float(r.t[-1]), list(r.y[:, -1])
        # creeping: hardly moving, and the force at rest still pushes ahead
        if abs(y0[1]) < 1e-12 * v_sc and s * force(y0[0], 0.0) >= 0:
            raise RefFailure("overdamped", y0[0], phase)
        horizon *= 2
    raise RefFailure("overdamped", y0[0], phase)


def cycle(p, lam: float, x_l: float, c_e: float | None = None, rtol: float = RTOL):
    """One cycle from rest at ``x_l``: ``(x_R, x_L')``; raises :class:`RefFailure`."""
    k = Keys.of(p, c_e)
    x_r, _, _ = stroke(k, lam, x_l, x_l, +1, rtol)
    x_n, _, _ = stroke(k, lam, x_l, x_r, -1, rtol)
    return x_r, x_n


def cycle_full(p, lam: float, x_l: float, c_e: float | None = None):
    """``(x_R, x_L', integral of v^2 dt, period)`` of one cycle."""
    k = Keys.of(p, c_e)
    x_r, q1, t1 = stroke(k, lam, x_l, x_l, +1)
    x_n, q2, t2 = stroke(k, lam, x_l, x_r, -1)
    return x_r, x_n, q1 + q2, t1 + t2


# -- the design: is there a periodic orbit through x_L, x_R? ----------------------------
@dataclasses.dataclass
class DesignRef:
    """``kind``: ``orbit`` (lam in [lam_min, lam_max], c_e > 0), or why there is none:
    ``lam_out_of_bounds`` (an orbit, lam outside the bounds), ``free_key_out_of_bounds``
    (c_e would have to be < 0: the friction alone dissipates more than the heat gives),
    ``sticks``, ``overdamped``, ``head`` (the orbit would need a lam or c_e at which a
    stroke sticks, creeps or runs into a head), ``not_found`` (no bracket),
    ``gave_up`` (out of its time budget)."""

    kind: str
    lam: float = math.nan
    c_e: float = math.nan
    residual: float = math.nan
    n_strokes: int = 0

    @property
    def in_bounds(self) -> bool:
        return self.kind == "orbit"


def design(p, x_l: float, x_r: float, rtol_search: float = 1e-10,
           seconds: float = 120.0) -> DesignRef:
    """:func:`_design`, or ``DesignRef("gave_up")`` after ``seconds``."""
    try:
        return _design(p, x_l, x_r, rtol_search, time.perf_counter() + seconds)
    except GaveUp:
        return DesignRef("gave_up")


def _design(p, x_l: float, x_r: float, rtol_search: float, deadline: float) -> DesignRef:
    """The periodic orbit through ``x_l``, ``x_r`` with the load ``c_e`` free (``p.c_e``
    ignored), found by nested bracketing (each condition is monotone in its unknown):

    - ``x_R(lam, c)`` falls with ``lam`` and with ``c`` (a larger opposing force slows
      the piston everywhere); ``lam_0``: ``x_R(lam_0, 0) = x_r``, the largest ``lam``
      with a load ``c_e(lam) >= 0`` that turns the power stroke at ``x_r``;
    - ``h(lam) = x_L'(lam, c_e(lam)) - x_l`` falls with ``lam`` (more kickback, less load);
      ``h(lam_0) > 0``: the return falls short even without a load, so c_e < 0
      (``free_key_out_of_bounds``); else its root by bracketing below ``lam_0``.

    The search integrates at ``rtol_search``; the root is then verified at rtol 1e-13
    (a jump of ``h`` rather than a root names the cause there: sticks, overdamped, head).
    """
    n = [0]
    k0 = Keys.of(p, 0.0)

    def x_r_at(lam, c, rtol=rtol_search):
        n[0] += 1
        if time.perf_counter() > deadline:
            raise GaveUp
        k = dataclasses.replace(k0, c=c + p.c_f)
        try:
            return stroke(k, lam, x_l, x_l, +1, rtol)[0]
        except RefFailure as e:
            return e.x if e.kind != "head" else k.x_mr    # sticks: x_l; creeps: its x

    def x_n_at(lam, c, rtol=rtol_search):
        n[0] += 1
        k = dataclasses.replace(k0, c=c + p.c_f)
        try:
            return stroke(k, lam, x_l, x_r, -1, rtol)[0], None
        except RefFailure as e:
            return (-k.x_m if e.kind == "head" else e.x), e.kind

    lam_min, lam_max = p.lam_min, p.lam_max
    # lam_0: the power stroke's root at c_e = 0 (in log lam)
    a, b = lam_min / 2, lam_max * 2
    for _ in range(30):
        if x_r_at(a, 0.0) > x_r:
            break
        a /= 4
    else:
        return DesignRef("not_found", n_strokes=n[0])
    for _ in range(30):
        if x_r_at(b, 0.0) < x_r:
            break
        b *= 4
    else:
        return DesignRef("not_found", n_strokes=n[0])
    lam_0 = math.exp(brentq(lambda u: x_r_at(math.exp(u), 0.0) - x_r, math.log(a),
                            math.log(b), xtol=1e-14, rtol=1e-13))
    f_sc = abs(gas(k0, lam_0, x_l) + heat(k0, x_l, x_l) - p.f_f)
    c_sc = math.sqrt(p.m_s * f_sc / (x_r - x_l))

    def load(lam):
        """c_e(lam) >= 0 turning the power stroke at x_r; math.inf if none (it creeps)."""
        if x_r_at(lam, 0.0) <= x_r:
            return 0.0
        lo, hi = 0.0, c_sc
        for _ in range(60):
            x = x_r_at(lam, hi)
            if x < x_r:
                break
            lo, hi = hi, hi * 4
        else:
            return math.inf
        return brentq(lambda c: x_r_at(lam, c) - x_r, lo, hi, xtol=1e-14, rtol=1e-13)

    big = 2 * (p.x_m + k0.x_mr)

    def h(lam):
        c = load(lam)
        if not math.isfinite(c):
            return big, "overdamped"
        x, kind = x_n_at(lam, c)
        return x - x_l, kind

    h0, _ = h(lam_0)
    if h0 > 0:
        return DesignRef("free_key_out_of_bounds", lam_0, 0.0, h0, n[0])
    hi_lam, lo_lam = lam_0, lam_0 * 0.7
    for _ in range(60):
        if h(lo_lam)[0] > 0:
            break
        hi_lam, lo_lam = lo_lam, lo_lam * 0.7
    else:
        return DesignRef("not_found", n_strokes=n[0])
    u = brentq(lambda u: h(math.exp(u))[0], math.log(lo_lam), math.log(hi_lam),
               xtol=1e-14, rtol=1e-13)
    lam = math.exp(u)
    c_e = load(lam)
    # the root, verified at full precision (a jump of h instead: its cause)
    kind = None
    try:
        xr, xn = cycle(p, lam, x_l, c_e)
        res = max(abs(xr - x_r), abs(xn - x_l))
    except RefFailure as e:
        res, kind = math.inf, e.kind
    if not res <= 1e-8 * (x_r - x_l):
        if kind is None:
            kind = h(lam * (1 + 1e-9))[1] or h(lam * (1 - 1e-9))[1] or "not_found"
        return DesignRef(kind, lam, c_e, res, n[0])
    if not lam_min <= lam <= lam_max:
        return DesignRef("lam_out_of_bounds", lam, c_e, res, n[0])
    if not c_e > 0:
        return DesignRef("free_key_out_of_bounds", lam, c_e, res, n[0])
    return DesignRef("orbit", lam, c_e, res, n[0])


# -- the operating point: a fixed point of the return map near a start -------------------
@dataclasses.dataclass
class OrbitRef:
    """``kind``: ``stable`` (a fixed point with |mu| < 1), ``unstable`` (|mu| >= 1, found
    by Newton: march cannot reach it), or none: ``head``, ``sticks``, ``overdamped``
    (how the march and Newton from the start end), ``not_found``, ``gave_up`` (out of
    its time budget). ``marched``: the
    reference's own march from the start ran without failure and Newton from where it
    got converged (the fixed point is reachable by marching from the start)."""

    kind: str
    x_l: float = math.nan
    mu: float = math.nan
    drift: float = math.nan
    n_cycles: int = 0
    marched: bool = False


def mu_at(p, lam: float, x: float, h: float | None = None) -> float:
    """``d x_L' / d x_L`` at ``x`` by central differences of the reference map."""
    h = 1e-6 * p.x_s if h is None else h
    return (cycle(p, lam, x + h)[1] - cycle(p, lam, x - h)[1]) / (2 * h)


def operating_point(p, lam: float, x_l0: float, max_march: int = 60,
                    rtol_march: float = 1e-10, rtol_newton: float = 1e-11,
                    seconds: float = 60.0) -> OrbitRef:
    """:func:`_operating_point`, or ``OrbitRef("gave_up")`` after ``seconds`` (a
    fixed point whose strokes turn just short of a head costs seconds a cycle)."""
    try:
        return _operating_point(p, lam, x_l0, max_march, rtol_march, rtol_newton,
                                time.perf_counter() + seconds)
    except GaveUp:
        return OrbitRef("gave_up")


def _operating_point(p, lam: float, x_l0: float, max_march: int, rtol_march: float,
                     rtol_newton: float, deadline: float) -> OrbitRef:
    """March the reference return map from ``x_l0`` (up to ``max_march`` cycles at
    ``rtol_march``, until its drift is below ``1e-7 x_s``), then Newton
    (central-difference slope, at ``rtol_newton``: rtol 1e-13 costs 100 times the
    steps where a stroke turns just short of a head) on ``x_L' - x_L`` from where the
    march got; if that fails, Newton from ``x_l0``. A converged fixed point (drift
    <= 1e-11 m) is ``stable`` if ``|mu| < 1``."""
    n = [0]
    x_lo = -p.x_m * (1 - 1e-6)

    def f(x, rtol=rtol_newton):
        n[0] += 1
        if time.perf_counter() > deadline:
            raise GaveUp
        return cycle(p, lam, x, rtol=rtol)

    def newton(x):
        x_r, x_n = f(x)
        for _ in range(40):
            d = x_n - x
            if abs(d) <= 1e-11:
                return x, d
            m = (f(x + 1e-6 * p.x_s)[1] - f(x - 1e-6 * p.x_s)[1]) / (2e-6 * p.x_s)
            if not math.isfinite(m) or m == 1:
                return None
            step = d / (1 - m)
            for _half in range(30):     # halved until inside and the drift falls
                y = x + step
                if x_lo < y < x_r:
                    try:
                        y_r, y_n = f(y)
                        if abs(y_n - y) < abs(d):
                            break
                    except RefFailure:
                        pass
                step /= 2
            else:
                return None
            x, x_r, x_n = y, y_r, y_n
        return None

    failure = None
    x = x_l0
    try:
        for _ in range(max_march):
            _, x_n = f(x, rtol_march)
            d, x = x_n - x, x_n
            if abs(d) <= 1e-7 * p.x_s:
                break
    except RefFailure as e:
        failure, x = e, None
    starts = ([(x, True)] if x is not None else []) + [(x_l0, False)]
    for start, marched in starts:
        try:
            out = newton(start)
        except RefFailure as e:
            failure, out = failure or e, None
        if out is not None:
            xs, d = out
            m = (f(xs + 1e-6 * p.x_s)[1] - f(xs - 1e-6 * p.x_s)[1]) / (2e-6 * p.x_s)
            return OrbitRef("stable" if abs(m) < 1 else "unstable", xs, m, d, n[0],
                            marched and abs(m) < 1)
    return OrbitRef(failure.kind if failure else "not_found", n_cycles=n[0])
