"""The solver-study collection: its data, its tags, and that every reference reproduces."""
import math

import pytest

import linear_engine as le
from linear_engine import collection, reference

ALL = collection.cases()


def test_collection_has_forty_named_cases():
    assert len(ALL) >= 40
    names = [c.name for c in ALL]
    assert len(set(names)) == len(names)
    for c in ALL:
        assert c.description and c.tags
        assert set(c.tags) <= set(collection.TAGS)
        assert c.params == le.EngineParams.from_dict(c.overrides, base=c.base)
        assert c.params.lam_min < c.lam_star < c.params.lam_max


def test_every_tag_is_used_and_filters():
    for tag in collection.TAGS:
        sub = collection.cases(tag)
        assert sub, tag
        assert all(tag in c.tags for c in sub)
    assert len(collection.cases("load")) + len(collection.cases("no-load")) == len(ALL)


def test_bad_tag_is_a_parameter_error():
    with pytest.raises(le.ParameterError, match="tag"):
        collection.cases("no-such-tag")


@pytest.mark.parametrize("case", ALL, ids=lambda c: c.name)
def test_tags_follow_their_rules(case):
    p, t = case.params, set(case.tags)
    assert ("symmetric" in t) == (p.x0 == -p.x_s and p.p_r_at == -p.x_s)
    assert ("non-symmetric" in t) != ("symmetric" in t)
    assert ("load" in t) == (p.c_e > 0) and ("no-load" in t) == (p.c_e == 0)
    assert ("friction" in t) == (p.f_f > 0)
    assert ("bdc" in t) == (case.base == "paper-bdc")
    assert ("near-flat" in t) == (case.lam_star > 0.8 * collection.flat_edge_lam(p))
    assert ("near-head" in t) == (p.x0 + p.x_m < 0.02 * p.x_m)
    assert ("high-cr" in t) == ((p.x_m + p.x_s) / (p.x_m - p.x_s) >= 15)
    assert ("n-near-1" in t) == (p.n <= 1.05)
    assert ("heavy" in t) == (p.m_s >= 10) and ("light" in t) == (p.m_s <= 0.5)


CLOSED = [c for c in ALL if c.reference_method == "closed form"]
SCIPY = [c for c in ALL if c.reference_method == "scipy"]


@pytest.mark.parametrize("case", CLOSED, ids=lambda c: c.name)
def test_closed_form_reference_reproduces(case):
    assert case.params.c_e == 0
    assert abs(reference.lam_star(case.params) - case.lam_star) <= 1e-12
    # and it is a root: the closed-form turning point there is x_s
    assert reference.x_max(case.params, case.lam_star) == pytest.approx(case.params.x_s,
                                                                       abs=1e-13)


def _slow_if_heavy(c):
    # n near 1 with a load: DOP853 needs tens of seconds per solve
    heavy = "n-near-1" in c.tags or "near-head" in c.tags
    return pytest.param(c, id=c.name, marks=[pytest.mark.slow] if heavy else [])


@pytest.mark.parametrize("case", [_slow_if_heavy(c) for c in SCIPY])
def test_scipy_reference_reproduces(case):
    assert case.params.c_e > 0
    assert case.reference_tol <= 1e-10
    # the SciPy solve again (independent of CasADi), and newton on the CVODES strokes
    r = le.solve(case.params, "scipy", tol=1e-12, rtol=1e-13)
    assert r.converged, r.message
    assert abs(r.lam - case.lam_star) <= case.reference_tol
    n = le.solve(case.params, "newton", lam0=1.0, tol=1e-12)
    assert n.converged, n.message
    assert abs(n.lam - case.lam_star) <= case.reference_tol + 1e-10


def test_at_least_two_scipy_cases_run_fast():
    assert sum("n-near-1" not in c.tags and "near-head" not in c.tags for c in SCIPY) >= 2
    assert all(math.isfinite(c.lam_star) for c in SCIPY)
