"""The resumable CSV of a sweep: its columns, its rows as text, and its locked writer.

One header line, then one line per point, appended, flushed and fsync'd as
each point's row reaches the writing process, in the order the points finish
(sort by ``index``). Columns: ``index``, the swept keys, then the problem's
result columns (:mod:`~linear_engine.sweeps.problems`: :data:`RESULT_COLUMNS`
for the stroke; for the cycle ``lam``, the free key, ``x_l``, ``x_r``, the
frequency, power, efficiency, ``mu``, ...). Each row is one physical line (messages are made one
line), so a kill can only tear the last line.

The writer (:class:`CsvStore`) holds an exclusive ``flock`` on the file for
as long as it writes. A new file appears under its name already locked and
holding its header (it is written under a temporary name, then hard-linked
into place, which fails if the name exists), and what to do with an existing
file (start on an empty one, refuse a non-empty one without ``resume``, or
resume) is decided only under the lock: two sweeps started together on one
``out`` never both write rows; the second waits briefly for the lock, then
gets a ParameterError.

On ``resume`` the finished rows are kept: a torn last line (no newline, a
kill mid-write) and a malformed last line are cut off; a malformed line
elsewhere, a row of another grid or of another sweep (``sweep_id``) refuses
the file. A CSV written before the ``cause`` column existed is refused on
``resume`` (its rows cannot take the new column); :func:`read_sweep` reads it,
with ``cause`` filled in as ``"converged"`` for converged rows and ``""``
(unknown) for the others.
"""
from __future__ import annotations

import csv
import dataclasses
import errno
import io
import os
import re
import secrets
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..io import check_folder, fsync_folder
from ..params import ParameterError
from .grid import Grid
from .problems import STROKE_COLUMNS, StrokeSweep, problem_of_header

__all__ = ["RESULT_COLUMNS", "columns", "one_line", "read_sweep", "check_out",
           "CsvStore"]

#: The stroke's columns after ``index`` and the swept keys, in CSV order.
RESULT_COLUMNS = STROKE_COLUMNS
#: The columns of a CSV written before ``cause`` existed (linear_engine 0.1).
_PRE_CAUSE_COLUMNS = tuple(c for c in RESULT_COLUMNS if c != "cause")
INT_COLUMNS = ("index", "iterations", "n_sim")
TEXT_COLUMNS = ("cause", "message", "sweep_id")
BOOL_COLUMNS = ("converged", "stable")
#: A sweep_id: 16 hex digits (see ``runner._fingerprint``).
_SWEEP_ID = re.compile(r"[0-9a-f]{16}")
#: Attempts, 0.1 s apart, to take the lock of an existing file before refusing it.
_LOCK_TRIES = 20


def columns(keys: Sequence[str], problem=None) -> tuple[str, ...]:
    """The CSV header of a sweep over ``keys`` of ``problem`` (a kind of
    :mod:`~linear_engine.sweeps.problems`; default the stroke)."""
    return ("index", *keys, *(problem or StrokeSweep()).result_columns)


def one_line(text: Any) -> str:
    """``text`` on one line: every run of whitespace (newlines included) one space."""
    return " ".join(str(text).split())


# -- rows as text --------------------------------------------------------------------------------
def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def csv_line(fields: Sequence) -> bytes:
    """One CSV line (with its newline) of ``fields``."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_fmt(v) for v in fields])
    return buf.getvalue().encode("utf-8")


def parse_row(header: Sequence[str], fields: Sequence[str]) -> dict:
    """The typed row of a line's ``fields``; ValueError if one does not parse."""
    if len(fields) != len(header):
        raise ValueError(f"{len(fields)} fields, the header has {len(header)}")
    row: dict[str, Any] = {}
    for name, text in zip(header, fields):
        if name in INT_COLUMNS:
            row[name] = int(text)
        elif name in BOOL_COLUMNS:
            if text not in ("true", "false"):
                raise ValueError(f"converged = {text!r}")
            row[name] = text == "true"
        elif name == "sweep_id":
            if not _SWEEP_ID.fullmatch(text):      # the last field: a tear keeps the count
                raise ValueError(f"sweep_id = {text!r}")
            row[name] = text
        elif name in TEXT_COLUMNS:
            row[name] = text
        else:
            row[name] = float(text)
    return row


