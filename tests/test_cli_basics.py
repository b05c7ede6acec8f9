"""The ``linear-engine`` command's basics: ``--version``, a bare call, where outputs may
go, options that contradict each other or the chosen mode, and honest messages."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from helpers import assert_one_error_line

import linear_engine as le
from linear_engine import cli, model
from presets import EQ3

COMMANDS = ("simulate", "solve", "compare", "sweep", "reproduce", "cycle", "sensitivity",
            "optimize", "optimal-load")
OPTIMIZE = ["optimize", "--maximize", "power", "--vary", "x_m=0.024:0.05"]


def run(capsys, *argv):
    """``main(argv)`` in-process: (exit code, stdout, stderr)."""
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def entries(folder: Path) -> list[str]:
    """Every file and folder under ``folder``, relative to it."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture
def no_computation(monkeypatch):
    """Every computation a command could start fails the test: the checks must come first."""
    from linear_engine import (comparison, cycle_comparison, cycle_solvers, optimal_control,
                               optimization, reproduction, sensitivities, stroke, study, sweeps)

    def boom(*args, **kwargs):
        raise AssertionError("computed before the command line was checked")
    for mod, name in ((stroke, "simulate"), (comparison, "compare"),
                      (cycle_comparison, "compare_cycle"), (study, "run_study"),
                      (sweeps, "sweep"), (reproduction, "reproduce"),
                      (cycle_solvers, "solve_cycle"), (cycle_solvers, "operating_point"),
                      (sensitivities, "sensitivity"), (optimization, "optimize"),
                      (optimal_control, "optimal_load")):
        monkeypatch.setattr(mod, name, boom)


# -- --version and a bare call ------------------------------------------------------------------
def test_version_prints_the_package_version(capsys):
    code, out, err = run(capsys, "--version")
    assert code == 0 and err == ""
    assert out == f"linear-engine {le.__version__}\n"


def test_bare_call_is_a_usage_error_listing_every_command(capsys):
    code, out, err = run(capsys)
    assert code == 2 and out == ""
    assert_one_error_line(err, "required", "COMMAND", "usage: linear-engine", "COMMAND --help",
                          "simulate: integrate one stroke at a given lam",
                          *(f"{name}: " for name in COMMANDS))
    helps = dict(cli.build_parser().commands)       # each with its one-line help
    assert tuple(helps) == COMMANDS
    for name, text in helps.items():
        assert f"{name}: {text}" in err


# -- outputs: the folder that is to hold one must exist ---------------------------------------
#: Every option that writes, of every command: (command line, the option, a file or a folder).
WRITERS = [
    (["simulate", "--lam", "1.04", "--plot", "{out}/stroke.png"], "--plot", "file"),
    (["compare", "--plot", "{out}/figs"], "--plot", "folder"),
    (["compare", "--problem", "cycle", "--plot", "{out}/figs"], "--plot", "folder"),
    (["compare", "--collection", "load", "--plot", "{out}/figs"], "--plot", "folder"),
    (["sweep", "--grid", "x_m=0.03,0.034", "--out", "{out}/map.csv"], "--out", "file"),
    (["sweep", "--grid", "x_m=0.03,0.034", "--out", "{tmp}/map.csv", "--plot", "{out}/maps"],
     "--plot", "folder"),
    (["reproduce", "--preset", "paper-eq3", "--out", "{out}/paper"], "--out", "folder"),
    (["cycle", "--plot", "{out}/figs"], "--plot", "folder"),
    (["cycle", "--operating-point", "--lam", "1.0", "--plot", "{out}/figs"], "--plot", "folder"),
    (["sensitivity", "--plot", "{out}/figs"], "--plot", "folder"),
    (OPTIMIZE + ["--plot", "{out}/figs"], "--plot", "folder"),
    (["optimal-load", "--u-max", "2000", "--plot", "{out}/figs"], "--plot", "folder"),
]


@pytest.mark.parametrize("argv, option, kind", WRITERS)
def test_an_output_in_a_missing_folder_is_refused(capsys, tmp_path, no_computation, argv,
                                                  option, kind):
    missing = tmp_path / "no" / "such"
    argv = [a.format(out=missing, tmp=tmp_path) for a in argv]
    value = argv[argv.index(option) + 1]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    # the file's folder, or the parent of the folder written into
    folder = missing if kind == "file" else Path(value).parent
    assert_one_error_line(err, f"{option} = {value!r}",
                          f"the folder {str(folder)!r} does not exist")
    assert entries(tmp_path) == []


