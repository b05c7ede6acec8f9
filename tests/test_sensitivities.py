"""Design sensitivities against finite differences of full solves.

Every derivative of ``le.sensitivity`` (implicit function theorem at the
solution) is checked against a Richardson-extrapolated central difference of
full solves (``le.solve`` / ``le.solve_cycle`` at tight tolerances; one-sided at
a key's bound): ``<= 1e-5`` relative where the derivative is nonzero and
``<= 1e-9`` scaled absolute (``|error| * key / output``) where it is zero.
"""
import math

import numpy as np
import pytest

import linear_engine as le
from linear_engine.cycle import cycle_outputs
from linear_engine.sensitivities import CYCLE_OUTPUTS, cycle_point, outputs_of

TIGHT = le.SimOptions(rtol=1e-14, atol=1e-16)
PRESETS = ("paper-eq3", "paper-bdc")
# Keys whose value is 0 on the presets and whose rule is ">= 0": one-sided, with a step
# from the forces' scale.
LOWER_BOUND = ("c_e", "f_f", "c_f", "q_in")


def _key_scale(p, key):
    """The key's value, or where that is 0 a size from the forces' scale."""
    v = p.resolved()[key]
    if v != 0:
        return abs(v)
    if key in ("c_e", "c_f"):
        return math.sqrt(p.m_s * p.area * p.p_l / p.x_m)
    if key in ("p_l_at", "p_r_at", "x0"):
        return p.x_m
    return p.area * p.p_l if key == "f_f" else 1.0


def _step(p, key):
    return (5e-4 if p.resolved()[key] != 0 else 1e-3) * _key_scale(p, key), p.resolved()[key]


def _fd(f, p, key):
    """Richardson-extrapolated central difference (one-sided at a lower bound 0)."""
    h, v = _step(p, key)
    if v == 0 and key in LOWER_BOUND:
        f0 = f(v)
        d = lambda h: (-3 * f0 + 4 * f(v + h) - f(v + 2 * h)) / (2 * h)
        return (4 * d(h) - d(2 * h)) / 3
    d = lambda h: (f(v + h) - f(v - h)) / (2 * h)
    return (4 * d(h) - d(2 * h)) / 3


def _check(S, p, fd, key, outs, out_scale):
    kv = _key_scale(p, key)
    for i, o in enumerate(outs):
        an, ref = S.derivative(o, key), fd[i]
        scaled = abs(an - ref) * kv / out_scale[o]
        if abs(ref) * kv / out_scale[o] > 1e-7:        # a nonzero derivative
            assert abs(an - ref) <= 1e-5 * abs(ref), (o, key, an, ref)
        else:
            assert scaled <= 1e-9, (o, key, an, ref, scaled)


@pytest.mark.slow
@pytest.mark.parametrize("preset", PRESETS)
def test_stroke_sensitivities_match_central_differences(preset):
    p = le.EngineParams.from_preset(preset)
    outs = ("lam", "t_turn", "energy_out")
    S = le.sensitivity(p, "stroke", outputs=outs, tol=1e-13, options=TIGHT)
    assert S.keys == le.EngineParams.keys()
    r0 = le.solve(p, tol=1e-13, sim_options=TIGHT)
    assert S.values["lam"] == r0.lam
    assert S.values["t_turn"] == pytest.approx(r0.t_turn, rel=1e-10)
    scale = {"lam": r0.lam, "t_turn": r0.t_turn, "energy_out": 1.0}    # energy_out is 0 (no load)

    for key in S.keys:
        def f(v):
            changes = {key: v}
            r = le.solve(p.replace(**changes), tol=1e-13, sim_options=TIGHT)
            assert r.converged, r.message
            return np.array([r.lam, r.t_turn, r.energy_out])
        _check(S, p, _fd(f, p, key), key, outs, scale)
    # the zero the issue names: without a load lam does not depend on the mass
    assert abs(S.derivative("lam", "m_s")) * p.m_s / r0.lam <= 1e-9
    assert abs(S.derivative("lam", "x0")) > 0


@pytest.mark.slow
@pytest.mark.parametrize("preset", PRESETS)
def test_cycle_sensitivities_match_central_differences(preset):
    p = le.EngineParams.from_preset(preset)
    outs = ("lam", "c_e", "frequency", "power", "efficiency", "p_peak_l", "t_return")
    S = le.sensitivity(p, "cycle", outputs=outs, tol=1e-13, options=TIGHT)
    assert "c_e" not in S.keys and len(S.keys) == len(le.EngineParams.keys()) - 1
    c0 = S.solution
    assert S.values["c_e"] == c0.free_value > 0        # the design's c_e
    scale = {o: abs(S.values[o]) for o in outs}

    for key in S.keys:
        def f(v):
            r = le.solve_cycle(p.replace(**{key: v}), tol=1e-13, options=TIGHT)
            assert r.converged, r.message
            return np.array([r.lam, r.free_value] + [getattr(r, o) for o in outs[2:]])
        _check(S, p, _fd(f, p, key), key, outs, scale)
    # with c_e the only loss, efficiency is the Otto efficiency of the stroke: no mass effect
    assert abs(S.derivative("efficiency", "m_s")) * p.m_s / S.values["efficiency"] <= 1e-9