class _Malformed(ValueError):
    """Line ``line`` (1-based) does not parse."""

    def __init__(self, line: int):
        super().__init__(f"line {line} is malformed")
        self.line = line


@dataclasses.dataclass
class _Parsed:
    header: tuple
    rows: list            # [(line number, row), ...]
    keep: int             # bytes of whole, well-formed lines (what a resume keeps)


def _fields(raw: bytes) -> list[str]:
    return next(csv.reader([raw.decode("utf-8")]))


def _parse(data: bytes, header_of=None) -> _Parsed | None:
    """The header and rows of a sweep CSV's bytes; None if it holds no whole line.

    A torn last line (no newline) and a malformed last line are left out
    (``keep`` ends before them); a malformed line elsewhere raises ``_Malformed``.
    ``header_of(header)`` may map the header to the columns its rows are read with.
    """
    end = data.rfind(b"\n") + 1
    if end == 0:
        return None
    lines = data[:end].split(b"\n")[:-1]
    try:
        header = tuple(_fields(lines[0]))
    except (UnicodeDecodeError, csv.Error, StopIteration):
        raise _Malformed(1) from None
    names = header_of(header) if header_of is not None else header
    rows, keep = [], len(lines[0]) + 1
    for n, raw in enumerate(lines[1:], start=2):
        try:
            rows.append((n, parse_row(names, _fields(raw))))
        except (ValueError, UnicodeDecodeError, csv.Error, StopIteration):
            if n == len(lines):          # the last line: torn by a kill, like one without \n
                break
            raise _Malformed(n) from None
        keep += len(raw) + 1
    return _Parsed(header, rows, keep)


def _keys_of(header: Sequence[str]):
    """``(swept keys, has the cause column, problem kind)`` of a sweep CSV's header, or None."""
    found = problem_of_header(header)
    if found is not None:
        return found[0], True, found[1]
    keys = tuple(header[1: len(header) - len(_PRE_CAUSE_COLUMNS)])
    if len(header) > len(_PRE_CAUSE_COLUMNS) + 1 and \
            tuple(header) == ("index", *keys, *_PRE_CAUSE_COLUMNS):
        return keys, False, StrokeSweep()
    return None


def read_sweep(path: str | os.PathLike):
    """The rows of a sweep CSV, sorted by ``index``, with their types (as ``sweep`` returns).

    A torn or malformed last line (a sweep killed while writing) is left out.
    A CSV written before the ``cause`` column existed is read with ``cause``
    ``"converged"`` for its converged rows and ``""`` (unknown) for the others.

    Returns
    -------
    SweepTable
        ``grid`` holds each key's values in order of first appearance (the
        full grid when the sweep is complete).

    Raises
    ------
    ParameterError
        ``file``: not a sweep CSV written by linear_engine.
    """
    from .table import SweepTable

    data = Path(path).read_bytes()
    layout: dict = {}

    def header_of(header):
        found = _keys_of(header)
        if found is None:
            raise _Malformed(1)
        layout["keys"], layout["cause"], layout["problem"] = found
        return header
    try:
        parsed = _parse(data, header_of)
    except _Malformed:
        raise ParameterError("file", str(path), "is not a sweep CSV written by linear_engine "
                             "(its header or a row does not parse)") from None
    if parsed is None:
        raise ParameterError("file", str(path), "has no header line (not a sweep CSV)")
    keys, kind = layout["keys"], layout["problem"]
    names = columns(keys, kind)
    rows = []
    for _, row in sorted(parsed.rows, key=lambda nr: nr[1]["index"]):
        if not layout["cause"]:
            row["cause"] = "converged" if row["converged"] else ""
        rows.append({c: row[c] for c in names})
    grid = {k: tuple(dict.fromkeys(r[k] for r in rows)) for k in keys}
    return SweepTable(rows=tuple(rows), grid=grid, out=Path(path),
                      sweep_id=rows[0]["sweep_id"] if rows else "", problem=kind.name,
                      free=kind.free)


