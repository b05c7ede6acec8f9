"""The ``linear-engine`` command: in-process through ``main`` and as a real process."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
from helpers import assert_one_error_line

from linear_engine import cli, stroke
from linear_engine.stroke import IntegrationError, simulate
from presets import EQ3, BDC

RESULT_FIELDS = {"lam", "x_max", "t_turn", "dx_max_dlam", "energy_out", "moves", "t", "x", "v"}


def run(capsys, *argv):
    """``main(argv)`` in-process: (exit code, stdout, stderr)."""
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_process(*argv, command=None):
    """The CLI as a subprocess: (exit code, stdout, stderr)."""
    command = command or [sys.executable, "-m", "linear_engine"]
    r = subprocess.run([*command, *argv], capture_output=True, text=True, timeout=60)
    return r.returncode, r.stdout, r.stderr


# -- success ----------------------------------------------------------------------------
def test_simulate_json_fields_and_values(capsys):
    code, out, err = run(capsys, "simulate", "--lam", "1.04", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert RESULT_FIELDS | {"params"} <= set(doc)
    s = simulate(EQ3, 1.04)
    assert set(doc) == set(s.to_dict()) | {"params"}
    assert doc["lam"] == 1.04
    assert doc["x_max"] == s.x_max
    assert doc["t_turn"] == s.t_turn
    assert doc["dx_max_dlam"] == s.dx_max_dlam
    assert doc["energy_out"] == s.energy_out
    assert doc["moves"] is True
    assert len(doc["t"]) == len(doc["x"]) == len(doc["v"]) == len(s.t)
    assert doc["x"][-1] == s.x_max and doc["t"][-1] == s.t_turn and doc["v"][-1] == 0.0
    assert doc["params"] == EQ3.to_dict()
    assert abs(doc["x_max"] - EQ3.x_s) < 1e-5          # lam* of paper-eq3 is 1.0404


def test_simulate_json_params_file_and_set(capsys, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("x_m = 0.03\nc_e = 30.0\n")
    code, out, err = run(capsys, "simulate", "--preset", "paper-bdc", "--params", str(f),
                         "--set", "c_e=10", "--set", "f_f=20", "--lam", "1.4", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    p = BDC.replace(x_m=0.03, c_e=10.0, f_f=20.0)        # --set wins over the file
    assert doc["params"] == p.to_dict()
    s = simulate(p, 1.4)
    assert doc["x_max"] == s.x_max
    assert doc["energy_out"] == s.energy_out > 0


def test_set_items_applied_together(capsys):
    # x_s = 0.03 alone breaks x_m > x_s; with x_m = 0.04 in the same run it holds.
    code, out, err = run(capsys, "simulate", "--lam", "1", "--json",
                         "--set", "x_s=0.03", "--set", "x_m=0.04", "--set", "x0=-0.03")
    assert code == 0, err
    params = json.loads(out)["params"]
    assert (params["x_s"], params["x_m"], params["x0"]) == (0.03, 0.04, -0.03)


def test_load_params_order(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("x_m = 0.03\nf_f = 5\n")
    args = cli.build_parser().parse_args(
        ["simulate", "--lam", "1", "--preset", "paper-bdc", "--params", str(f), "--set", "f_f=7"])
    assert cli.load_params(args) == BDC.replace(x_m=0.03, f_f=7.0)
    args = cli.build_parser().parse_args(["simulate", "--lam", "1"])
    assert cli.load_params(args) == EQ3


def test_simulate_human_readable(capsys):
    code, out, err = run(capsys, "simulate", "--lam", "1.04")
    assert code == 0 and err == ""
    s = simulate(EQ3, 1.04)
    lines = out.splitlines()
    names = [line.split(" : ")[0].strip() for line in lines]
    for name in ("lam", "x_max", "|x_max - x_s|", "t_turn", "dx_max/dlam", "energy_out", "moves"):
        assert name in names, out
    assert len({line.index(" : ") for line in lines}) == 1   # aligned
    x_line = lines[names.index("x_max")]
    assert f"{s.x_max:.10g} m" in x_line and "mm" in x_line
    assert "ms" in lines[names.index("t_turn")]
    assert "yes" in lines[names.index("moves")]


def test_simulate_piston_does_not_move(capsys):
    code, out, _ = run(capsys, "simulate", "--lam", "8", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["moves"] is False and doc["x_max"] == EQ3.x0
    code, out, _ = run(capsys, "simulate", "--lam", "8")
    moves = [line for line in out.splitlines() if line.startswith("moves")]
    assert code == 0 and len(moves) == 1 and moves[0].split(" : ")[1].startswith("no")


def test_integration_error_exit_1(capsys, monkeypatch):
    def failing(p, lam, **kw):
        raise IntegrationError(lam, "CV_TOO_MUCH_WORK")
    monkeypatch.setattr(stroke, "simulate", failing)
    code, out, err = run(capsys, "simulate", "--lam", "1.2")
    assert code == 1 and out == ""
    assert_one_error_line(err, "lam = 1.2", "CV_TOO_MUCH_WORK")


def test_every_simulation_error_is_one_line_and_exit_1(capsys, monkeypatch):
    """A cycle's CycleFailure (a multi-line reason included) as a stroke's
    IntegrationError: both are SimulationErrors, one line on stderr, exit 1."""
    import linear_engine as le
    from linear_engine import cycle_solvers
    from linear_engine.results import Cause
    assert issubclass(le.IntegrationError, le.SimulationError)
    assert issubclass(le.CycleFailure, le.SimulationError)

    def failing(*a, **kw):
        raise le.CycleFailure(Cause.STICKS, "the piston sticks\nat x_R = 0.01 m")
    monkeypatch.setattr(cycle_solvers, "operating_point", failing)
    code, out, err = run(capsys, "cycle", "--operating-point", "--lam", "1.0",
                         "--set", "c_e=20")
    assert code == 1 and out == ""
    assert_one_error_line(err, "the piston sticks at x_R = 0.01 m")


def test_help_exit_0(capsys):
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    for opt in ("--preset", "--params", "--set", "--json", "--lam", "paper-bdc"):
        assert opt in out


# -- bad input ------------------------------------------------------------------------------
BAD = [
    (["--set", "bore=0.05"], ["bore", "unknown key", "x_m", "lam_max"]),
    (["--set", "x_m=abc"], ["x_m", "'abc'", "must be a number"]),
    (["--set", "x_m=0.01"], ["x_m", "0.01", "must be > x_s"]),
    (["--set", "x_m=nan"], ["x_m", "nan", "finite"]),
    (["--set", "x_m"], ["--set", "'x_m'", "KEY=VALUE"]),
    (["--set", "=0.03"], ["--set", "'=0.03'", "KEY=VALUE"]),
    (["--params", "/nonexistent/p.toml"], ["file", "/nonexistent/p.toml", "readable"]),
    (["--lam", "-1"], ["lam", "-1", "> 0"]),
    (["--lam", "0"], ["lam", "0", "> 0"]),
    (["--lam", "nan"], ["lam", "nan", "finite"]),
    (["--lam", "inf"], ["lam", "inf", "finite"]),
    (["--lam", "abc"], ["lam", "'abc'", "must be a finite number > 0"]),
    (["--preset", "paper"], ["preset", "'paper'", "paper-eq3", "paper-bdc"]),
]


@pytest.mark.parametrize("extra, words", BAD, ids=lambda v: " ".join(v) if isinstance(v, list) else "")
def test_bad_input_exit_2(capsys, extra, words):
    argv = ["simulate", "--lam", "1.04", *extra]          # a later --lam wins
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)


def test_bad_params_file_malformed(capsys, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("x_m = = 0.03\n")
    code, out, err = run(capsys, "simulate", "--lam", "1", "--params", str(f))
    assert code == 2 and out == ""
    assert_one_error_line(err, "file", str(f), "valid TOML")


@pytest.mark.parametrize("text, words", [
    ("stroke = 0.045\n", ["stroke", "unknown key", "b_l"]),
    ("[engine]\nx_m = 0.03\n", ["engine", "flat"]),
    ("x_m = 0.02\n", ["x_m", "0.02", "must be > x_s"]),
    ('x_m = "0.03"\n', ["x_m", "'0.03'", "must be a number"]),
])
def test_bad_params_file_content(capsys, tmp_path, text, words):
    f = tmp_path / "p.toml"
    f.write_text(text)
    code, out, err = run(capsys, "simulate", "--lam", "1", "--params", str(f))
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)


@pytest.mark.parametrize("argv, words", [
    ([], ["required", "COMMAND"]),
    (["simulate"], ["required", "--lam"]),
    (["frobnicate"], ["invalid choice", "frobnicate"]),
    (["simulate", "--lam", "1", "--bogus"], ["unrecognized", "--bogus"]),
    (["simulate", "--lam"], ["--lam", "expected one argument"]),
])
def test_usage_errors_one_line(capsys, argv, words):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)


# -- real processes ------------------------------------------------------------------------
def test_process_python_m_json():
    code, out, err = run_process("simulate", "--preset", "paper-bdc", "--lam", "1.461", "--json")
    assert code == 0, err
    assert "Traceback" not in err
    doc = json.loads(out)
    assert RESULT_FIELDS | {"params"} <= set(doc)
    assert doc["x_max"] == simulate(BDC, 1.461).x_max
    assert abs(doc["x_max"] - BDC.x_s) < 1e-4            # lam* of paper-bdc is 1.4610
    assert doc["params"]["p_l_at"] == 0.0225


def test_process_python_m_bad_input():
    code, out, err = run_process("simulate", "--lam", "1", "--set", "x_m=0.01")
    assert code == 2 and out == ""
    assert_one_error_line(err, "x_m = 0.01", "must be > x_s")


@pytest.mark.skipif(shutil.which("linear-engine") is None,
                    reason="console script not on PATH (pip install -e .)")
def test_process_console_script():
    exe = [shutil.which("linear-engine")]
    code, out, err = run_process("simulate", "--lam", "1.04", command=exe)
    assert code == 0 and "Traceback" not in err
    assert "x_max" in out and "mm" in out
    code, out, err = run_process("simulate", "--lam", "nan", command=exe)
    assert code == 2 and out == ""
    assert_one_error_line(err, "lam", "nan")
    code, out, err = run_process("simulate", "--lam", "1", "--preset", "nope", command=exe)
    assert code == 2
    assert_one_error_line(err, "preset", "nope")


def test_an_os_error_while_writing_is_one_line_exit_1(capsys, monkeypatch, tmp_path):
    from linear_engine import io as le_io

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "x.png"))
    monkeypatch.setattr(le_io, "atomic_write", full)
    code = cli.main(["simulate", "--lam", "1.04", "--plot", str(tmp_path / "x.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "No space left" in err[0]


def test_sim_options_reach_the_integrator(capsys):
    assert cli.main(["solve", "--sim", "max_num_steps=3", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["cause"] == "integrator_failure" and "--sim" in doc["message"]
    assert cli.main(["simulate", "--lam", "1.04", "--sim", "method=bdf", "--json"]) == 0
    bdf = json.loads(capsys.readouterr().out)["x_max"]
    assert bdf == pytest.approx(simulate(EQ3, 1.04).x_max, abs=1e-11)
    assert cli.main(["simulate", "--lam", "1", "--sim", "bogus=1"]) == 2
    assert_one_error_line(capsys.readouterr().err, "bogus", "unknown integrator option")


# -- errors name where a value came from (issue 11, item 11) ----------------------------------------
def test_error_on_a_preset_value_says_so(capsys):
    code, out, err = run(capsys, "solve", "--set", "x_s=0.015", "--set", "x_m=0.02")
    assert code == 2 and out == ""
    assert_one_error_line(err, "x0 = -0.0225", "must satisfy -x_m < x0 < x_s",
                          "came from the preset paper-eq3", "--set x0=")


def test_error_on_a_file_value_says_so(capsys, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("x0 = -0.021\n")
    code, out, err = run(capsys, "solve", "--params", str(f), "--set", "x_s=0.015",
                         "--set", "x_m=0.02")
    assert code == 2
    assert_one_error_line(err, "x0 = -0.021", f"came from the file {f}", "--set x0=")
    # A value the user typed is not given an origin.
    code, out, err = run(capsys, "solve", "--set", "x0=-0.03")
    assert code == 2 and "came from" not in err
    assert_one_error_line(err, "x0 = -0.03", "must satisfy")


def test_tol_below_the_floor_is_bad_input(capsys):
    code, out, err = run(capsys, "solve", "--tol", "1e-300")
    assert code == 2 and out == ""
    assert_one_error_line(err, "tol = 1e-300", "4 eps max(|x_s|, x_m)")


def test_default_start_follows_the_bounds(capsys):
    # No --lam0: the start is the nearest bound when 1.0 lies outside them, and the
    # solve runs (its cause: the root lies above lam_max = 0.9).
    code, out, err = run(capsys, "solve", "--set", "lam_max=0.9", "--json")
    doc = json.loads(out)
    assert code == 1 and err == "" and doc["lam0"] == 0.9
    assert doc["cause"] == "root_outside_bounds"
    code, out, err = run(capsys, "solve", "--set", "lam_max=0.9", "--lam0", "1.0")
    assert code == 2
    assert_one_error_line(err, "lam0 = 1.0", "lam_min <= lam0 <= lam_max")
