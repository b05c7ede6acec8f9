"""Design maps: ``lam*`` and the stroke's output over a grid of operating points.

    table = le.sweep(p, {"q_in": np.linspace(10, 30, 40), "x_m": np.linspace(0.024, 0.04, 25)},
                     out="map.csv", workers=2)

``grid`` maps parameter keys to 1-D value sequences; the points are their
full Cartesian product, numbered in C order (the last key varies fastest;
``index`` is the flat position). Each point is ``solve(p.replace(**point),
method, ...)``, warm-started from a neighbour: the point one step back along
the last key (else along the one before, ...), when it converged earlier in
the same chunk or is already in the CSV on a resume, its ``lam`` extrapolated
linearly through the point two steps back when that one is known too
(Newton on the 1000-point benchmark map: 3.0 strokes a point, 3.2 from the
neighbour alone, 3.9 from ``lam0``); otherwise from ``lam0``. Every start is
clipped into the point's ``[lam_min, lam_max]``.

A point that fails -- not converged, an ``IntegrationError``, a
``ParameterError`` from an invalid combination such as ``x_m <= x_s`` -- is
a row with ``converged = false`` and its message; the sweep goes on.

The CSV (``out``): one header line, then one line per point, appended,
flushed and fsync'd as each point's row reaches the writing process, in the
order the points finish (sort by ``index``). Columns: ``index``, the swept
keys, then :data:`RESULT_COLUMNS`. ``sweep_id`` is a fingerprint of
everything that defines the answers (the unswept parameters, the grid, the
method, ``tol``, the method's options and the integrator options; not
``lam0``, the workers or the backend). ``resume=True`` keeps the finished
rows (a partial last line, from a kill, is truncated), checks that they
belong to this sweep (header, ``sweep_id``, index and values of each point;
else ``ParameterError``) and computes only the missing points: no finished
point is lost or repeated. An existing non-empty ``out`` without ``resume``
is refused. The file is locked (``fcntl.lockf``) while a sweep writes it.

Parallel (``backend="local"``): ``workers`` processes
(``concurrent.futures.ProcessPoolExecutor``) each solve chunks of contiguous
points (so warm starts work inside a chunk) and send every row to the parent
through a queue as soon as it is done; the parent writes it. Measured on the
2-core development machine (``benchmarks/sweep_throughput.py --casadi-map``,
1000 points, q_in x x_m on paper-eq3 with c_e = 40, newton, CSV included;
median of 3, on a machine shared with other jobs): serial 6.2 s (160
points/s), 2 processes 3.4 s (290 points/s, fork start; 3.1-3.4 s over
runs). The alternative, CasADi's ``Function.map(n, "thread", 2)`` over a
``rootfinder`` of free-time shooting built from CasADi alone (the library's
methods call back into Python, which holds the GIL, so only such a
pure-CasADi formulation can use threads), solved the same 1000 points at
85 points/s serial and 98 points/s with 2 threads: a third of the speed of
2 processes, and without the choice of method. So processes it is.

The pool forks where that is safe (Linux, no other thread in the calling
process) and spawns otherwise; with spawn (macOS, Windows, or a process that
runs threads) the calling script must guard its entry point with
``if __name__ == "__main__":``, as for any ``multiprocessing`` program.

``backend="dask"`` sends the chunks to a dask.distributed cluster
(``scheduler``: its address or a ``distributed.Client``); chunks are smaller
there (at most 16 points) and their rows are written as each chunk returns.
Start its workers with one thread each (``dask worker ADDRESS --nthreads 1
--nworkers N``): the solves hold the GIL.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import queue as queue_mod
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .params import EngineParams, ParameterError, check_int

__all__ = ["sweep", "parse_grid", "parse_grid_item", "read_sweep", "to_array", "SweepTable",
           "RESULT_COLUMNS", "columns"]

#: The columns after ``index`` and the swept keys, in CSV order.
RESULT_COLUMNS = ("lam", "x_max", "residual", "converged", "iterations", "n_sim", "energy_out",
                  "power", "t_turn", "frequency", "lam0", "time_s", "message", "sweep_id")
_INT_COLUMNS = ("index", "iterations", "n_sim")
_TEXT_COLUMNS = ("message", "sweep_id")
_GRID_FORM = "KEY=START:STOP:NUM (linspace) or KEY=V1,V2,..."
#: Chunks per worker of the local pool (load balance against cold starts at chunk edges).
_CHUNKS_PER_WORKER = 4
#: Largest chunk sent to a dask cluster (its rows are written when the chunk returns).
_DASK_CHUNK = 16
_WARM = True


# -- the grid --------------------------------------------------------------------------
def parse_grid_item(item: str) -> tuple[str, list[float]]:
    """``"KEY=START:STOP:NUM"`` or ``"KEY=V1,V2,..."`` -> ``(KEY, values)``.

    ``START:STOP:NUM`` is ``numpy.linspace(START, STOP, NUM)`` with ``NUM`` an
    integer >= 1. The key must be a parameter key.

    Raises
    ------
    ParameterError
        Naming ``--grid KEY`` (or ``--grid`` without a key), the text and the rule.
    """
    key, sep, text = str(item).partition("=")
    key, text = key.strip(), text.strip()
    if not sep or not key:
        raise ParameterError("--grid", item, f"must have the form {_GRID_FORM}, "
                             "e.g. x_m=0.024:0.04:25")
    name = f"--grid {key}"
    valid = EngineParams.keys()
    if key not in valid:
        raise ParameterError(name, text, f"unknown key; valid keys: {', '.join(valid)}")
    if not text:
        raise ParameterError(name, text, f"needs values: {_GRID_FORM}")

    def number(part, what):
        try:
            v = float(part)
        except ValueError:
            raise ParameterError(name, text, f"{what} {part.strip()!r} is not a number "
                                 f"(the form is {_GRID_FORM})") from None
        if not math.isfinite(v):
            raise ParameterError(name, text, f"{what} {part.strip()!r} must be finite")
        return v

    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ParameterError(name, text, f"must be START:STOP:NUM (three fields), "
                                 f"e.g. {key}=0.024:0.04:25")
        start, stop = number(parts[0], "START"), number(parts[1], "STOP")
        try:
            num = int(parts[2])
        except ValueError:
            num = 0
        if num < 1:
            raise ParameterError(name, text, f"NUM {parts[2].strip()!r} must be an integer >= 1")
        return key, [float(v) for v in np.linspace(start, stop, num)]
    return key, [number(part, "value") for part in text.split(",")]


def parse_grid(items: Iterable[str]) -> dict[str, list[float]]:
    """Several ``--grid`` items -> ``{key: values}`` in the order given (a key only once)."""
    grid: dict[str, list[float]] = {}
    for item in items:
        key, values = parse_grid_item(item)
        if key in grid:
            raise ParameterError(f"--grid {key}", item, "is given twice; one --grid per key")
        grid[key] = values
    if not grid:
        raise ParameterError("--grid", None, f"is required: {_GRID_FORM}")
    return grid


def _check_grid(grid: Mapping[str, Any]) -> dict[str, tuple[float, ...]]:
    if not isinstance(grid, Mapping) or not grid:
        raise ParameterError("grid", grid, "must be a non-empty mapping of parameter keys "
                             "to 1-D value sequences")
    valid = EngineParams.keys()
    out: dict[str, tuple[float, ...]] = {}
    for key, values in grid.items():
        if key not in valid:
            raise ParameterError(str(key), values, f"unknown key; valid keys: {', '.join(valid)}")
        if isinstance(values, (str, bytes)):
            raise ParameterError(key, values, "must be a 1-D sequence of numbers "
                                 "(parse text with parse_grid)")
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(key, values, "must be a 1-D sequence of numbers") from None
        if arr.ndim != 1 or arr.size == 0:
            raise ParameterError(key, values, "must be a non-empty 1-D sequence of numbers")
        if not np.all(np.isfinite(arr)):
            raise ParameterError(key, values, "every grid value must be a finite number")
        out[key] = tuple(float(v) for v in arr.tolist())
    return out


def columns(keys: Sequence[str]) -> tuple[str, ...]:
    """The CSV header of a sweep over ``keys``."""
    return ("index", *keys, *RESULT_COLUMNS)


# -- one chunk of points (runs in the workers) ----------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Job:
    """Everything a worker needs to solve points of one sweep (picklable)."""

    p: EngineParams
    grid: tuple                 # ((key, (values...)), ...) in grid order
    method: str
    lam0: float
    tol: float
    options: tuple              # ((key, value), ...)
    sim_options: Any
    sweep_id: str

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.grid)

    def point(self, index: int) -> dict[str, float]:
        multi = np.unravel_index(index, self.shape)
        return {k: vals[i] for (k, vals), i in zip(self.grid, multi)}


def _neighbours(index: int, shape: tuple[int, ...]) -> list[tuple[int, int | None]]:
    """``(one step back, two steps back or None)`` along the last axis, then the one before, ..."""
    multi = np.unravel_index(index, shape)
    strides = np.cumprod((shape[1:] + (1,))[::-1])[::-1]
    return [(index - int(strides[a]), index - 2 * int(strides[a]) if multi[a] > 1 else None)
            for a in range(len(shape) - 1, -1, -1) if multi[a] > 0]


def _warm_start(index: int, shape, lams: Mapping[int, float], lam0: float) -> float:
    """The start of point ``index``: the first neighbour with a converged ``lam``, extrapolated
    linearly through the point two steps back where that one is known too; else ``lam0``."""
    for one, two in _neighbours(index, shape):
        if one in lams:
            if two is not None and two in lams:
                return 2.0 * lams[one] - lams[two]
            return lams[one]
    return lam0


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _solve_point(job: _Job, index: int, lam_start: float) -> dict:
    from .solvers import solve

    t0 = time.perf_counter()
    values = job.point(index)
    row: dict[str, Any] = {"index": index, **values}
    nan = math.nan
    res = dict(lam=nan, x_max=nan, residual=nan, converged=False, iterations=0, n_sim=0,
               energy_out=nan, power=nan, t_turn=nan, frequency=nan, lam0=lam_start)
    try:
        q = job.p.replace(**values)
        lam_start = min(max(lam_start, q.lam_min), q.lam_max)
        res["lam0"] = lam_start
        r = solve(q, job.method, lam0=lam_start, tol=job.tol, sim_options=job.sim_options,
                  **dict(job.options))
        res.update(lam=r.lam, x_max=r.x_max, residual=r.residual, converged=bool(r.converged),
                   iterations=int(r.iterations), n_sim=int(r.n_sim), energy_out=r.energy_out,
                   power=r.power if math.isfinite(r.t_turn) else nan, t_turn=r.t_turn,
                   frequency=r.frequency)
        message = r.message
    except Exception as exc:        # a failed point is a row, never the end of the sweep
        message = f"{type(exc).__name__}: {exc}"
    row.update(res)
    row["time_s"] = time.perf_counter() - t0
    row["message"] = _one_line(message)
    row["sweep_id"] = job.sweep_id
    return row


def _solve_chunk(job: _Job, indices: Sequence[int], known: Mapping[int, float],
                 emit: Callable[[dict], None] | None = None) -> list[dict]:
    """Solve ``indices`` in order, each warm-started from a solved neighbour.

    ``known`` holds converged ``lam`` of points solved elsewhere (e.g. rows
    already in the CSV). ``emit(row)`` is called as each point finishes.
    """
    lams = dict(known)
    rows = []
    shape = job.shape
    for index in indices:
        start = _warm_start(index, shape, lams, job.lam0) if _WARM else job.lam0
        row = _solve_point(job, index, start)
        if row["converged"]:
            lams[index] = row["lam"]
        if emit is not None:
            emit(row)
        rows.append(row)
    return rows


# -- process pool workers ---------------------------------------------------------------------
_QUEUE = None


def _worker_init(q, parent_pid: int) -> None:
    """Pool worker start: the row queue; Ctrl-C is the parent's to handle; die with the parent."""
    import signal

    global _QUEUE
    _QUEUE = q
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():                  # the parent killed (kill -9): do not compute on as an orphan
        while True:
            time.sleep(0.25)
            if os.getppid() != parent_pid:
                os._exit(1)
    threading.Thread(target=watch, daemon=True).start()
    q.put(("pid", os.getpid()))


def _pool_chunk(job: _Job, indices: Sequence[int], known: Mapping[int, float]) -> int:
    _solve_chunk(job, indices, known, emit=lambda row: _QUEUE.put(("row", row)))
    return len(indices)


# -- the CSV ---------------------------------------------------------------------------------------
def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv_line(fields: Sequence) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_fmt(v) for v in fields])
    return buf.getvalue().encode("utf-8")


def _parse_row(header: Sequence[str], fields: Sequence[str]) -> dict:
    row: dict[str, Any] = {}
    for name, text in zip(header, fields):
        if name in _INT_COLUMNS:
            row[name] = int(text)
        elif name == "converged":
            if text not in ("true", "false"):
                raise ValueError(f"converged = {text!r}")
            row[name] = text == "true"
        elif name in _TEXT_COLUMNS:
            row[name] = text
        else:
            row[name] = float(text)
    return row


def read_sweep(path: str | os.PathLike) -> "SweepTable":
    """The rows of a sweep CSV, sorted by ``index``, with their types (as ``sweep`` returns).

    A partial last line (no newline: a sweep killed while writing) is left out.
    """
    data = Path(path).read_bytes()
    lines = data[: data.rfind(b"\n") + 1].decode("utf-8").splitlines()
    if not lines:
        raise ParameterError("file", str(path), "has no header line (not a sweep CSV)")
    header = next(csv.reader([lines[0]]))
    try:
        keys = tuple(header[1: len(header) - len(RESULT_COLUMNS)])
        if tuple(header) != columns(keys):
            raise ValueError
        rows = [_parse_row(header, f) for f in csv.reader(lines[1:])]
    except (ValueError, IndexError):
        raise ParameterError("file", str(path), "is not a sweep CSV written by linear_engine "
                             "(header or a row does not parse)") from None
    table = SweepTable(sorted(rows, key=lambda r: r["index"]))
    table.keys, table.out = keys, Path(path)
    # The grid's values in their order (first appearance by index; complete for a full sweep).
    table.grid = {k: list(dict.fromkeys(r[k] for r in table)) for k in keys}
    table.sweep_id = table[0]["sweep_id"] if table else ""
    return table


