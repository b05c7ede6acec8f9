"""Design optimization: IPOPT (exact first derivatives) against the SciPy SLSQP
baseline (finite differences) on two cycle problems, each optimum checked against
an independent condition; bad input; infeasibility; the CLI."""
import json

import pytest
from scipy.optimize import brentq

import linear_engine as le
from linear_engine.cli import main

P = le.EngineParams.from_preset("paper-eq3")
# Problem 1: the example; p_peak_l and m_s's lower bound bind.
PROBLEM_1 = dict(maximize="power", vary={"x_m": (0.024, 0.05), "m_s": (1.0, 5.0)},
                 constraints={"p_peak_l": ("<=", 1e7)})
# Problem 2: heat and clearance; p_peak_l and q_in's upper bound bind.
PROBLEM_2 = dict(maximize="power", vary={"x_m": (0.024, 0.05), "q_in": (10.0, 40.0)},
                 constraints={"p_peak_l": ("<=", 4e6)})


def _p_peak_l(p, x_m, q_in):
    """Combustion pressure at x_L = -x_s after the heat release, closed form, Pa."""
    x_l = -p.x_s
    return p.p_l * ((x_m + p.p_l_at) / (x_m + x_l)) ** p.n + \
        q_in * (p.n - 1) / (p.area * (x_m + x_l))


@pytest.fixture(scope="module")
def solved():
    out = {}
    for name, prob in (("1", PROBLEM_1), ("2", PROBLEM_2)):
        out[name] = {m: le.optimize(P, method=m, **prob) for m in ("ipopt", "slsqp")}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["1", "2"])
def test_ipopt_and_slsqp_agree(solved, name):
    ip, sq = solved[name]["ipopt"], solved[name]["slsqp"]
    assert ip.converged and sq.converged, (ip.message, sq.message)
    assert ip.objective == pytest.approx(sq.objective, rel=1e-7)
    for k in ip.varied:
        assert ip.varied[k] == pytest.approx(sq.varied[k], rel=1e-4)
    assert set(ip.binding) == set(sq.binding)
    # the re-check: the optimal design's cycle solved afresh holds the stroke
    assert ip.check.converged and max(abs(r) for r in ip.check.residual) <= 1e-10
    assert ip.outputs["power"] == ip.objective
    assert ip.n_sim > 0 and ip.iterations > 0 and ip.time_s > 0


@pytest.mark.slow
def test_problem_1_optimum(solved):
    """p_peak_l binds: x_m is the root of the closed-form peak pressure at the bound;
    the mass at its lower bound with d power / d m_s = -power / (2 m_s) (the cycle's
    time scales as sqrt(m_s) at fixed turning points)."""
    r = solved["1"]["ipopt"]
    assert "p_peak_l<=1e+07" in r.binding and "m_s>=1" in r.binding
    x_m = brentq(lambda x: _p_peak_l(P, x, P.q_in) - 1e7, P.x_s * 1.0001, 0.05, xtol=1e-15)
    assert r.varied["x_m"] == pytest.approx(x_m, rel=1e-9)
    assert r.varied["m_s"] == pytest.approx(1.0, rel=1e-9)
    assert r.multipliers["m_s>=1"] == pytest.approx(-r.objective / 2, rel=1e-6)
    # the design at the optimum, solved by the cycle's independent SciPy baseline
    q = P.replace(x_m=r.varied["x_m"], m_s=1.0)
    c = le.solve_cycle(q, method="scipy")
    assert c.power == pytest.approx(r.objective, rel=1e-7)


@pytest.mark.slow
def test_problem_2_multiplier_by_reoptimizing(solved):
    """d power / d (bound of p_peak_l) against re-optimizations at the bound +- 1%."""
    r = solved["2"]["ipopt"]
    assert "p_peak_l<=4e+06" in r.binding and "q_in<=40" in r.binding
    x_m = brentq(lambda x: _p_peak_l(P, x, 40.0) - 4e6, P.x_s * 1.0001, 0.05, xtol=1e-15)
    assert r.varied["x_m"] == pytest.approx(x_m, rel=1e-9)
    b, h = 4e6, 4e4
    f = [le.optimize(P, maximize="power", vary=PROBLEM_2["vary"],
                     constraints={"p_peak_l": ("<=", v)}).objective for v in (b + h, b - h)]
    fd = (f[0] - f[1]) / (2 * h)
    assert r.multipliers["p_peak_l<=4e+06"] == pytest.approx(fd, rel=1e-3)


