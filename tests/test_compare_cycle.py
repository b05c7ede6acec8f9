"""Every cycle design method side by side: ``le.compare_cycle`` and
``linear-engine compare --problem cycle``.

The methods agree with each other, each answer is periodic when integrated
here with SciPy (events, the model written out in this file), its energy
invariant holds, and where a closed form exists (``f_f`` or ``q_in`` free,
no velocity-proportional load) the methods agree with it.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from helpers import assert_one_error_line
from scipy.integrate import solve_ivp
from sweeps_helpers import files_under, run

import linear_engine as le
from linear_engine.cycle_comparison import (CycleComparison, closed_form_design,
                                            compare_cycle, invariant_error)
from presets import EQ3, BDC

LOSSY = EQ3.replace(f_f=20.0, c_f=2.0)
TARGETS = {"x_l": -0.02, "x_r": 0.021}
REL = 1e-9


# -- an independent cycle: SciPy events on the model as docs/cycle.md writes it --------
def scipy_cycle(p, lam, x_l):
    """``(x_R, x_L', integral c_e v^2 dt)`` of one cycle from rest at ``x_l``."""
    A = math.pi * p.b_l ** 2 / 4
    x_mr = p.x_m if p.x_mr is None else p.x_mr
    n_r = p.n if p.n_r is None else p.n_r

    def gas(x):
        return (A * p.p_l * ((p.x_m + p.p_l_at) / (p.x_m + x)) ** p.n
                - lam ** 2 * A * p.p_r * ((x_mr - p.p_r_at) / (x_mr - x)) ** n_r)

    def rhs(sign, heat):
        def f(t, y):
            h = p.q_in * (p.n - 1) * (p.x_m + x_l) ** (p.n - 1) / (p.x_m + y[0]) ** p.n
            force = gas(y[0]) + (h if heat else 0.0) - sign * p.f_f - (p.c_e + p.c_f) * y[1]
            return [y[1], force / p.m_s, p.c_e * y[1] ** 2]
        return f

    def turn(f, x0, sign):
        ev = lambda t, y: y[1]
        ev.terminal, ev.direction = True, -sign
        r = solve_ivp(f, (0.0, 1.0), [x0, 0.0, 0.0], method="DOP853", rtol=1e-13,
                      atol=1e-16, events=ev)
        assert r.status == 1
        return r.y_events[0][0][0], r.y_events[0][0][2]
    x_r, e1 = turn(rhs(+1, True), x_l, +1)
    x_n, e2 = turn(rhs(-1, False), x_r, -1)
    return x_r, x_n, e1 + e2


def check_against_scipy(p, r, x_l, x_r):
    q = p.replace(**{r.free: r.free_value})
    xr, xn, e_e = scipy_cycle(q, r.lam, x_l)
    # tol is 1e-12 m; the SciPy cycle's own error is far below 1e-10 m.
    assert abs(xr - x_r) <= 1e-10 and abs(xn - x_l) <= 1e-10, (r.method, xr - x_r, xn - x_l)
    assert abs(r.energy_out / e_e - 1) <= 1e-8, r.method


@pytest.mark.parametrize("p, free, targets", [
    (BDC, "c_e", {}),
    (LOSSY, "c_e", TARGETS),
    (BDC.replace(c_e=19.0), "q_in", {}),
], ids=["paper-bdc c_e", "non-symmetric, friction", "q_in free"])
def test_methods_agree_and_are_periodic(p, free, targets):
    c = compare_cycle(p, free=free, **targets)
    assert isinstance(c, CycleComparison) and c.all_converged
    assert [r.method for r in c.results] == list(le.CYCLE_METHODS)
    assert c.spread[0] <= REL and c.spread[1] <= REL
    x_l, x_r = targets.get("x_l", -p.x_s), targets.get("x_r", p.x_s)
    assert (c.x_l, c.x_r) == (x_l, x_r)
    for r in c.results:
        assert r.free == free and abs(c.invariant_error(r)) <= REL, r.method
        check_against_scipy(p, r, x_l, x_r)
    assert not c.has_reference and all(math.isnan(e) for e in c.errors(c.results[0]))


@pytest.mark.parametrize("p, free", [(BDC, "f_f"), (EQ3, "f_f"), (BDC.replace(f_f=30.0), "q_in")])
def test_closed_form_reference(p, free):
    c = compare_cycle(p, free=free)
    assert c.has_reference and c.all_converged
    ref = closed_form_design(p, free, -p.x_s, p.x_s)
    assert ref == (c.lam_ref, c.free_ref)
    # Written out again here: the invariant with only Coulomb friction, then lam*.
    ratio = 1 - ((p.x_m - p.x_s) / (p.x_m + p.x_s)) ** (p.n - 1)
    value = p.q_in * ratio / (4 * p.x_s) if free == "f_f" else 4 * p.f_f * p.x_s / ratio
    assert c.free_ref == pytest.approx(value, rel=1e-14)
    assert c.lam_ref == le.reference.lam_star(p.replace(**{free: value}, x0=-p.x_s))
    for r in c.results:
        e_lam, e_val = c.errors(r)
        assert e_lam <= REL and e_val <= REL, (r.method, e_lam, e_val)
        assert abs(c.invariant_error(r)) <= REL


def test_no_closed_form_where_it_does_not_apply():
    assert closed_form_design(BDC, "c_e", -BDC.x_s, BDC.x_s) is None
    assert closed_form_design(BDC, "f_f", -0.02, BDC.x_s) is None       # another stroke
    assert closed_form_design(BDC.replace(c_f=1.0), "f_f", -BDC.x_s, BDC.x_s) is None
    assert closed_form_design(BDC, "q_in", -BDC.x_s, BDC.x_s) is None   # f_f = 0: q_in = 0


def test_invariant_error_can_fail():
    # A result whose energy is off by 1e-6 shows it (the check is not vacuous).
    import dataclasses
    r = le.solve_cycle(BDC)
    assert abs(invariant_error(BDC, r)) <= REL
    bad = dataclasses.replace(r, energy_out=r.energy_out * (1 + 1e-6))
    assert invariant_error(BDC, bad) == pytest.approx(1e-6, rel=1e-3)


def test_subset_options_and_to_dict():
    c = compare_cycle(BDC, methods=("newton", "scipy"), lam0=1.3, start=10.0,
                      method_options={"newton": {"max_iter": 30}})
    assert [r.method for r in c.results] == ["newton", "scipy"]
    assert all(r.lam0 == 1.3 and r.start == 10.0 for r in c.results)
    d = c.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["problem"] == "cycle" and d["reference"] is None and len(d["results"]) == 2
    assert all("t" not in row and row["invariant_error"] is not None for row in d["results"])


@pytest.mark.parametrize("kw, key", [
    ({"methods": ("newton", "newton")}, "methods"),
    ({"methods": ("march",)}, "methods"),
    ({"methods": "newton"}, "methods"),
    ({"method_options": {"scipy": {"max_iter": 3}}}, "max_iter"),
    ({"method_options": {"ipopt": {"max_iter": 3}}, "methods": ("newton",)}, "method_options"),
    ({"free": "x_s"}, "free"),
    ({"x_l": 0.01, "x_r": 0.0}, "x_l"),
])
def test_bad_input_api(kw, key):
    with pytest.raises(le.ParameterError) as exc:
        compare_cycle(BDC, **kw)
    assert exc.value.key == key


# -- the command line ----------------------------------------------------------------------
def test_cli_table(capsys, tmp_path):
    d = tmp_path / "fig"
    code, out, err = run(capsys, "compare", "--preset", "paper-bdc", "--problem", "cycle",
                         "--plot", d)
    assert code == 0 and err == "", err
    lines = out.splitlines()
    head = lines[1].split()
    assert head[:3] == ["method", "lam", "c_e"] and "|residual|" in head and "cause" in head
    for m in le.CYCLE_METHODS:
        row = next(line for line in lines if line.startswith(m + " "))
        assert row.rstrip().endswith("converged")
    assert "spread between the converged methods" in out
    assert os.listdir(d) == ["cycle_convergence.png"]
    assert f"convergence figure: {d / 'cycle_convergence.png'}" in out


def test_cli_reference_and_json(capsys):
    code, out, err = run(capsys, "compare", "--preset", "paper-bdc", "--problem", "cycle",
                         "--free", "f_f")
    assert code == 0 and "closed-form reference: lam* = " in out and "|f_f/f_f*-1|" in out
    code, out, err = run(capsys, "compare", "--preset", "paper-eq3", "--problem", "cycle",
                         "--set", "f_f=20", "--set", "c_f=2", "--x-l", "-0.02", "--x-r", "0.021",
                         "--json")
    doc = json.loads(out)
    assert code == 0 and doc["all_converged"] and doc["x_l"] == -0.02 and doc["x_r"] == 0.021
    c = compare_cycle(LOSSY, **TARGETS)
    for row, r in zip(doc["results"], c.results):
        assert row["method"] == r.method and abs(row["lam"] / r.lam - 1) <= REL


def test_cli_not_converged_exit_1(capsys):
    code, out, err = run(capsys, "compare", "--preset", "paper-bdc", "--problem", "cycle",
                         "--set", "lam_max=1.2")
    assert code == 1 and "Traceback" not in err
    assert "not converged (" in out


def test_stroke_compare_unchanged(capsys):
    code, out, err = run(capsys, "compare", "--preset", "paper-eq3", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["lam0"] == 1.0 and doc["lam_ref"] is not None


@pytest.mark.parametrize("extra, words", [
    (["--free", "bogus"], ["free", "bogus"]),
    (["--free", "p_r"], ["free", "p_r"]),
    (["--problem", "stroke", "--free", "c_e"], ["--free", "--problem cycle"]),
    (["--problem", "stroke", "--x-r", "0.01"], ["--x-r", "--problem cycle"]),
    (["--problem", "stroke", "--start", "3"], ["--start", "--problem cycle"]),
    (["--problem", "cyc"], ["--problem", "cyc", "stroke, cycle"]),
    (["--x-l", "0.02", "--x-r", "0.01"], ["x_l", "< x_r"]),
    (["--x-l", "-0.5"], ["x_l", "heads"]),
    (["--start", "0"], ["start", "> 0"]),
    (["--lam0", "9"], ["lam0", "lam_max"]),
    (["--tol", "-1"], ["tol"]),
    (["--sim", "bogus=1"], ["bogus"]),
])
def test_cli_bad_input_exit_2_nothing_created(capsys, tmp_path, extra, words):
    code, out, err = run(capsys, "compare", "--preset", "paper-bdc", "--problem", "cycle",
                         "--plot", tmp_path / "fig", *extra)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
    assert files_under(tmp_path) == []


def test_figure_without_reference(tmp_path):
    from linear_engine.plotting.cycle_convergence import cycle_convergence_figure
    c = compare_cycle(LOSSY, methods=("newton", "ipopt"), **TARGETS)
    path = cycle_convergence_figure(c, tmp_path / "c", "svg")
    assert path.suffix == ".svg" and np.char.find(path.read_text(), "ipopt") >= 0
