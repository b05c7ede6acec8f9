"""The bad-input matrix: every command against every kind of bad parameter input.

Each case must give exit 2, nothing on stdout, exactly one line on stderr
(``linear-engine: error: <key> = <value>: <rule>``) naming the key, the value
and the rule, no traceback, and no output file (complete or partial).
Commands: simulate, solve, compare, reproduce and (when present) sweep, each
with its output option pointed into a fresh folder. test_cli.py covers the
simulate-only options (--lam, usage errors); this file covers the parameter
inputs shared by every command, and the output folders.
"""
from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import pytest

import linear_engine as le
from linear_engine import cli, plotting

PREFIX = "linear-engine: error: "
EQ3 = le.EngineParams.from_preset("paper-eq3")      # x_s = 0.0225, x_m = 0.0275, lam 0.25 .. 4


def _has_sweep() -> bool:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return cli.main(["sweep", "--help"]) == 0


HAS_SWEEP = _has_sweep()


def command(name: str, out: Path) -> list[str]:
    """The command line of ``name`` with its output under ``out`` (a fresh folder)."""
    return {
        "simulate": ["simulate", "--lam", "1.04", "--plot", str(out / "stroke.png")],
        "solve": ["solve", "--lam0", "1.0"],
        "compare": ["compare", "--plot", str(out / "figures")],
        "reproduce": ["reproduce", "--preset", "paper-eq3", "--out", str(out / "report")],
        "sweep": ["sweep", "--grid", "q_in=12,18", "--out", str(out / "sweep.csv"),
                  "--workers", "1", "--no-progress"],
    }[name]


COMMANDS = [pytest.param(c, marks=pytest.mark.skipif(
    c == "sweep" and not HAS_SWEEP, reason="linear-engine sweep is not there yet"))
    for c in ("simulate", "solve", "compare", "reproduce", "sweep")]


def run(capsys, argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def files_under(folder: Path, keep=()) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.is_file() and p.name not in keep)


def assert_bad_input(code, out, err, *words):
    assert code == 2, (code, out, err)
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(PREFIX), err
    for w in words:
        assert w in lines[0], (w, lines[0])


# -- the cases -----------------------------------------------------------------------------------
# (key, value as text, words of the rule): every rule of EngineParams on paper-eq3.
RULES = [
    *[(k, v, "must be > 0") for k in ("b_l", "p_l", "p_r", "x_s", "m_s") for v in ("0", "-1")],
    *[(k, "-1", "must be >= 0") for k in ("q_in", "f_f", "c_e")],
    ("n", "1", "must be > 1"), ("n", "0.5", "must be > 1"),
    ("x_m", "0.02", "must be > x_s = 0.0225"), ("x_m", "0.0225", "must be > x_s"),
    ("x0", "0.0225", "-x_m < x0 < x_s"), ("x0", "-0.0275", "-x_m < x0 < x_s"),
    ("x0", "0.1", "-x_m < x0 < x_s"),
    ("p_l_at", "0.0275", "-x_m < p_l_at < x_m"), ("p_l_at", "-0.03", "-x_m < p_l_at < x_m"),
    ("p_r_at", "0.03", "-x_m < p_r_at < x_m"), ("p_r_at", "-0.0275", "-x_m < p_r_at < x_m"),
    ("lam_min", "0", "must be > 0"), ("lam_min", "-0.5", "must be > 0"),
    ("lam_max", "0.25", "must be > lam_min = 0.25"), ("lam_max", "0.1", "must be > lam_min"),
]
NON_FINITE = [(k, v) for k in ("x_m", "b_l", "lam_max") for v in ("nan", "inf", "-inf")]


def set_cases():
    """(--set items, words the error line must hold)."""
    for key, text, rule in RULES:
        yield pytest.param([f"{key}={text}"], [f"{key} = {float(text)!r}", rule],
                           id=f"set-{key}={text}")
    for key, text in NON_FINITE:
        yield pytest.param([f"{key}={text}"], [f"{key} = {float(text)!r}", "must be a finite number"],
                           id=f"set-{key}={text}")
    for text in ("abc", "", "0.03m", "1e", "0x1p-5", "3,5"):
        yield pytest.param([f"x_m={text}"], [f"x_m = {text!r}", "must be a number"],
                           id=f"set-x_m={text!r}")
    yield pytest.param(["bore=0.05"], ["bore", "unknown key", "valid keys", "x_m", "lam_max"],
                       id="set-unknown-key")
    yield pytest.param(["x_m"], ["--set", "'x_m'", "KEY=VALUE"], id="set-no-equals")
    # the rules see the final set: a valid item does not hide a later bad one
    yield pytest.param(["x_m=0.03", "x_s=0.04"], ["x_m = 0.03", "must be > x_s = 0.04"],
                       id="set-combination")