@pytest.mark.slow
def test_durations_formulation_lands_on_the_same_optimum(solved):
    r = le.optimize(P, formulation="durations", **PROBLEM_1)
    ref = solved["1"]["ipopt"]
    assert r.converged, r.message
    assert r.objective == pytest.approx(ref.objective, rel=1e-7)
    assert r.varied["x_m"] == pytest.approx(ref.varied["x_m"], rel=1e-6)


@pytest.mark.slow
def test_stroke_problem():
    """The stroke: x_max = x_s at the optimum (re-checked by solve), and the same optimum
    from SLSQP."""
    p = P.replace(c_e=20.0)
    kw = dict(maximize="power", problem="stroke", vary={"m_s": (1.0, 3.0), "b_l": (0.04, 0.06)},
              constraints={"t_turn": (">=", 0.009)})
    a, b = le.optimize(p, **kw), le.optimize(p, method="slsqp", **kw)
    assert a.converged and b.converged, (a.message, b.message)
    assert abs(a.check.x_max - p.x_s) <= 1e-10
    assert a.objective == pytest.approx(b.objective, rel=1e-7)
    assert a.free is None and a.optimum["c_e"] == 20.0


def test_infeasible_constraints_are_reported():
    r = le.optimize(P, maximize="power", vary={"x_m": (0.024, 0.05)},
                    constraints={"p_peak_l": ("<=", 1e5)})
    assert not r.converged
    assert r.cause == "no_periodic_orbit" and "meets the constraints" in r.message


@pytest.mark.parametrize("kw, what", [
    (dict(maximize="pow"), "objective"),
    (dict(maximize="power", minimize="power"), "maximize"),
    (dict(), "maximize"),
    (dict(maximize="power", vary={"x_m": (0.05, 0.024)}), "empty"),
    (dict(maximize="power", vary={"bore": (1, 2)}), "unknown key"),
    (dict(maximize="power", vary={"c_e": (1, 2)}), "both free and varied"),
    (dict(maximize="power", vary={"x_m": (0.01, 0.05)}), "rule"),
    (dict(maximize="power", vary={"m_s": (3, 5)}), "inside the bounds"),
    (dict(maximize="power", vary={"m_s": (1, 5)}, start={"m_s": 9.0}), "inside the bounds"),
    (dict(maximize="power", vary={"m_s": (1, 5)}, constraints={"mu": ("<=", 1)}), "output"),
    (dict(maximize="power", vary={"m_s": (1, 5)}, constraints={"v_peak": ("<", 1)}), "op"),
    (dict(maximize="power", vary={"m_s": (1, 5)}, method="newton"), "method"),
    (dict(maximize="power", vary={"m_s": (1, 5)}, free="lam"), "lam"),
])
def test_bad_input(kw, what):
    kw.setdefault("vary", {"x_m": (0.024, 0.05)})
    with pytest.raises(le.ParameterError, match=what):
        le.optimize(P, **kw)


def test_cli(tmp_path, capsys):
    args = ["optimize", "--maximize", "power", "--vary", "x_m=0.024:0.05", "--vary", "m_s=1:5",
            "--constraint", "p_peak_l<=1e7"]
    assert main(args + ["--json", "--plot", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["converged"] and "p_peak_l<=1e+07" in doc["binding"]
    assert sorted(f.name for f in tmp_path.iterdir()) == ["cycle.png", "history.png"]
    assert main(args) == 0
    assert "binding" in capsys.readouterr().out
    for bad in (["--vary", "x_m=0.05:0.024"], ["--vary", "c_e=1:2"], ["--vary", "x_m=1"],
                ["--constraint", "p_peak_l<1e7", "--vary", "x_m=0.024:0.05"]):
        assert main(["optimize", "--maximize", "power"] + bad) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("linear-engine: error:")
    assert main(["optimize", "--maximize", "power", "--vary", "x_m=0.024:0.05",
                 "--constraint", "p_peak_l<=1e5"]) == 1