class _Sink:
    """The CSV, locked, appended and fsync'd one row at a time."""

    def __init__(self, path: Path, job: _Job, resume: bool, n_points: int):
        self.path = path
        self.header = columns(job.keys)
        if path.is_dir():
            raise ParameterError("out", str(path), "must be a file name, not a folder")
        try:
            exists = path.exists() and path.stat().st_size > 0
        except OSError as exc:
            raise ParameterError("out", str(path), f"must be a writable file ({exc.strerror})") \
                from None
        if exists and not resume:
            raise ParameterError("out", str(path), "exists; use --resume or another --out")
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        except OSError as exc:
            raise ParameterError("out", str(path), f"must be a writable file ({exc.strerror})") \
                from None
        try:
            self._lock()
            self.done = self._read_existing(job, n_points) if exists else {}
            if not self.done and os.fstat(self.fd).st_size == 0:
                self._write(_csv_line(self.header))
        except BaseException:
            os.close(self.fd)
            raise

    def _lock(self):
        try:
            import fcntl
        except ImportError:          # pragma: no cover - not POSIX
            return
        for attempt in range(20):    # a killed sweep's lock goes with its process
            try:
                fcntl.lockf(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return
            except OSError:
                time.sleep(0.1)
        raise ParameterError("out", str(self.path), "is being written by another sweep "
                             "(locked); wait for it or use another --out")

    def _read_existing(self, job: _Job, n_points: int) -> dict[int, dict]:
        size = os.fstat(self.fd).st_size
        os.lseek(self.fd, 0, os.SEEK_SET)
        data = os.read(self.fd, size) if size else b""
        keep = data.rfind(b"\n") + 1
        if keep < len(data):         # a partial last line, from a kill while writing: drop it
            os.ftruncate(self.fd, keep)
            os.fsync(self.fd)
            data = data[:keep]
        if not data:
            return {}

        def refuse(rule):
            return ParameterError("resume", str(self.path), rule + "; use another --out")
        try:
            lines = data.decode("utf-8").splitlines()
        except UnicodeDecodeError:
            raise refuse("is not a sweep CSV (not UTF-8 text)") from None
        header = tuple(next(csv.reader([lines[0]])))
        if header != self.header:
            raise refuse(f"its header does not match this sweep (it has columns "
                         f"{', '.join(header[:6])}, ...; this sweep writes "
                         f"{', '.join(self.header[:6])}, ...: another grid)")
        done: dict[int, dict] = {}
        for n, fields in enumerate(csv.reader(lines[1:]), start=2):
            try:
                if len(fields) != len(header):
                    raise ValueError
                row = _parse_row(header, fields)
            except ValueError:
                raise refuse(f"line {n} is malformed") from None
            i = row["index"]
            if not 0 <= i < n_points or any(row[k] != v for k, v in job.point(i).items()):
                raise refuse(f"line {n} (index {i}) does not match this sweep's grid")
            if i in done:
                raise refuse(f"index {i} appears twice (line {n})")
            done[i] = row
        for n, row in enumerate(done.values(), start=2):   # the grid matched: the rest?
            if row["sweep_id"] != job.sweep_id:
                raise refuse(f"line {n} was written by another sweep (sweep_id "
                             f"{row['sweep_id']}, this sweep {job.sweep_id}: the parameters, "
                             "grid, method, tol or options differ)")
        return done

    def _write(self, data: bytes):
        while data:
            n = os.write(self.fd, data)
            data = data[n:]
        os.fsync(self.fd)

    def write(self, row: dict):
        self._write(_csv_line([row[c] for c in self.header]))

    def close(self):
        os.close(self.fd)


# -- the table ---------------------------------------------------------------------------------------
class SweepTable(list):
    """The rows of a sweep (a list of dicts, sorted by ``index``) and how it ran.

    Attributes
    ----------
    keys : tuple of str
        The swept keys, in grid order.
    grid : dict
        ``{key: values}``.
    out : Path or None
        The CSV.
    n_resumed, n_computed : int
        Rows kept from the CSV, rows computed by this call.
    elapsed_s : float
        Wall time of this call, s.
    workers : int
        Processes (local) or cluster threads (dask) used.
    backend : str
    sweep_id : str
    """

    keys: tuple = ()
    grid: dict = {}
    out: Path | None = None
    n_resumed: int = 0
    n_computed: int = 0
    elapsed_s: float = math.nan
    workers: int = 1
    backend: str = "local"
    sweep_id: str = ""

    @property
    def all_converged(self) -> bool:
        return all(r["converged"] for r in self)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self if not r["converged"]]

    def to_array(self) -> np.ndarray:
        return to_array(self)


def to_array(rows: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """The rows as a NumPy structured array (one field per column, in column order)."""
    if not rows:
        return np.zeros(0, dtype=[("index", "i8")])
    names = list(rows[0])
    dtype = []
    for name in names:
        if name in _INT_COLUMNS:
            dtype.append((name, "i8"))
        elif name == "converged":
            dtype.append((name, "?"))
        elif name in _TEXT_COLUMNS:
            dtype.append((name, f"U{max(1, max(len(r[name]) for r in rows))}"))
        else:
            dtype.append((name, "f8"))
    return np.array([tuple(r[n] for n in names) for r in rows], dtype=dtype)


# -- the sweep -----------------------------------------------------------------------------------------
def _fingerprint(p: EngineParams, grid: Mapping[str, tuple], method: str, tol: float,
                 options: Mapping[str, Any], sim_options) -> str:
    from .stroke import SimOptions
    doc = {"params": {k: repr(v) for k, v in p.to_dict().items() if k not in grid},
           "grid": [[k, [repr(v) for v in vals]] for k, vals in grid.items()],
           "method": method, "tol": repr(float(tol)),
           "options": [[k, repr(options[k])] for k in sorted(options)],
           "sim_options": repr(sim_options or SimOptions())}
    return hashlib.sha256(json.dumps(doc).encode()).hexdigest()[:16]


def _local_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _chunks(indices: Sequence[int], n_chunks: int) -> list[list[int]]:
    n_chunks = max(1, min(n_chunks, len(indices)))
    size = math.ceil(len(indices) / n_chunks)
    return [list(indices[i:i + size]) for i in range(0, len(indices), size)]


def _known_for(chunk: Sequence[int], lam_known: Mapping[int, float], shape) -> dict[int, float]:
    inside = set(chunk)
    return {j: lam_known[j] for i in chunk for pair in _neighbours(i, shape) for j in pair
            if j is not None and j not in inside and j in lam_known}


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    class _Bar(tqdm):
        monitor_interval = 0      # no monitor thread (the pool may fork after a sweep)

    on = bool(enabled) and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    return _Bar(total=total, initial=initial, unit="pt", desc="sweep", file=sys.stderr,
                disable=not on, dynamic_ncols=True, smoothing=0.1)


def sweep(p: EngineParams, grid: Mapping[str, Sequence[float]], method: str = "newton",
          workers: int | None = None, out: str | os.PathLike | None = None,
          resume: bool = False, progress: bool = False, backend: str = "local",
          scheduler: Any = None, **solve_options) -> SweepTable:
    """``lam*`` (and x_max, energy_out, power, t_turn, frequency) at every point of ``grid``.

    Parameters
    ----------
    p : EngineParams
        The base parameters; each point replaces the swept keys.
    grid : mapping of str to 1-D sequences
        Parameter keys to values; the points are the full Cartesian product
        (last key fastest). See :func:`parse_grid` for the text form.
    method : str
        One of ``METHODS`` (default ``"newton"``).
    workers : int, optional
        Local processes (default: every local core; 1 runs in this process).
        Ignored by ``backend="dask"``.
    out : str or Path, optional
        The CSV (see the module docstring). None: no file.
    resume : bool
        Keep the finished rows of ``out`` and compute only the others.
    progress : bool
        A tqdm progress bar (rate, ETA) on stderr, when stderr is a terminal.
    backend : {"local", "dask"}
    scheduler : str or distributed.Client
        The dask scheduler's address (or a connected client); ``backend="dask"`` only.
    **solve_options
        ``lam0`` (the start of a point without a solved neighbour, default
        1.0), ``tol`` (default ``DEFAULT_TOL``), ``sim_options`` and the
        method's options (``options_of(method)``).

    Returns
    -------
    SweepTable
        The rows, sorted by ``index`` (the CSV's rows, when ``out`` is given).

    Raises
    ------
    ParameterError
        On a bad grid, method, option, ``lam0``/``tol``, ``workers``,
        backend or scheduler; an existing ``out`` without ``resume``; an
        ``out`` of another sweep on ``resume``.
    KeyboardInterrupt
        Passed on after the workers are stopped; the CSV keeps every finished row.
    """
    from .solvers import DEFAULT_TOL, check_inputs

    t_start = time.perf_counter()
    if not isinstance(p, EngineParams):
        raise ParameterError("p", p, "must be an EngineParams")
    g = _check_grid(grid)
    lam0 = solve_options.pop("lam0", 1.0)
    tol = solve_options.pop("tol", DEFAULT_TOL)
    sim_options = solve_options.pop("sim_options", None)
    check_inputs(p, method, lam0, tol, solve_options)
    if backend not in ("local", "dask"):
        raise ParameterError("backend", backend, "must be 'local' or 'dask'")
    if backend == "local":
        if scheduler is not None:
            raise ParameterError("scheduler", scheduler, "needs backend 'dask'")
        if workers is None:
            workers = _local_cores()
        check_int("workers", workers, 1)
    elif scheduler is None:
        raise ParameterError("scheduler", None, "is required with backend 'dask' "
                             "(the address of a dask scheduler, e.g. tcp://host:8786)")
    if resume and out is None:
        raise ParameterError("resume", True, "needs out (the CSV to resume)")

    sid = _fingerprint(p, g, method, tol, solve_options, sim_options)
    job = _Job(p, tuple(g.items()), method, float(lam0), float(tol),
               tuple(solve_options.items()), sim_options, sid)
    n_points = math.prod(job.shape)
    client, own_client = _dask_client(scheduler) if backend == "dask" else (None, False)
    try:
        sink = _Sink(Path(out), job, resume, n_points) if out is not None else None
    except BaseException:
        if own_client:
            client.close()
        raise
    try:
        done = dict(sink.done) if sink is not None else {}
        todo = [i for i in range(n_points) if i not in done]
        lam_known = {i: r["lam"] for i, r in done.items() if r["converged"]}
        results: dict[int, dict] = dict(done)
        bar_state = {"failed": sum(not r["converged"] for r in done.values())}
        bar = None

        def receive(row):
            results[row["index"]] = row
            if sink is not None:
                sink.write(row)
            if bar is not None:
                if not row["converged"]:
                    bar_state["failed"] += 1
                    bar.set_postfix(failed=bar_state["failed"], refresh=False)
                bar.update(1)

        def make_bar():
            nonlocal bar
            bar = _progress_bar(n_points, len(done), progress)
            if bar_state["failed"]:
                bar.set_postfix(failed=bar_state["failed"], refresh=False)

        try:
            if not todo:
                used = 0
            elif backend == "dask":
                used = _run_dask(job, todo, lam_known, client, receive, make_bar)
            elif workers == 1 or len(todo) == 1:
                make_bar()
                _solve_chunk(job, todo, lam_known, emit=receive)
                used = 1
            else:
                used = _run_pool(job, todo, lam_known, min(workers, len(todo)), receive,
                                 make_bar)
        finally:
            if bar is not None:
                bar.close()
    finally:
        if sink is not None:
            sink.close()
        if own_client:
            client.close()
    table = SweepTable(results[i] for i in sorted(results))
    table.keys, table.grid, table.out = job.keys, {k: list(v) for k, v in g.items()}, \
        (Path(out) if out is not None else None)
    table.n_resumed, table.n_computed = len(done), len(todo)
    table.elapsed_s = time.perf_counter() - t_start
    table.workers, table.backend, table.sweep_id = max(used, 1), backend, sid
    return table


def _mp_context():
    """fork where it is safe (no other thread in this process: faster start), else spawn."""
    import multiprocessing as mp
    if "fork" in mp.get_all_start_methods() and threading.active_count() == 1:
        return mp.get_context("fork")
    return mp.get_context("spawn")


def _run_pool(job: _Job, todo: list[int], lam_known, workers: int, receive, make_bar) -> int:
    import signal
    from concurrent.futures import ProcessPoolExecutor

    ctx = _mp_context()
    q = ctx.Queue()
    pids: list[int] = []
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(q, os.getpid()))
    ok = False
    try:
        chunks = _chunks(todo, workers * _CHUNKS_PER_WORKER)
        futures = [ex.submit(_pool_chunk, job, c, _known_for(c, lam_known, job.shape))
                   for c in chunks]
        make_bar()                 # after the fork: the bar's thread is not copied
        received, expected = 0, len(todo)
        while received < expected:
            try:
                kind, item = q.get(timeout=0.2)
            except queue_mod.Empty:
                bad = next((f for f in futures if f.done() and f.exception() is not None), None)
                if bad is not None:
                    _drain(q, receive, pids)
                    exc = bad.exception()
                    raise RuntimeError(f"a sweep worker failed ({type(exc).__name__}: "
                                       f"{_one_line(exc)}); the CSV holds every finished "
                                       "point: run again with resume") from exc
                continue
            if kind == "pid":
                pids.append(item)
            else:
                receive(item)
                received += 1
        ok = True
    finally:
        if ok:
            ex.shutdown(wait=True)
        else:                       # Ctrl-C or a failure: stop the workers now
            pids = set(pids) | set(getattr(ex, "_processes", None) or ())
            ex.shutdown(wait=False, cancel_futures=True)
            for pid in pids:
                try:
                    os.kill(pid, signal.SIGTERM)
                except OSError:
                    pass
        q.close()
        q.join_thread()
    return workers


