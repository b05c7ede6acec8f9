"""The derivative-based methods (ipopt, shooting, newton with both backends)
against the closed-form root, against each other, and on their failure causes."""
import pytest

import linear_engine as le
from linear_engine.results import Cause
from linear_engine import reference
from linear_engine.solvers import shooting

EQ3 = le.EngineParams.from_preset("paper-eq3")
BDC = le.EngineParams.from_preset("paper-bdc")
CASES = {
    "paper-eq3": EQ3,
    "paper-bdc": BDC,                   # p_l_at = +x_s: not symmetric
    "x0=0": EQ3.replace(x0=0.0),        # lam0 = 2 lies on its flat branch (lam_f = 1.04)
    "x_s!=-x0": EQ3.replace(x0=-0.015, x_s=0.02, p_r_at=0.005, q_in=12.0),
}
METHODS = {
    "ipopt": ("ipopt", {}),
    "shooting": ("shooting", {}),
    "newton-own": ("newton", {"backend": "own"}),
    "newton-casadi": ("newton", {"backend": "casadi"}),
}
LAM0 = (1.0, 2.0)


def _params():
    for m in METHODS:
        for c in CASES:
            for lam0 in LAM0:
                yield pytest.param(m, c, lam0, id=f"{m}-{c}-{lam0}")


@pytest.mark.parametrize("mname, case, lam0", list(_params()))
def test_root_matches_closed_form(mname, case, lam0):
    method, kw = METHODS[mname]
    p = CASES[case]
    r = le.solve(p, method, lam0, **kw)
    assert r.converged, r.message
    assert abs(r.lam - reference.lam_star(p)) <= 1e-9
    assert abs(r.residual) <= r.tol == 1e-12
    assert r.history and r.n_sim >= 1 and r.iterations >= 1


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("lam0", LAM0)
def test_newton_own_needs_at_most_5_strokes(case, lam0):
    r = le.solve(CASES[case], "newton", lam0, tol=1e-10)
    assert r.converged and r.n_sim <= 5, (r.n_sim, r.message)


@pytest.mark.parametrize("case", CASES)
def test_ipopt_and_shooting_agree_with_newton(case):
    p = CASES[case]
    ref = le.solve(p, "newton", 1.0)
    assert ref.converged
    for method in ("ipopt", "shooting"):
        for lam0 in LAM0:
            r = le.solve(p, method, lam0)
            assert r.converged and abs(r.lam - ref.lam) <= 1e-9, (method, lam0, r.message)


def test_ipopt_reports_its_iterations_and_strokes():
    r = le.solve(EQ3, "ipopt", 2.0)
    assert r.converged
    assert r.info["ipopt_status"] == "Solve_Succeeded"
    assert r.iterations == r.info["ipopt_iter_count"] >= 1
    # history: every stroke integrated during the solve (the re-check is cached)
    # plus the re-check at tighter tolerances that a tol of 1e-12 m needs
    assert len(r.history) == r.n_sim - r.info["n_check"]
    assert r.history[0].lam == 2.0
    assert any(h.lam == r.lam for h in r.history)
    assert all(h.step is not None for h in r.history[:-1])


def test_ipopt_max_iter_1_fails_with_a_message():
    r = le.solve(EQ3, "ipopt", 2.0, max_iter=1)
    assert not r.converged and r.cause is Cause.MAX_ITERATIONS
    assert "IPOPT returned Maximum_Iterations_Exceeded" in r.message
    assert "try more iterations (max_iter)" in r.message
    assert r.info["ipopt_status"] == "Maximum_Iterations_Exceeded"


def test_ipopt_names_a_failed_stroke():
    r = le.solve(EQ3, "ipopt", 1.0, sim_options=le.SimOptions(max_num_steps=30))
    assert not r.converged and r.cause is Cause.INTEGRATOR_FAILURE
    assert "first stroke error" in r.message and "CV_TOO_MUCH_WORK" in r.message


@pytest.mark.parametrize("mname", [*METHODS, "shooting-kinsol"])
@pytest.mark.parametrize("lam0", [0.5, 1.0])
def test_root_outside_bounds(mname, lam0):
    method, kw = METHODS.get(mname, ("shooting", {"backend": "casadi", "plugin": "kinsol"}))
    r = le.solve(EQ3.replace(lam_max=1.0), method, lam0, **kw)
    assert not r.converged and r.cause is Cause.ROOT_OUTSIDE_BOUNDS
    assert "raise lam_max" in r.message


