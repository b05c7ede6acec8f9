"""linear_engine.io: figure paths refused rather than changed, folders checked without being
made, atomic writes, strict JSON; and the command line reporting the library's rule."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_one_error_line

import linear_engine as le
from linear_engine import cli
from linear_engine import io as le_io


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*"))


# -- figure_path ------------------------------------------------------------------------------
@pytest.mark.parametrize("given, fmt, expected", [
    ("a.png", None, ("a.png", "png")), ("a", None, ("a.png", "png")),
    ("a.svg", None, ("a.svg", "svg")), ("a", "pdf", ("a.pdf", "pdf")),
    ("a.pdf", "pdf", ("a.pdf", "pdf")), ("a.PDF", None, ("a.PDF", "pdf")),
    ("a.PNG", "png", ("a.PNG", "png")), ("sub/dir/b", "svg", ("b.svg", "svg"))])
def test_figure_path(given, fmt, expected):
    path, f = le_io.figure_path(given, fmt)
    assert (path.name, f) == expected
    assert path.parent == Path(given).parent


@pytest.mark.parametrize("given, fmt, words", [
    ("x.xyz", None, ["'.xyz'", ".png", "no suffix"]),
    ("a.b", "svg", ["'.b'"]),
    ("stroke_at_1.04", None, ["'.04'"]),
    ("a.png", "pdf", ["'.png'", "contradicts", "'pdf'"]),
    ("a.svg", "png", ["'.svg'", "contradicts", "'png'"]),
    ("folder/", None, ["is a folder"]),
])
def test_figure_path_refuses_rather_than_changes(given, fmt, words):
    with pytest.raises(le.ParameterError) as exc:
        le_io.figure_path(given, fmt)
    assert exc.value.key == "path" and exc.value.value == given
    for w in words:
        assert w in exc.value.rule, (w, exc.value.rule)


def test_figure_path_refuses_an_existing_folder(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "e.png").mkdir()
    for given, fmt in ((tmp_path / "d", None), (tmp_path / "d", "svg"), (tmp_path, "png"),
                       (tmp_path / "e.png", None), (tmp_path / "e", None)):
        with pytest.raises(le.ParameterError, match="is a folder"):
            le_io.figure_path(given, fmt)
    assert files_under(tmp_path) == ["d", "e.png"]


def test_figure_path_bad_format():
    with pytest.raises(le.ParameterError, match="format") as exc:
        le_io.figure_path("a.png", "jpg")
    assert exc.value.key == "format"
    with pytest.raises(le.ParameterError, match="png, pdf, svg"):
        le_io.check_format("PNG")


def test_a_figure_function_refuses_too(tmp_path):
    from linear_engine import plotting
    p = le.EngineParams.from_preset("paper-eq3")
    s = le.simulate(p, 1.04)
    with pytest.raises(le.ParameterError, match="contradicts"):
        plotting.stroke_figure(s, p, tmp_path / "a.png", "pdf")
    with pytest.raises(le.ParameterError, match="is a folder"):
        plotting.stroke_figure(s, p, tmp_path)
    assert files_under(tmp_path) == []


# -- the command line: one line, exit 2, nothing written, nothing computed --------------------
def _forbid_simulate(monkeypatch):
    from linear_engine import stroke

    def boom(*a, **k):
        raise AssertionError("simulated before checking --plot")
    monkeypatch.setattr(stroke, "simulate", boom)


def test_simulate_plot_existing_folder_is_refused(capsys, monkeypatch, tmp_path):
    target = tmp_path / "figures"
    target.mkdir()
    _forbid_simulate(monkeypatch)
    code, out, err = run(capsys, "simulate", "--lam", "1.04", "--plot", target)
    assert code == 2 and out == ""
    assert_one_error_line(err, "--plot", str(target), "is a folder")
    assert files_under(tmp_path) == ["figures"]          # no figures.png beside it


@pytest.mark.parametrize("argv, words", [
    (["--plot", "{tmp}/x.xyz"], ["--plot", "x.xyz", "'.xyz'"]),
    (["--plot", "{tmp}/a.png", "--format", "pdf"], ["--plot", "a.png", "contradicts", "pdf"]),
    (["--plot", "{tmp}/new/"], ["--plot", "new", "is a folder"]),
])
def test_simulate_plot_path_that_would_change_is_refused(capsys, monkeypatch, tmp_path, argv,
                                                         words):
    _forbid_simulate(monkeypatch)
    argv = [a.format(tmp=tmp_path) for a in argv]
    code, out, err = run(capsys, "simulate", "--lam", "1.04", *argv)
    assert code == 2 and out == ""
    assert_one_error_line(err, *words)
    assert files_under(tmp_path) == []


def test_simulate_plot_matching_suffix_and_format(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", "--lam", "1.04", "--plot", tmp_path / "a.pdf",
                         "--format", "pdf", "--json")
    assert code == 0 and err == ""
    assert json.loads(out)["plot"] == str(tmp_path / "a.pdf")
    assert files_under(tmp_path) == ["a.pdf"]


@pytest.mark.parametrize("argv", [
    ["compare", "--lam0", "9", "--plot", "{tmp}/new/cmp"],
    ["compare", "--set", "x_m=0.01", "--plot", "{tmp}/new/cmp"],
    ["simulate", "--lam", "1.04", "--set", "n=-1", "--plot", "{tmp}/new/s.png"],
    ["reproduce", "--set", "q_in=-1", "--out", "{tmp}/new/r"],
    ["reproduce", "--format", "jpg", "--out", "{tmp}/new/r"],
])
def test_a_refused_command_leaves_no_folder_behind(capsys, tmp_path, argv):
    argv = [a.format(tmp=tmp_path) for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    assert files_under(tmp_path) == []


def test_reproduce_api_refuses_before_writing(tmp_path):
    from linear_engine.reproduction import reproduce
    with pytest.raises(le.ParameterError, match="format"):
        reproduce(tmp_path / "r", "jpg")
    with pytest.raises(le.ParameterError, match="preset"):
        reproduce(tmp_path / "r", names=("paper-eq3", "nope"))
    with pytest.raises(le.ParameterError, match="q_in"):
        reproduce(tmp_path / "r", changes={"q_in": -1.0})
    (tmp_path / "file").write_text("x")
    with pytest.raises(le.ParameterError, match="out_dir.*writable folder"):
        reproduce(tmp_path / "file" / "r")
    assert files_under(tmp_path) == ["file"]


# -- check_folder -----------------------------------------------------------------------------
def test_check_folder_makes_nothing(tmp_path):
    assert le_io.check_folder("out", tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert le_io.check_folder("out", tmp_path) == tmp_path
    assert files_under(tmp_path) == []
    (tmp_path / "f").write_text("x")
    for bad in (tmp_path / "f", tmp_path / "f" / "sub"):
        with pytest.raises(le.ParameterError, match="writable folder.*is a file") as exc:
            le_io.check_folder("--out", bad)
        assert exc.value.key == "--out" and exc.value.value == str(bad)
    with pytest.raises(le.ParameterError) as exc:              # the file asked for, in words
        le_io.check_folder("--plot", tmp_path / "f", "f/x.png")
    assert exc.value.value == "f/x.png"
    assert exc.value.rule.startswith(f"its folder {str(tmp_path / 'f')!r} must be a writable")
    assert files_under(tmp_path) == ["f"]


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only folders")
def test_check_folder_read_only(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    try:
        for bad in (ro, ro / "new"):
            with pytest.raises(le.ParameterError, match="writable folder"):
                le_io.check_folder("out", bad)
    finally:
        ro.chmod(0o700)
    assert files_under(tmp_path) == ["ro"]


# -- atomic_write -----------------------------------------------------------------------------
def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("boom")
    with pytest.raises(RuntimeError):
        le_io.atomic_write(target, broken)
    assert target.read_text() == "old"
    assert files_under(tmp_path) == ["f.txt"]
    assert le_io.atomic_write(target, lambda fh: fh.write(b"new")) == target
    assert target.read_text() == "new"
    assert files_under(tmp_path) == ["f.txt"]


def test_atomic_write_makes_the_folder_and_syncs_before_the_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append("replace"),
                                                     real_replace(a, b))[1])
    target = tmp_path / "new" / "deeper" / "f.bin"
    le_io.atomic_write(target, lambda fh: fh.write(b"\x00\x01"))
    assert target.read_bytes() == b"\x00\x01"
    assert events[:2] == ["fsync", "replace"]          # content on disk before the name
    umask = os.umask(0o022)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


# -- jsonable ---------------------------------------------------------------------------------
def test_jsonable_is_strict_json():
    doc = {"a": math.nan, "b": [np.float64(1.5), np.inf, -np.inf], "c": np.int64(3),
           "d": np.arange(3.0), 4: (np.float32(0.25), "x", None, True)}
    out = le_io.jsonable(doc)
    assert out == {"a": None, "b": [1.5, None, None], "c": 3, "d": [0.0, 1.0, 2.0],
                   "4": [0.25, "x", None, True]}
    assert type(out["c"]) is int and type(out["b"][0]) is float
    json.dumps(out, allow_nan=False)