# -- where the CSV goes --------------------------------------------------------------------------
def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist, outermost last."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    return missing


def check_out(path: Path, resume: bool) -> None:
    """What can be said about ``out`` before anything is created; touches nothing."""
    try:
        if path.is_dir():
            raise ParameterError("out", str(path), "must be a file name, not a folder")
        check_folder("out", path.parent, str(path))
        if not resume and path.exists() and path.stat().st_size > 0:
            raise _exists(path)
    except OSError as exc:
        raise ParameterError("out", str(path), f"must be a writable file ({exc.strerror})") \
            from None


def _exists(path: Path) -> ParameterError:
    return ParameterError("out", str(path), "exists; use --resume or another --out")


def _make_folders(path: Path) -> list[Path]:
    """Create ``path`` (and missing ancestors); the folders created, innermost first."""
    missing = _missing_folders(path)
    made: list[Path] = []
    try:
        for folder in reversed(missing):
            folder.mkdir()
            made.insert(0, folder)
    except OSError as exc:
        _remove_folders(made)
        raise ParameterError("out", str(path), f"its folder must be a writable folder "
                             f"({exc.strerror or type(exc).__name__})") from None
    return made


def _remove_folders(made: Sequence[Path]) -> None:
    for folder in made:
        try:
            folder.rmdir()
        except OSError:
            pass


# -- the writer ----------------------------------------------------------------------------------
def _try_lock(fd: int) -> bool:
    try:
        import fcntl
    except ImportError:              # pragma: no cover - not POSIX: no lock
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            return False
        raise


def _write_all(fd: int, data: bytes) -> None:
    while data:
        n = os.write(fd, data)
        data = data[n:]
    os.fsync(fd)


_FLAGS = os.O_RDWR | os.O_APPEND | getattr(os, "O_CLOEXEC", 0)


