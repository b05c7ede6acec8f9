"""Output files: where a figure goes, folders checked before anything is made, atomic writes,
strict JSON.

Every file the package writes (figures, ``report.md``) goes through
:func:`atomic_write`, so a full disk or an interrupt leaves either the old
file or the new one, never a part. Paths are resolved by the rules below and
refused when they do not fit, never silently changed.

A figure path (:func:`figure_path`):

- ends in ``.png``, ``.pdf`` or ``.svg`` (any case): that is the format;
  a ``fmt`` given as well must agree;
- has no suffix: ``.<fmt>`` is appended (``fmt`` defaults to ``png``);
- anything else is refused: another suffix (``x.xyz``), a suffix that
  contradicts ``fmt`` (``a.png`` with ``fmt="pdf"``), and a folder (an
  existing one, or a name ending in ``/``).
"""
from __future__ import annotations

import enum
import math
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from .params import ParameterError

__all__ = ["FORMATS", "check_format", "figure_path", "check_folder", "atomic_write", "fsync_folder",
           "jsonable"]

#: Figure formats: PNG (300 dpi), PDF and SVG (vector).
FORMATS = ("png", "pdf", "svg")


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`.

    Raises
    ------
    ParameterError
        ``format`` otherwise.
    """
    if fmt not in FORMATS:
        raise ParameterError("format", fmt, f"must be one of {', '.join(FORMATS)}")
    return fmt


def figure_path(path: str | os.PathLike, fmt: str | None = None) -> tuple[Path, str]:
    """The file a figure goes to and its format, by the rules of the module docstring.

    Parameters
    ----------
    path : str or Path
        The file asked for.
    fmt : {"png", "pdf", "svg"}, optional
        The format asked for (default: from the suffix, else ``png``).

    Returns
    -------
    (Path, str)
        The file (``path`` itself, or ``path`` with ``.<fmt>`` appended when
        it has no suffix) and its format.

    Raises
    ------
    ParameterError
        ``format`` for a format not in :data:`FORMATS`; ``path`` for a folder,
        an unknown suffix or a suffix that contradicts ``fmt``.
    """
    if fmt is not None:
        check_format(fmt)
    text = os.fspath(path)
    given = Path(text)
    folder_rule = "is a folder; must be a file name, e.g. {}"
    if text.endswith(("/", os.sep)) or given.is_dir():
        raise ParameterError("path", text, folder_rule.format(given / f"figure.{fmt or 'png'}"))
    suffix = given.suffix
    if not suffix:
        fmt = fmt or "png"
        out = given.with_name(given.name + "." + fmt)
        if out.is_dir():
            raise ParameterError("path", text, f"{out} " + folder_rule.format(
                out / f"figure.{fmt}"))
        return out, fmt
    own = suffix[1:].lower()
    if own not in FORMATS:
        raise ParameterError("path", text, f"its suffix {suffix!r} is not a figure format: "
                             f"must end in {', '.join('.' + f for f in FORMATS)} or have no "
                             "suffix (then .png, or the format asked for, is appended)")
    if fmt is not None and own != fmt:
        raise ParameterError("path", text, f"its suffix {suffix!r} contradicts the format "
                             f"{fmt!r} asked for: drop the suffix, or ask for {own!r}")
    return given, own


def check_folder(key: str, folder: str | os.PathLike, value=None) -> Path:
    """``folder`` as a Path, after checking that it is, or can be made, a writable folder.

    Creates nothing (so a command refused later leaves no empty folder
    behind): the folder, or its nearest existing parent, is probed with a
    temporary file that is removed at once. The writers make the folder
    (:func:`atomic_write` does).

    Parameters
    ----------
    key : str
        The name the error gives (a parameter, or a command-line option).
    folder : str or Path
    value : optional
        The value the error gives (default: ``folder``), e.g. the file asked
        for when ``folder`` is its parent.

    Raises
    ------
    ParameterError
        Naming ``key`` and ``value``, with the reason: a file on the way, no
        permission, a read-only file system.
    """
    path = Path(folder)
    where = "" if value is None else f"its folder {os.fspath(folder)!r} "

    def bad(reason):
        return ParameterError(key, os.fspath(folder) if value is None else value,
                              f"{where}must be a writable folder ({reason})")
    probe_in = path
    while not probe_in.exists():
        if probe_in.parent == probe_in:
            raise bad("no existing parent")
        probe_in = probe_in.parent
    if not probe_in.is_dir():
        raise bad("it is a file" if probe_in == path else f"{str(probe_in)!r} is a file")
    try:
        fd, probe = tempfile.mkstemp(prefix=".linear-engine-probe-", dir=probe_in)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise bad(exc.strerror or type(exc).__name__) from None
    return path


def atomic_write(path: str | os.PathLike, write: Callable) -> Path:
    """Write a file whole or not at all: ``write(fh)`` into a temporary file beside it,
    flushed to disk (fsync), then renamed over ``path``.

    The folder is created if missing; the file gets the usual permissions
    (0666 less the umask). On any error or interrupt the temporary file is
    removed and an existing ``path`` is left as it was.

    Parameters
    ----------
    path : str or Path
    write : callable
        ``write(fh)`` writes the content into the binary file object ``fh``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())        # the content is on disk before the name points at it
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    fsync_folder(path.parent)
    return path


def _umask() -> int:
    # The only portable way to read it is to set it; set it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def fsync_folder(folder: Path) -> None:
    """Make a rename or a new name in ``folder`` durable (POSIX); a no-op where folders
    cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def jsonable(obj):
    """``obj`` ready for strict JSON: nan/inf as None, NumPy scalars and arrays as Python."""
    if isinstance(obj, (float, np.floating)):
        obj = float(obj)
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj
