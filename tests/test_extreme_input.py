"""Values whose strokes overflow double precision are bad input (issue 11, item 6):
a ParameterError naming key, value and rule (CLI: one line, exit 2), never a
traceback, also for a seeded random set of extreme values.
"""
from __future__ import annotations

import math
import random

import pytest

import linear_engine as le
from linear_engine import cli
from helpers import assert_one_error_line
from presets import EQ3

OVERFLOWS = [("b_l", 1e300), ("c_e", 1e160), ("x_m", 1e300), ("n", 450.0), ("p_l", 1e308),
             ("f_f", 1e160), ("m_s", 5e-324), ("m_s", 1e-310), ("n_r", 450.0), ("c_f", 1e160)]


@pytest.mark.parametrize("key, value", OVERFLOWS)
def test_overflowing_parameter_cli_exit_2(capsys, key, value):
    assert cli.main(["solve", "--set", f"{key}={value!r}"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert_one_error_line(err, f"{key} = {value!r}", "double precision")


@pytest.mark.parametrize("key, value", OVERFLOWS)
def test_overflowing_parameter_api(key, value):
    with pytest.raises(le.ParameterError) as e:
        le.solve(EQ3.replace(**{key: value}), "newton")
    assert e.value.key == key and e.value.value == value and "double precision" in e.value.rule


def test_overflowing_lam(capsys):
    assert cli.main(["simulate", "--lam", "1e160"]) == 2
    assert_one_error_line(capsys.readouterr().err, "lam = 1e+160", "double precision")
    with pytest.raises(le.ParameterError) as e:
        le.simulate(EQ3, 1e160)
    assert e.value.key == "lam"
    # A tiny lam does not overflow: it is a stroke into the head, exit 1.
    for load in ("0", "1.0000000001"):      # with a load: no rest point short of the head
        assert cli.main(["simulate", "--lam", "1e-160", "--set", f"c_e={load}"]) == 1
        assert_one_error_line(capsys.readouterr().err, "kickback head")


EXTREME = [1e-300, 1e-160, 1e-20, 1e20, 1e160, 1e300, -1e300, -1e-300, 450.0, 1.0000000001,
           5e-324, 0.0, -1.0, 1e308]


KEYS = le.EngineParams.keys()


def _cases(seed, n):
    """``n`` sets of one or two keys at extreme values, and a lam for simulate (None: solve)."""
    rng = random.Random(seed)
    for _ in range(n):
        items = {k: rng.choice(EXTREME) for k in rng.sample(KEYS, rng.choice([1, 2]))}
        yield items, rng.choice([None, 1.0, 4.0, 1e160, 1e-160])


@pytest.mark.parametrize("seed", [1, 2])
def test_random_extreme_values_never_a_traceback(capsys, seed):
    for items, lam in _cases(seed, 40):
        sets = [a for k, v in items.items() for a in ("--set", f"{k}={v!r}")]
        argv = (["solve"] if lam is None else ["simulate", "--lam", repr(lam)]) + sets
        code = cli.main(argv)
        out, err = capsys.readouterr()
        assert code in (0, 1, 2) and "Traceback" not in err, (argv, err)
        assert len(err.splitlines()) <= 1, (argv, err)
        # The API: a result, or a ParameterError; nothing else.
        try:
            p = EQ3.replace(**items)
            if lam is None:
                r = le.solve(p, "newton")
                assert r.converged == (r.cause is le.Cause.CONVERGED)
            else:
                le.simulate(p, lam)
        except le.ParameterError as exc:
            assert code == 2 and exc.key in (*items, "lam", "x0", "x_s", "lam_max", "lam_min",
                                             "x_m", "p_l_at", "p_r_at"), (argv, exc)
        except le.IntegrationError:
            assert code == 1 and lam is not None, argv


def test_extreme_values_that_still_integrate_are_accepted():
    # A translator of 1e-300 kg strokes in ~1e-152 s: still a normal double.
    r = le.solve(EQ3.replace(m_s=1e-300), "newton")
    assert r.converged and abs(r.lam - le.reference.lam_star(EQ3)) <= 1e-10


def test_sets_that_pass_at_lam_max_pass_below_it():
    # simulate skips check_finite_forces for lam <= lam_max (every EngineParams passed
    # it at lam_max, and none of its forces shrinks as lam grows): over extreme sets
    # that construct, the check passes at every lam from 1e-300 to lam_max.
    from linear_engine.params import check_finite_forces
    rng, n = random.Random(20261215), 0
    while n < 300:
        items = {k: rng.choice(EXTREME) for k in rng.sample(KEYS, rng.choice([1, 2]))}
        items["lam_max"] = rng.choice([1.0, 4.0, 1e20, 1e75, 1e149])
        try:
            p = EQ3.replace(**items)
        except le.ParameterError:
            continue
        n += 1
        for lam in (1e-300, 1e-20, 1.0, math.sqrt(p.lam_max), p.lam_max):
            if lam <= p.lam_max:
                check_finite_forces(p, lam)
    # and the check is not vacuous: beyond lam_max it can fail
    with pytest.raises(le.ParameterError):
        check_finite_forces(EQ3.replace(lam_max=1e149), 1e160)