def toml_cases():
    """(file text or bytes, words the error line must hold, with {file} for the path)."""
    for key, text, rule in RULES:
        yield pytest.param(f"{key} = {text}\n", [f"{key} = {float(text)!r}", rule],
                           id=f"toml-{key}={text}")
    for key, text in NON_FINITE:
        yield pytest.param(f"{key} = {text}\n", [f"{key} = {float(text)!r}", "must be a finite number"],
                           id=f"toml-{key}={text}")
    for text, value in (('"0.03"', "'0.03'"), ("true", "True"), ("[0.03]", "[0.03]"),
                        ("1979-05-27", "datetime.date(1979, 5, 27)")):
        yield pytest.param(f"x_m = {text}\n", [f"x_m = {value}", "must be a number"],
                           id=f"toml-x_m={text}")
    yield pytest.param("x_m = 0.03\nstroke = 0.045\n", ["stroke = 0.045", "unknown key", "b_l"],
                       id="toml-unknown-key")
    yield pytest.param("[engine]\nx_m = 0.03\n", ["engine", "flat"], id="toml-table")
    yield pytest.param("x_m = { value = 0.03 }\n", ["x_m", "flat"], id="toml-inline-table")
    for text in ("x_m = = 0.03\n", "[x\n", 'x_m = "open\n', "x_m = 0.03\nx_m = 0.04\n",
                 "x_m 0.03\n", "= 0.03\n", "x_m = 0.0.3\n"):
        yield pytest.param(text, ["file = '{file}'", "must be valid TOML"],
                           id=f"toml-malformed-{text.strip()!r}")
    yield pytest.param(b"x_m = 0.03\n\xff\xfe\x00garbage", ["file = '{file}'", "UTF-8"],
                       id="toml-not-utf8")


# -- the matrix ------------------------------------------------------------------------------------
@pytest.mark.parametrize("cmd", COMMANDS)
@pytest.mark.parametrize("items, words", list(set_cases()))
def test_bad_set_item(capsys, tmp_path, cmd, items, words):
    argv = command(cmd, tmp_path)
    for item in items:
        argv += ["--set", item]
    assert_bad_input(*run(capsys, argv), *words)
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("cmd", COMMANDS)
@pytest.mark.parametrize("text, words", list(toml_cases()))
def test_bad_parameter_file(capsys, tmp_path, cmd, text, words):
    f = tmp_path / "params.toml"
    (f.write_bytes if isinstance(text, bytes) else f.write_text)(text)
    argv = command(cmd, tmp_path) + ["--params", str(f)]
    assert_bad_input(*run(capsys, argv), *[w.format(file=f) for w in words])
    assert files_under(tmp_path, keep={"params.toml"}) == []


@pytest.mark.parametrize("cmd", COMMANDS)
def test_missing_and_unreadable_parameter_file(capsys, tmp_path, cmd):
    for path in (tmp_path / "nope.toml", tmp_path / "a folder"):
        if path.suffix == "":
            path.mkdir()
        argv = command(cmd, tmp_path) + ["--params", str(path)]
        assert_bad_input(*run(capsys, argv), f"file = {str(path)!r}", "must be a readable file")
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("cmd", COMMANDS)
def test_unknown_preset(capsys, tmp_path, cmd):
    argv = command(cmd, tmp_path)
    argv = [a for i, a in enumerate(argv) if a != "--preset" and argv[i - 1] != "--preset"]
    assert_bad_input(*run(capsys, argv + ["--preset", "paper"]), "preset = 'paper'", "paper-eq3")
    assert files_under(tmp_path) == []


# -- output folders --------------------------------------------------------------------------------
OUTPUT_OPTION = {"simulate": "--plot", "compare": "--plot", "reproduce": "--out", "sweep": "--out"}


@pytest.mark.parametrize("cmd", [c for c in COMMANDS if c.values[0] != "solve"])
def test_unwritable_output_folder(capsys, tmp_path, cmd):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder\n")
    option = OUTPUT_OPTION[cmd]
    unwritable = [blocker / "sub"]                   # a folder below a regular file
    if os.geteuid() != 0:                            # root writes into read-only folders
        ro = tmp_path / "read-only"
        ro.mkdir(mode=0o500)
        unwritable.append(ro / "sub")
    for folder in unwritable:
        target = {"simulate": folder / "stroke.png", "sweep": folder / "sweep.csv"}.get(cmd, folder)
        argv = command(cmd, tmp_path)
        argv[argv.index(option) + 1] = str(target)
        code, out, err = run(capsys, argv)
        assert_bad_input(code, out, err, f"{option} = {str(target)!r}", "writable folder")
    assert files_under(tmp_path, keep={"a file"}) == []