def test_default_outputs_and_elasticity():
    p = le.EngineParams.from_preset("paper-eq3")
    S = le.sensitivity(p)
    assert S.outputs == ("lam", "t_turn")
    e = S.elasticity("lam", "x_m")
    assert e == pytest.approx(S.derivative("lam", "x_m") * p.x_m / S.values["lam"], rel=1e-15)
    assert math.isnan(S.elasticity("lam", "c_e"))        # c_e = 0: no relative change
    rows = S.table()
    assert len(rows) == 2 * len(S.keys)
    C = le.sensitivity(p, "cycle", keys=("x_m", "m_s"))
    assert C.outputs == ("lam", "c_e", "frequency", "power", "efficiency")
    assert C.keys == ("x_m", "m_s")
    d = C.to_dict()
    assert d["derivative"]["power"]["m_s"] == C.derivative("power", "m_s")


def test_cycle_point_values_are_the_cycles_outputs():
    """The differentiable outputs reproduce cycle_outputs (same formulas), and the peak
    speed (Newton on a = 0) bounds the trajectory's samples."""
    p = le.EngineParams.from_preset("paper-bdc")
    c = le.solve_cycle(p)
    pc = p.replace(c_e=c.free_value)
    pt = cycle_point(pc, c.lam, c.x_l, ("lam", "c_e", "x_l"), peaks=True)
    vals, _ = outputs_of("cycle", pt)
    ref = cycle_outputs(pc, pt.run)
    for o in CYCLE_OUTPUTS:
        tol = 1e-7 if o.startswith("v_peak") else 1e-14
        assert vals[o] == pytest.approx(ref[o], rel=tol, abs=1e-300), o
    assert vals["v_peak_power"] >= np.max(pt.run.v) - 1e-12


def test_peak_speed_derivative_matches_differences_of_the_cycle():
    """d v_peak / d theta at fixed (lam, keys, x_L) against central differences of
    cycle_point values (the peak found afresh each time)."""
    p = le.EngineParams.from_preset("paper-eq3").replace(c_e=20.0)
    lam, x_l = 0.98, -p.x_s
    dirs = ("lam", "c_e", "m_s", "x_l")
    pt = cycle_point(p, lam, x_l, dirs, options=TIGHT, peaks=True)
    for j, d in enumerate(dirs):
        def f(h):
            q, l, x = p, lam, x_l
            if d == "lam":
                l = lam + h
            elif d == "x_l":
                x = x_l + h
            else:
                q = p.replace(**{d: getattr(p, d) + h})
            r = cycle_point(q, l, x, (), options=TIGHT, peaks=True)
            return np.array([r.y["v_peak_power"], r.y["v_peak_return"]])
        h = 1e-4 * (abs(pt.theta[d]) if d != "x_l" else p.x_m)
        fd = (f(h) - f(-h)) / (2 * h)
        assert pt.dy["v_peak_power"][j] == pytest.approx(fd[0], rel=1e-5)
        assert pt.dy["v_peak_return"][j] == pytest.approx(fd[1], rel=1e-5)


def test_bad_input():
    p = le.EngineParams.from_preset("paper-eq3")
    with pytest.raises(le.ParameterError, match="problem"):
        le.sensitivity(p, "orbit")
    with pytest.raises(le.ParameterError, match="outputs"):
        le.sensitivity(p, "stroke", outputs=("mu",))
    with pytest.raises(le.ParameterError, match="keys"):
        le.sensitivity(p, "cycle", keys=("c_e",))       # the free key is an output
    with pytest.raises(le.ParameterError, match="keys"):
        le.sensitivity(p, "stroke", keys=("bore",))
    S = le.sensitivity(p, keys=("x_m",))
    with pytest.raises(le.ParameterError):
        S.derivative("lam", "m_s")


def test_cli(tmp_path, capsys):
    import json

    from linear_engine.cli import main
    assert main(["sensitivity", "--problem", "cycle", "--json", "--plot", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    p = le.EngineParams.from_preset("paper-eq3")
    S = le.sensitivity(p, "cycle")
    assert doc["derivative"]["power"]["x_m"] == pytest.approx(S.derivative("power", "x_m"),
                                                              rel=1e-12)
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted(
        f"tornado_{o}.png" for o in S.outputs)
    assert main(["sensitivity", "--preset", "paper-bdc"]) == 0
    out = capsys.readouterr().out
    assert "lam = 1.461" in out and "elasticity" in out
    assert main(["sensitivity", "--outputs", "lam,mu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mu" in err
    assert main(["sensitivity", "--problem", "orbit"]) == 2
    # a design whose solve does not converge (no load can hold this stroke): exit 1
    assert main(["sensitivity", "--problem", "cycle", "--set", "q_in=0.001",
                 "--set", "c_f=200"]) == 1
    assert "did not converge" in capsys.readouterr().err