def test_the_sweep_in_the_issue_is_refused(capsys, tmp_path):
    target = tmp_path / "nonexistent" / "dir" / "map.csv"
    code, out, err = run(capsys, "sweep", "--grid", "x_m=0.03,0.034", "--out", target,
                         "--workers", "1")
    assert code == 2 and out == ""
    assert_one_error_line(err, "--out", str(target),
                          f"the folder {str(target.parent)!r} does not exist")
    assert entries(tmp_path) == []


def test_a_bad_option_is_named_before_a_missing_output_folder(capsys, tmp_path):
    # sweep's own checks come first: the mistake reported is the one that was made
    code, out, err = run(capsys, "sweep", "--grid", "x_m=0.03,0.034", "--lam0", "9",
                         "--out", tmp_path / "new" / "map.csv")
    assert code == 2
    assert_one_error_line(err, "lam0", "lam_max")
    assert entries(tmp_path) == []


@pytest.mark.parametrize("argv", [
    ["cycle", "--free", "bore"],
    ["sensitivity", "--outputs", "lam,bogus"],
    OPTIMIZE + ["--constraint", "bogus<=1"],
    ["optimal-load", "--u-max", "2000", "--n-intervals", "6"],
])
def test_a_refused_command_leaves_no_plot_folder(capsys, tmp_path, argv):
    code, out, err = run(capsys, *argv, "--plot", tmp_path / "figs")
    assert code == 2, err
    assert entries(tmp_path) == []


def test_the_plot_folder_itself_is_still_created(capsys, tmp_path):
    code, out, err = run(capsys, "cycle", "--plot", tmp_path / "figs")
    assert code == 0, err
    assert entries(tmp_path) == ["figs", "figs/cycle.png"]


def test_check_output_rules(tmp_path):
    assert cli.check_output("--out", tmp_path / "a.csv", folder=False) == tmp_path / "a.csv"
    assert cli.check_output("--plot", tmp_path / "new", folder=True) == tmp_path / "new"
    with pytest.raises(le.ParameterError) as exc:
        cli.check_output("--plot", tmp_path / "a" / "b", folder=True)
    assert exc.value.key == "--plot" and exc.value.value == str(tmp_path / "a" / "b")
    assert "does not exist" in exc.value.rule and "'b'" in exc.value.rule
    (tmp_path / "f").write_text("x")
    with pytest.raises(le.ParameterError, match="writable folder"):     # the real cause
        cli.check_output("--out", tmp_path / "f" / "sub" / "a.csv", folder=False)
    assert entries(tmp_path) == ["f"]


# -- contradicting options ----------------------------------------------------------------
@pytest.mark.parametrize("argv, words", [
    (["sensitivity", "--problem", "stroke", "--free", "c_e"],
     ["--free = 'c_e'", "--problem cycle only", "--problem stroke"]),
    (["sensitivity", "--problem", "stroke", "--x-r", "0.01"],
     ["--x-r = '0.01'", "--problem cycle only", "x_s"]),
    (["sensitivity", "--problem", "stroke", "--x-l", "-0.01"],
     ["--x-l = '-0.01'", "--problem cycle only", "x0"]),
    (["sensitivity", "--x-r", "0.01"], ["--x-r", "--problem cycle only"]),   # stroke: default
    (OPTIMIZE + ["--problem", "stroke", "--free", "q_in"],
     ["--free = 'q_in'", "--problem cycle only", "--problem stroke"]),
    (OPTIMIZE + ["--problem", "stroke", "--x-l", "-0.01"], ["--x-l = '-0.01'", "--problem"]),
    (["cycle", "--format", "pdf"], ["--format = 'pdf'", "needs --plot"]),
    (["cycle", "--operating-point", "--lam", "0.98", "--free", "q_in"],
     ["--free = 'q_in'", "--operating-point"]),
    (["compare", "--format", "svg"], ["--format", "needs --plot"]),
    (["compare", "--problem", "cycle", "--format", "svg"], ["--format", "needs --plot"]),
    (["compare", "--collection", "load", "--format", "svg"], ["--format", "needs --plot"]),
    (["sweep", "--grid", "x_m=0.03,0.034", "--out", "{tmp}/a.csv", "--format", "pdf"],
     ["--format", "needs --plot"]),
    (["sensitivity", "--format", "pdf"], ["--format", "needs --plot"]),
    (OPTIMIZE + ["--format", "pdf"], ["--format", "needs --plot"]),
    (["optimal-load", "--u-max", "2000", "--format", "pdf"], ["--format", "needs --plot"]),
    (["compare", "--collection", "load", "--preset", "paper-bdc"],
     ["--collection = 'load'", "--preset"]),
    (["reproduce", "--out", "{tmp}/r", "--sim", "rtol=1e-13"], ["--sim", "reproduce"]),
    (["optimal-load", "--u-max", "2000", "--sim", "rtol=1e-13"], ["--sim", "optimal-load"]),
])
def test_an_option_the_mode_does_not_use_is_refused(capsys, tmp_path, no_computation, argv,
                                                    words):
    code, out, err = run(capsys, *[a.format(tmp=tmp_path) for a in argv])
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
    assert entries(tmp_path) == []