def test_shooting_counts_and_time():
    r = le.solve(BDC, "shooting", 1.0)
    assert r.converged
    n_shoot = r.info["n_shooting_integrations"]
    # one stroke for T_guess at lam0, one for the first-turn check (reused by
    # the re-check), those of restarts of T, and the shooting's own integrations
    assert r.n_sim == n_shoot + 2 + r.info["n_restart_strokes"] + r.info["n_check"]
    assert len(r.history) == n_shoot and r.history[0].lam == 1.0
    assert r.iterations in (len(r.history) - 1, len(r.history) - 2)   # + the final residual check
    assert r.info["T"] == pytest.approx(reference.t_turn(BDC, r.lam), rel=1e-6)
    assert r.info["T_guess"] == pytest.approx(reference.t_turn(BDC, 1.0), rel=1e-8)


@pytest.mark.parametrize("p", [EQ3, BDC], ids=["paper-eq3", "paper-bdc"])
@pytest.mark.parametrize("lam0", LAM0)
def test_shooting_kinsol(p, lam0):
    r = le.solve(p, "shooting", lam0, backend="casadi", plugin="kinsol")
    assert r.converged and abs(r.lam - reference.lam_star(p)) <= 1e-9, r.message


@pytest.mark.parametrize("lam0", [2.83, 3.9123539232053424, 0.25, 0.3063439065108514])
def test_shooting_keeps_lam_inside_the_bounds(lam0):
    # Issue 11 item 2: from these starts the unbounded Newton step went to
    # lam = 0.0052 or below 0 (CV_TOO_MUCH_WORK), or spent max_iter near lam_min.
    r = le.solve(EQ3, "shooting", lam0)
    assert r.converged and abs(r.lam - reference.lam_star(EQ3)) <= 1e-9, r.message
    assert all(EQ3.lam_min <= h.lam <= EQ3.lam_max for h in r.history)


def test_ipopt_does_not_step_onto_the_flat_branch():
    # Issue 11 item 4: from lam0 = 1 (a stroke near the head, slope ~0) the first
    # step went past the flat branch's edge lam_f = 2.54 (dx_max/dlam = 0 there) and
    # IPOPT crept back until Maximum_Iterations_Exceeded at lam = 2.63; root 1.889.
    p = EQ3.replace(b_l=0.03926183718537206, p_l=448250.47056104353, p_r=67528.22113135897,
                    q_in=48.014819481325006, x_s=0.018838974669477412, n=1.1992958045550177,
                    x_m=0.041324205686728156, m_s=13.221158138424098,
                    x0=-0.00034191229211865196, p_l_at=-0.0173126285330535,
                    p_r_at=0.001887577420650927)
    r = le.solve(p, "ipopt", 1.0)
    assert r.converged and abs(r.lam - reference.lam_star(p)) <= 1e-9, r.message
    assert r.info["ubx"] < p.lam_max and not reference.moves(p, r.info["ubx"] * (1 + 1e-9))


def test_shooting_from_the_flat_branch_starts_off_it():
    p = CASES["x0=0"]
    assert not reference.moves(p, 2.0)
    r = le.solve(p, "shooting", 2.0)
    assert r.converged and r.info["lam_start"] < 2.0 and reference.moves(p, r.info["lam_start"])


def test_shooting_detects_a_later_turning_point(monkeypatch):
    # A stroke-time guess of three strokes leads Newton to the third turning
    # point; with a generator load that is a wrong lam.
    orig = shooting._t_guess
    monkeypatch.setattr(shooting, "_t_guess", lambda prob, lam: 3.0 * orig(prob, lam))
    r = le.solve(EQ3.replace(c_e=5.0), "shooting", 1.0)
    assert not r.converged and r.cause is Cause.SOLVER_FAILURE
    assert "shooting converged to a later turning point" in r.message
    assert "try lam0 nearer the root" in r.message
    assert r.info["T"] > 2.5 * r.t_turn


@pytest.mark.parametrize("method, kw, key", [
    ("ipopt", {"max_iter": 0}, "max_iter"),
    ("ipopt", {"print_level": 13}, "print_level"),
    ("ipopt", {"tol": -1.0}, "tol"),
    ("shooting", {"plugin": "fast"}, "plugin"),
    ("shooting", {"max_iter": 1.5}, "max_iter"),
])
def test_bad_options_name_the_key(method, kw, key):
    with pytest.raises(le.ParameterError) as e:
        le.solve(EQ3, method, 1.0, **kw)
    assert e.value.key == key


@pytest.mark.parametrize("method, kw", [
    ("ipopt", {}), ("ipopt", {"max_iter": 1}), ("shooting", {}), ("shooting", {"max_iter": 1}),
])
def test_silent_by_default(capfd, method, kw):
    le.solve(BDC, method, 2.0, **kw)
    out, err = capfd.readouterr()
    assert out == "" and err == ""

