"""Properties over the whole physically valid parameter space (Hypothesis).

Every key of docs/model.md, "Keys" is drawn within its rule (log-uniform over
orders of magnitude where it has a scale), with ``lam_min < lam* < lam_max``
around the closed-form root, so that the piston moves at the root
(``F(x0) > 0`` there). The properties: simulate equals the closed form or
says why not; ``x_max`` falls strictly with ``lam``; the energy balance of
a loaded stroke; every solver method's ``lam`` is the closed form's or it
reports ``converged = False`` with a reason, never a wrong ``lam`` marked
converged.

Profiles in ``conftest.py``: ``ci`` (default, fixed examples) and
``thorough`` (``--hypothesis-profile=thorough``).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, note, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

import linear_engine as le
from linear_engine.results import Cause
from linear_engine import reference
from linear_engine.limits import HEAD_GAP, IntegrationError

X_TOL = 1e-10          # m, simulate's x_max against the closed form
D_RTOL = 1e-7          # relative, dx_max/dlam against the closed form


def examples(share: float) -> int:
    """This test's example count: a share of the loaded profile's ``max_examples``."""
    return max(3, round(settings.default.max_examples * share))


def log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


@st.composite
def engines(draw, load: bool = False, friction: str = "any") -> le.EngineParams:
    """A valid parameter set whose closed-form root lies inside ``[lam_min, lam_max]``.

    ``load``: draw ``c_e > 0`` (up to half the critical load at the
    closed-form root's rest point, so that the stroke turns); else ``c_e = 0``.
    ``friction``: ``"any"`` (``f_f = 0`` or not), ``"positive"``.
    """
    x_s = draw(log_uniform(2e-3, 0.2))
    x_m = x_s * (1.0 + draw(log_uniform(1e-2, 3.0)))          # compression ratio 1.7 .. 200
    x0 = -x_m + (x_m + x_s) * draw(st.floats(1e-4, 0.999))
    values = dict(
        b_l=draw(log_uniform(5e-3, 0.5)), p_l=draw(log_uniform(1e4, 1e7)),
        p_r=draw(log_uniform(1e4, 1e7)),
        q_in=draw(st.one_of(st.just(0.0), log_uniform(1e-3, 1e3))),
        x_s=x_s, n=draw(st.floats(1.01, 1.67)), x_m=x_m, m_s=draw(log_uniform(1e-3, 1e3)),
        x0=x0, p_l_at=x_m * draw(st.floats(-0.99, 0.99)),
        p_r_at=x_m * draw(st.floats(-0.99, 0.99)), f_f=0.0, c_e=0.0,
        lam_min=1e-6, lam_max=1e6)
    p = le.EngineParams(**values)
    # Friction: a share of the mean driving force over [x0, x_s], so that x_s stays reachable.
    w = reference.work_terms(p, x_s)
    mean_drive = (w["left"] + w["heat"]) / (x_s - x0)
    share = st.floats(1e-3, 0.9) if friction == "positive" else \
        st.one_of(st.just(0.0), st.floats(0.0, 0.9))
    p = p.replace(f_f=mean_drive * draw(share))
    lam_star = reference.lam_star(p)
    assume(1e-4 < lam_star < 1e4)
    p = p.replace(lam_min=lam_star * draw(st.floats(0.2, 0.95)),
                  lam_max=lam_star * draw(st.floats(1.05, 5.0)))
    assert reference.moves(p, lam_star)            # W concave, W(x0) = W(x_s) = 0
    if load:
        c_crit = _critical_load(p, lam_star)
        p = p.replace(c_e=c_crit * draw(st.floats(1e-3, 0.5)))
    note(f"params: {p.to_dict()!r}; closed-form lam* (c_e = 0) = {lam_star!r}")
    return p


def _critical_load(p: le.EngineParams, lam: float) -> float:
    """``2 sqrt(k m_s)`` at the rest point ``F(x, 0) = 0`` (N s/m), from the closed form."""
    from scipy.optimize import brentq
    q = p.replace(c_e=0.0)
    hi = next(p.x_m - (p.x_m - p.x0) * 2.0 ** -k for k in range(1, 200)
              if reference.force(q, p.x_m - (p.x_m - p.x0) * 2.0 ** -k, lam) < 0)
    x_eq = brentq(lambda x: reference.force(q, x, lam), p.x0, hi, xtol=1e-16)
    h = 1e-6 * min(p.x_m - x_eq, p.x_m + x_eq)
    k = -(reference.force(q, x_eq + h, lam) - reference.force(q, x_eq - h, lam)) / (2 * h)
    return 2.0 * math.sqrt(k * p.m_s)


def lams(p: le.EngineParams):
    """A bore scale in ``[lam_min, lam_max]`` (log-uniform, the bounds included)."""
    inside = log_uniform(p.lam_min, p.lam_max).map(lambda v: min(max(v, p.lam_min), p.lam_max))
    return st.one_of(st.sampled_from([p.lam_min, p.lam_max]), inside)


def closed_form_gap(p: le.EngineParams, lam: float) -> float:
    """``x_m - x_max`` of the closed form, m (0 where it finds no turn before the head)."""
    try:
        return p.x_m - reference.x_max(p, lam)
    except ValueError:
        return 0.0


def check_head_claim(p, lam, exc: IntegrationError) -> None:
    """A stroke reported as reaching the head does come within ~HEAD_GAP x_m of it."""
    assert exc.reaches_head and exc.x_limit == p.x_m, exc
    assert "raise lam_min" in str(exc) and f"lam = {lam!r}" in str(exc)
    assert closed_form_gap(p, lam) <= 1.01 * HEAD_GAP * p.x_m, (closed_form_gap(p, lam), exc)


def check_creep_claim(p, lam, exc: IntegrationError) -> None:
    """A loaded stroke reported as settling at its rest point: x_limit is that
    point (F(x, 0) = 0) and the load is near or above its critical value."""
    assert not exc.reaches_head and exc.x_limit is not None, exc
    q = p.replace(c_e=0.0)
    assert abs(reference.force(q, exc.x_limit, lam)) <= 1e-9 * abs(
        reference.force(q, exc.x_limit, 0.0) + p.f_f), exc
    assert p.c_e >= 0.9 * _critical_load(p, lam) * (1 - 1e-6), (p.c_e, _critical_load(p, lam))
    assert "lower c_e" in str(exc)


# -- simulate against the closed form ------------------------------------------------------
@settings(max_examples=examples(1.5))
@given(data=st.data())
def test_simulate_equals_closed_form_or_says_why_not(data):
    p = data.draw(engines())
    for _ in range(3):
        lam = data.draw(lams(p), label="lam")
        try:
            s = le.simulate(p, lam)
        except IntegrationError as exc:
            check_head_claim(p, lam, exc)
            continue
        assert s.moves == reference.moves(p, lam)
        x_ref = reference.x_max(p, lam)
        assert abs(s.x_max - x_ref) <= X_TOL, (lam, s.x_max, x_ref)
        if not s.moves:
            assert s.x_max == p.x0 and s.dx_max_dlam == 0.0
            continue
        # Not reported as reaching the head, so it must not lie within that of x_m.
        assert p.x_m - x_ref > HEAD_GAP * p.x_m * 0.99
        d_ref = reference.dx_max_dlam(p, lam)
        assert abs(s.dx_max_dlam - d_ref) <= D_RTOL * abs(d_ref), (lam, s.dx_max_dlam, d_ref)
        assert s.t[0] == 0 and s.x[0] == p.x0 and s.x[-1] == s.x_max and s.v[-1] == 0


@settings(max_examples=examples(1.0))
@given(data=st.data())
def test_x_max_falls_strictly_with_lam(data):
    p = data.draw(engines())
    a, b = sorted(data.draw(st.lists(lams(p), min_size=2, max_size=2, unique=True)))
    # Where the closed form itself moves by more than simulate's error.
    assume(reference.moves(p, b))
    assume(closed_form_gap(p, a) > HEAD_GAP * p.x_m * 1.01)
    assume(reference.x_max(p, a) - reference.x_max(p, b) > 1e-11)
    sa, sb = le.simulate(p, a), le.simulate(p, b)
    assert sa.x_max > sb.x_max, (a, b, sa.x_max, sb.x_max)
    assert sa.dx_max_dlam < 0 and sb.dx_max_dlam < 0


# -- energy balance of a loaded stroke -----------------------------------------------------
@settings(max_examples=examples(1.0))
@given(data=st.data())
def test_energy_balance_with_load_and_friction(data):
    p = data.draw(engines(load=True, friction="positive"))
    lam = data.draw(lams(p), label="lam")
    q = p.replace(c_e=0.0)                      # the position forces' closed-form work
    assume(reference.moves(q, lam))             # at rest the load does not act
    try:
        s = le.simulate(p, lam)
    except IntegrationError as exc:
        if exc.reaches_head:
            # The load only takes energy out: the load-free stroke gets there too.
            check_head_claim(q, lam, exc)
        else:
            check_creep_claim(p, lam, exc)
        return
    assert s.moves and s.energy_out > 0
    w = reference.work_terms(q, s.x_max)
    w_gas = w["left"] + w["heat"] - lam ** 2 * w["kick"]
    scale = w["left"] + w["heat"]
    # At the turning point (v = 0): all the gas work went to friction and the load.
    assert abs(w_gas - w["friction"] - s.energy_out) <= 1e-9 * scale, \
        (w_gas, w["friction"], s.energy_out)
    # Along the trajectory, with the load's energy by quadrature of c_e v^2 on
    # the returned points: only as good as they resolve the motion (a start
    # near the left head accelerates within one grid step), so within four times
    # the spline and trapezoid quadratures' largest difference so far, plus 1e-7.
    t, x, v = s.t, s.x, s.v
    assert np.all(np.diff(t) > 0) and np.all(v >= 0)
    power = p.c_e * v ** 2
    e_load = CubicSpline(t, power).antiderivative()(t)
    e_trap = np.concatenate(([0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))))
    quad_err = 4.0 * np.maximum.accumulate(np.abs(e_load - e_trap)) + 1e-7 * scale
    wt = reference.work_terms(q, x)
    kinetic = 0.5 * p.m_s * v ** 2
    balance = kinetic - (wt["left"] + wt["heat"] - lam ** 2 * wt["kick"]) + wt["friction"] + e_load
    assert np.all(np.abs(balance) <= quad_err), np.max(np.abs(balance) / quad_err)
    assert abs(e_load[-1] - s.energy_out) <= quad_err[-1]


# -- every solver method -------------------------------------------------------------------
def _check_solve(p, method, lam0, tol):
    r = le.solve(p, method, lam0=lam0, tol=tol)
    lam_star = reference.lam_star(p)
    if not r.converged:
        # Never silent: a cause, and the message says why and what to try.
        assert r.cause is not Cause.CONVERGED and r.cause in set(Cause)
        assert r.message.startswith("not converged: ") and len(r.message) > 30, r.message
        return r
    # Converged means right: the closed form at the returned lam meets tol,
    # and lam is the closed-form root to within tol / |dx_max/dlam|.
    assert p.lam_min <= r.lam <= p.lam_max
    assert abs(reference.x_max(p, r.lam) - p.x_s) <= tol + 1e-11, (r.lam, lam_star)
    slope = abs(reference.dx_max_dlam(p, lam_star))
    assert abs(r.lam - lam_star) <= 1.5 * (tol + 1e-11) / slope + 1e-12 * lam_star, \
        (r.lam, lam_star, r.message)
    return r


@pytest.mark.parametrize("method", le.METHODS)
@settings(max_examples=examples(0.2))
@given(data=st.data())
def test_solver_right_or_not_converged(method, data):
    p = data.draw(engines())
    lam0 = data.draw(lams(p), label="lam0")
    r = _check_solve(p, method, lam0, tol=1e-10)
    note(f"{method}: converged = {r.converged}, {r.message}")


@pytest.mark.slow
@pytest.mark.parametrize("method", le.METHODS)
@settings(max_examples=examples(0.5))
@given(data=st.data())
def test_solver_right_or_not_converged_default_tol(method, data):
    """The heavier variant: the default tol = 1e-12 m, wider starts (every method)."""
    p = data.draw(engines())
    lam0 = data.draw(lams(p), label="lam0")
    _check_solve(p, method, lam0, tol=1e-12)