@pytest.mark.parametrize("cmd, option", [("reproduce", "--out"), ("compare", "--plot")])
def test_output_folder_that_is_a_file(capsys, tmp_path, cmd, option):
    f = tmp_path / "taken"
    f.write_text("mine\n")
    argv = command(cmd, tmp_path)
    argv[argv.index(option) + 1] = str(f)
    assert_bad_input(*run(capsys, argv), f"{option} = {str(f)!r}", "writable folder")
    assert f.read_text() == "mine\n"


@pytest.mark.parametrize("argv, words", [
    (["compare", "--lam0", "abc"], ["lam0 = 'abc'", "must be a finite number > 0"]),
    (["compare", "--lam0", "9"], ["lam0 = 9.0", "lam_min <= lam0 <= lam_max"]),
    (["compare", "--tol", "0"], ["tol = 0.0", "must be a finite number > 0"]),
    (["compare", "--tol", "nan"], ["tol = nan", "finite"]),
    (["solve", "--lam0", "-1"], ["lam0 = -1.0", "must be a finite number > 0"]),
    (["solve", "--tol", "inf"], ["tol = inf", "finite"]),
    (["solve", "--method", "regula-falsi"], ["method = 'regula-falsi'", "must be one of", "newton"]),
    (["solve", "--option", "s0=-1", "--method", "heuristic"], ["s0 = -1", "must be a finite number > 0"]),
    (["solve", "--option", "bogus=1"], ["bogus = 1", "unknown option of method 'newton'", "max_iter"]),
    (["reproduce", "--preset", "paper-eq3", "--out", "{tmp}/r", "--format", "bmp"],
     ["--format", "invalid choice", "'bmp'"]),
])
def test_command_options(capsys, tmp_path, argv, words):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert_bad_input(*run(capsys, argv), *words)
    assert files_under(tmp_path) == []


@pytest.mark.skipif(not HAS_SWEEP, reason="linear-engine sweep is not there yet")
@pytest.mark.parametrize("grid, words", [
    ("q_in", ["--grid", "'q_in'", "KEY=START:STOP:NUM"]),
    ("bore=1:2:3", ["bore", "unknown key"]),
    ("q_in=1:nan:3", ["q_in", "finite"]),
    ("q_in=1:2:0", ["q_in", "NUM", "integer >= 1"]),
    ("q_in=a,b", ["q_in", "not a number"]),
])
def test_sweep_grid(capsys, tmp_path, grid, words):
    argv = command("sweep", tmp_path)
    argv[argv.index("--grid") + 1] = grid
    assert_bad_input(*run(capsys, argv), *words)
    assert files_under(tmp_path) == []


# -- files are written whole or not at all ---------------------------------------------------------
def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "figure.png"

    def half_then_fail(fh):
        fh.write(b"\x89PNG half a figure")
        raise OSError(28, "No space left on device")
    with pytest.raises(OSError):
        plotting.atomic_write(target, half_then_fail)
    assert list(tmp_path.iterdir()) == []
    # An existing file is left as it was.
    target.write_bytes(b"the old figure")
    with pytest.raises(OSError):
        plotting.atomic_write(target, half_then_fail)
    assert target.read_bytes() == b"the old figure"
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]
    with pytest.raises(KeyboardInterrupt):                # interrupted mid-way too
        plotting.atomic_write(target, lambda fh: (fh.write(b"x"), (_ for _ in ()).throw(KeyboardInterrupt)))
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]


@pytest.mark.parametrize("argv, produced", [
    (["simulate", "--lam", "1.04", "--plot", "{tmp}/stroke.svg"], "stroke.svg"),
    (["reproduce", "--preset", "paper-eq3", "--out", "{tmp}/r", "--format", "svg"], "r"),
])
def test_a_write_that_fails_midway_leaves_no_partial_file(capsys, tmp_path, monkeypatch,
                                                          argv, produced):
    """Every figure goes through plotting.atomic_write: a disk that fills up in the
    middle of one leaves no partial file (complete earlier files may stay)."""
    from matplotlib.figure import Figure

    real = Figure.savefig
    calls = []

    def failing(self, fh, *args, **kwargs):
        calls.append(fh)
        if len(calls) == 2 or "simulate" in argv:     # the stroke figure, or reproduce's second
            fh.write(b"<?xml version='1.0'?> a figure cut short")
            raise OSError(28, "No space left on device")
        return real(self, fh, *args, **kwargs)
    monkeypatch.setattr(Figure, "savefig", failing)
    argv = [a.format(tmp=tmp_path) for a in argv]
    try:
        code = cli.main(argv)
    except OSError:
        code = None        # (cli.main does not turn a failed write into exit 1 + one line)
    else:
        assert code != 0 and "Traceback" not in capsys.readouterr().err
    assert calls and all(not isinstance(fh, (str, os.PathLike)) for fh in calls)
    left = files_under(tmp_path)
    assert not any(name.startswith(".") or name.endswith(".tmp") for name in left), left
    for name in left:                                 # what is there is a whole figure
        text = (tmp_path / name).read_bytes()
        assert b"cut short" not in text, name