def test_reproduce_keeps_its_format_without_plot(capsys, tmp_path, no_computation):
    # reproduce always writes its figures: --format is not refused there (the run is)
    with pytest.raises(AssertionError, match="computed before"):
        cli.main(["reproduce", "--out", str(tmp_path / "r"), "--format", "svg"])


# -- messages that say what happened ----------------------------------------------------------
def test_a_stroke_target_is_reported_under_its_own_flag(capsys, no_computation):
    code, out, err = run(capsys, *OPTIMIZE, "--problem", "stroke", "--x-r", "0.01")
    assert code == 2
    assert_one_error_line(err, "--x-r = '0.01'", "--problem cycle only")
    assert "x_l" not in err


def test_a_piston_that_does_not_move_gets_one_consistent_advice(capsys):
    code, out, err = run(capsys, "simulate", "--lam", "100")
    assert code == 0 and err == ""
    moves = next(line for line in out.splitlines() if line.startswith("moves"))
    assert "lower lam" in moves and "raise lam" not in moves


def test_no_gain_is_printed_as_a_dash_not_nan(capsys):
    # below the least force that can hold the stroke: no cycle, reported without iterating
    c = le.solve_cycle(EQ3, free="c_e")
    u_max = 0.5 * c.energy_out / (4 * EQ3.x_s)
    code, out, err = run(capsys, "optimal-load", "--u-max", repr(u_max))
    assert code == 1
    gain = next(line for line in out.splitlines() if line.startswith("gain"))
    assert gain.split(":", 1)[1].strip() == "-" and "nan" not in gain


# -- the bound of the generator force ---------------------------------------------------------
def _largest_push(p, x_l):
    return float(model.area(p) * model.pressure_left(p, x_l)) + p.q_in * (p.n - 1) / (p.x_m + x_l)


@pytest.mark.parametrize("argv, key, value", [
    (["--u-max", "1e300"], "u_max", "1e+300"),
    (["--u-max", "2000", "--gains", "500,1e300"], "gains", "1e+300"),
    (["--u-max", "1e300", "--x-l", "-0.02"], "u_max", "1e+300"),
])
def test_a_huge_force_bound_is_bad_input_before_anything_runs(capsys, no_computation, argv,
                                                              key, value):
    code, out, err = run(capsys, "optimal-load", *argv)
    assert code == 2 and out == ""
    x_l = -0.02 if "--x-l" in argv else -EQ3.x_s
    bound = le.optimal_control.U_MAX_FACTOR * _largest_push(EQ3, x_l)
    assert_one_error_line(err, f"{key} = {value}", f"must be <= {bound:.6g} N",
                          "largest push", "resolution")
    assert "nan" not in err and "raise u_max" not in err


def test_infinite_force_bound_is_bad_input(capsys, no_computation):
    code, out, err = run(capsys, "optimal-load", "--u-max", "inf")
    assert code == 2
    assert_one_error_line(err, "u_max = inf", "finite")


def test_check_u_max(monkeypatch):
    from linear_engine import cycle_solvers
    from linear_engine.optimal_control import U_MAX_FACTOR, check_u_max

    bound = U_MAX_FACTOR * _largest_push(EQ3, -EQ3.x_s)
    assert math.isfinite(bound) and bound > 0
    assert check_u_max(EQ3, bound) == bound
    assert check_u_max(EQ3, 2000) == 2000.0
    with pytest.raises(le.ParameterError) as exc:
        check_u_max(EQ3, 1.01 * bound)
    assert exc.value.key == "u_max" and exc.value.value == 1.01 * bound
    with pytest.raises(le.ParameterError, match="gains"):
        check_u_max(EQ3, 1e300, key="gains")
    # the library refuses it as the command does, before the passive design is solved
    monkeypatch.setattr(cycle_solvers, "solve_cycle", lambda *a, **k: pytest.fail("solved"))
    with pytest.raises(le.ParameterError, match="u_max") as exc:
        le.optimal_load(EQ3, 1e300)
    assert exc.value.value == 1e300
