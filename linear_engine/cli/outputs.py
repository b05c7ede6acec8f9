"""What the commands write: output paths checked before anything runs, and the printing.

Every option that writes (``--out``, ``--plot``) is checked by :func:`check_output`
before the computation; a command prints either one JSON document
(:func:`print_json`) or a summary (:func:`print_summary`, :func:`print_table`).
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Sequence

from ..io import check_folder, jsonable
from ..params import EngineParams, ParameterError

__all__ = ["check_output", "writable_folder", "plot_folder", "print_json", "print_summary",
           "print_table"]


def check_output(option: str, value: str | os.PathLike, *, folder: bool) -> Path:
    """The path of an option that writes (``--out``, ``--plot``), checked; creates nothing.

    One rule for every such option of every command: the folder that is to
    hold the output must exist. For a FILE (``sweep --out``, ``simulate
    --plot``) that is its folder; for a DIR (``--plot DIR``, ``reproduce --out
    DIR``) it is DIR's parent: DIR itself is created when the output is written,
    as ``mkdir DIR`` would, never with missing parents, so that a mistyped path
    is refused instead of becoming a tree of new folders.

    Parameters
    ----------
    option : str
        The option, as the error names it (e.g. ``"--out"``).
    value : str or Path
        The path as given.
    folder : bool
        True when ``value`` names a folder to write into, False for a file.

    Returns
    -------
    Path
        ``value`` as a Path.

    Raises
    ------
    ParameterError
        Naming ``option`` and ``value``: a file where a folder should be, a
        folder that cannot be written (:func:`linear_engine.io.check_folder`), or
        a folder that does not exist.
    """
    text = os.fspath(value)
    path = Path(text)
    # check_folder first: a file on the way or a read-only folder is the real cause
    if folder:
        check_folder(option, path)
    else:
        check_folder(option, path.parent, text)
    if not path.parent.is_dir():
        made = f"; {option} makes the folder {path.name!r} in an existing one, not its parents" \
            if folder else ""
        raise ParameterError(option, text, f"the folder {os.fspath(path.parent)!r} does not "
                             f"exist: create it first{made}")
    return path


def writable_folder(key: str, folder: str | os.PathLike, value: str | None = None) -> Path:
    """:func:`linear_engine.io.check_folder`, then the folder is created (for writers that
    do not make it): call it when the output is written, after :func:`check_output`."""
    path = check_folder(key, folder, value)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(key, str(folder) if value is None else value,
                             f"must be a writable folder ({exc.strerror or exc})") from None
    return path


def plot_folder(args: argparse.Namespace) -> Path | None:
    """The checked folder of ``--plot DIR`` (:func:`check_output`), None without ``--plot``."""
    return check_output("--plot", args.plot, folder=True) if args.plot is not None else None


def print_json(result_dict: dict, p: EngineParams, plot: Path | None = None) -> None:
    """One JSON document: the result's fields, ``"plot"`` (the figure written, when there
    is one) and ``"params"``."""
    doc = dict(result_dict)
    if plot is not None:
        doc["plot"] = str(plot)
    doc["params"] = p.to_dict()
    print(json.dumps(jsonable(doc), allow_nan=False))


def print_summary(rows: Sequence[tuple[str, str]]) -> None:
    """Aligned ``name : value unit`` lines."""
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}} : {value}")


def print_table(rows: Sequence[Sequence[str]]) -> None:
    """``rows`` (the head first) as columns: the first left-aligned, the others right."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        print("  ".join(cell.rjust(w) if i else cell.ljust(w)
                        for i, (cell, w) in enumerate(zip(row, widths))))