def _create_locked(path: Path, head: bytes) -> int | None:
    """A new file at ``path`` holding ``head``, locked before its name exists; None if
    ``path`` exists (another process made it first)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    fd = os.open(tmp, _FLAGS | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        _try_lock(fd)                # nobody else knows the file: always succeeds
        _write_all(fd, head)
        try:
            os.link(tmp, path)       # atomic: fails if the name exists
        except FileExistsError:
            os.close(fd)
            return None
        except OSError as exc:       # no hard links here (some network/FAT file systems)
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV,
                                 errno.EMLINK):
                raise
            os.close(fd)
            return _create_exclusive(path, head)
    except BaseException:
        try:
            os.close(fd)
        except OSError:
            pass
        raise
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass
    fsync_folder(path.parent)
    return fd


def _create_exclusive(path: Path, head: bytes) -> int | None:
    """``O_CREAT | O_EXCL`` then the lock, before anything is written (no hard links)."""
    try:
        fd = os.open(path, _FLAGS | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        return None
    if not _try_lock(fd):            # another process opened the empty file and locked it
        os.close(fd)
        return None
    if os.fstat(fd).st_size == 0:    # decided under the lock: still ours to start
        _write_all(fd, head)
    return fd


class CsvStore:
    """The CSV of one sweep, locked, appended and fsync'd one row at a time.

    Parameters
    ----------
    path : Path
    grid : Grid
    sweep_id : str
        The fingerprint every row of this sweep carries.
    resume : bool
        Keep the finished rows of an existing file (:attr:`done`).
    problem : optional
        The problem kind (:mod:`~linear_engine.sweeps.problems`), whose result
        columns the CSV has; default the stroke.

    Raises
    ------
    ParameterError
        ``out``: a folder, not writable, exists without ``resume``, locked by
        another sweep; ``resume``: a file of another sweep, or malformed.
    """

    def __init__(self, path: Path, grid: Grid, sweep_id: str, resume: bool, problem=None):
        self.path, self.grid, self.sweep_id = Path(path), grid, sweep_id
        self.header = columns(grid.keys, problem)
        self.done: dict[int, dict] = {}
        check_out(self.path, resume)
        made = _make_folders(self.path.parent)
        try:
            self.fd = self._open(resume)
        except BaseException:
            _remove_folders(made)
            raise

    def _open(self, resume: bool) -> int:
        head = csv_line(self.header)
        for _ in range(3):           # the file may come and go under a concurrent sweep
            try:
                if not self.path.exists():
                    fd = _create_locked(self.path, head)
                    if fd is not None:
                        return fd
                fd = os.open(self.path, _FLAGS)
            except FileNotFoundError:
                continue
            except OSError as exc:
                raise ParameterError("out", str(self.path), "must be a writable file "
                                     f"({exc.strerror or type(exc).__name__})") from None
            try:
                self._lock_existing(fd)
                self._adopt(fd, resume, head)
            except BaseException:
                os.close(fd)
                raise
            return fd
        raise ParameterError("out", str(self.path), "keeps appearing and disappearing "
                             "(another program is writing it); use another --out")

    def _lock_existing(self, fd: int) -> None:
        for attempt in range(_LOCK_TRIES):   # a killed sweep's lock goes with its process
            if _try_lock(fd):
                return
            time.sleep(0.1)
        raise ParameterError("out", str(self.path), "is being written by another sweep "
                             "(locked); wait for it or use another --out")

    def _adopt(self, fd: int, resume: bool, head: bytes) -> None:
        """Under the lock: start an empty file, refuse a full one, or resume it."""
        size = os.fstat(fd).st_size
        data = os.pread(fd, size, 0) if size else b""
        if not data.strip(b"\0 \t\r\n"):     # empty (or only a torn nothing): ours to start
            os.ftruncate(fd, 0)
            _write_all(fd, head)
            return
        if not resume:
            raise _exists(self.path)
        self.done, keep = self._read(data)
        if keep < len(data):         # a torn or malformed last line: cut it off
            os.ftruncate(fd, keep)
            os.fsync(fd)
        if keep == 0:                # not even the header was whole
            _write_all(fd, head)

    def _read(self, data: bytes) -> tuple[dict[int, dict], int]:
        def refuse(rule):
            return ParameterError("resume", str(self.path), rule + "; use another --out")

        def header_of(header):
            if header != self.header:
                found = _keys_of(header)
                if found is not None and not found[1]:
                    raise refuse("was written before sweeps had a cause column "
                                 "(linear_engine 0.1): it cannot be resumed")
                raise refuse(f"its header does not match this sweep (it has columns "
                             f"{', '.join(header[:6])}, ...; this sweep writes "
                             f"{', '.join(self.header[:6])}, ...: another grid or problem)")
            return header
        try:
            parsed = _parse(data, header_of)
        except _Malformed as exc:
            raise refuse(str(exc)) from None
        if parsed is None:           # only a torn header: start over
            return {}, 0
        done: dict[int, dict] = {}
        n_points = self.grid.n_points
        for n, row in parsed.rows:
            i = row["index"]
            if not 0 <= i < n_points or any(row[k] != v for k, v in self.grid.point(i).items()):
                raise refuse(f"line {n} (index {i}) does not match this sweep's grid")
            if i in done:
                raise refuse(f"index {i} appears twice (line {n})")
            done[i] = row
        for n, row in parsed.rows:   # the grid matched: the rest of the definition?
            if row["sweep_id"] != self.sweep_id:
                raise refuse(f"line {n} was written by another sweep (sweep_id "
                             f"{row['sweep_id']}, this sweep {self.sweep_id}: the parameters, "
                             "grid, method, tol or options differ)")
        return done, parsed.keep

    def write(self, row: Mapping[str, Any]) -> None:
        """Append ``row`` (a dict with every column) and fsync it."""
        self.write_rows([row])

    def write_rows(self, rows) -> None:
        """Append ``rows`` (dicts with every column) in one write and fsync them."""
        _write_all(self.fd, b"".join(csv_line([row[c] for c in self.header]) for row in rows))

    def close(self) -> None:
        os.close(self.fd)            # releases the lock