def _drain(q, receive, pids, idle: float = 0.5) -> None:
    """Write the rows still in flight from workers that finished their points."""
    while True:
        try:
            kind, item = q.get(timeout=idle)
        except queue_mod.Empty:
            return
        if kind == "pid":
            pids.append(item)
        else:
            receive(item)


def _dask_client(scheduler):
    """``(client, owned)``: a connected ``distributed.Client`` for ``scheduler``."""
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError("backend", "dask", "needs dask.distributed: "
                             "pip install 'linear_engine[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        # The connect timeout is dask's (distributed.comm.timeouts.connect, 30 s by default).
        return Client(scheduler, set_as_default=False), True
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ParameterError("scheduler", scheduler, "must be the address of a running "
                             f"dask scheduler ({_one_line(exc) or type(exc).__name__})") from None


def _run_dask(job: _Job, todo: list[int], lam_known, client, receive, make_bar) -> int:
    from distributed import as_completed

    futures, ok = [], False
    try:
        threads = max(1, sum(client.nthreads().values()))
        n_chunks = max(threads * _CHUNKS_PER_WORKER, math.ceil(len(todo) / _DASK_CHUNK))
        chunks = _chunks(todo, n_chunks)
        futures = [client.submit(_solve_chunk, job, c, _known_for(c, lam_known, job.shape),
                                 pure=False) for c in chunks]
        make_bar()
        for fut in as_completed(futures, loop=client.loop):
            for row in fut.result():
                receive(row)
        ok = True
        return threads
    finally:
        if futures and not ok:        # Ctrl-C or a failure: do not leave work on the cluster
            client.cancel(futures)
