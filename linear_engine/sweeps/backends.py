"""Where the chunks of a sweep run: this process, a local process pool, or a dask cluster.

Each backend solves the points ``todo`` in chunks of contiguous points (so
warm starts work inside a chunk) and hands every row to ``receive`` in the
calling process, which writes it. A backend that fails part-way (a worker
that dies, a cluster that goes away) raises :class:`BackendError`; the rows
received so far are written, so the sweep can be resumed.

``local``: ``workers`` processes (``concurrent.futures.ProcessPoolExecutor``)
send every row to the parent through a queue as soon as it is done. Each
worker watches its parent and exits when the parent is gone (kill -9), so no
orphan computes on. The pool forks where that is safe (Linux, no other thread
in the calling process) and spawns otherwise; with spawn (macOS, Windows, or
a process that runs threads) the calling script must guard its entry point
with ``if __name__ == "__main__":``, as for any ``multiprocessing`` program.
Processes, not threads: the library's methods call back into Python, which
holds the GIL (``benchmarks/sweep_throughput.py --casadi-map`` measures the
threaded alternative).

``dask``: the chunks go to a dask.distributed cluster (its scheduler's
address or a ``distributed.Client``); chunks are smaller there (at most
:data:`DASK_CHUNK` points) and their rows are written as each chunk returns.
Start its workers with one thread each (``dask worker ADDRESS --nthreads 1
--nworkers N``): the solves hold the GIL.
"""
from __future__ import annotations

import math
import os
import queue as queue_mod
import threading
import time
from typing import Any, Callable, Mapping, Sequence

from ..params import ParameterError
from .points import Job, batched, solve_chunk
from .store import one_line

__all__ = ["BackendError", "local_cores", "mp_context", "run_serial", "run_local",
           "dask_client", "run_dask", "CHUNKS_PER_WORKER", "DASK_CHUNK"]

#: Chunks per worker (load balance against cold starts at chunk edges) of a per-point sweep
#: (a batched one gives each worker one block).
CHUNKS_PER_WORKER = 4
#: Largest chunk sent to a dask cluster (its rows are written when the chunk returns).
DASK_CHUNK = 16
#: Seconds a worker waits between checks that its parent is alive.
_WATCH_S = 0.25

Receive = Callable[[list], None]     # takes a list of rows (a wave's, or one)


class BackendError(RuntimeError):
    """A backend stopped part-way; every row received before is written."""


def local_cores() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def chunks(indices: Sequence[int], n_chunks: int) -> list[list[int]]:
    """``indices`` cut into at most ``n_chunks`` contiguous pieces of equal size."""
    n_chunks = max(1, min(n_chunks, len(indices)))
    size = math.ceil(len(indices) / n_chunks)
    return [list(indices[i:i + size]) for i in range(0, len(indices), size)]


def known_for(job: Job, chunk: Sequence[int], known: Mapping[int, tuple]) -> dict:
    """The known warm values (``lam``, ...) of the neighbours outside ``chunk`` that its
    points may start from."""
    inside = set(chunk)
    return {j: known[j] for i in chunk for pair in job.grid.neighbours(i) for j in pair
            if j is not None and j not in inside and j in known}


def run_serial(job: Job, todo: list[int], known, receive: Receive, make_bar) -> int:
    """Every point in this process, in order."""
    make_bar()
    solve_chunk(job, todo, known, emit=receive)
    return 1


# -- local processes ---------------------------------------------------------------------------
_QUEUE = None


def _worker_init(q, parent_pid: int) -> None:
    """Pool worker start: the row queue; Ctrl-C is the parent's to handle; die with the parent."""
    import signal

    global _QUEUE
    _QUEUE = q
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():                  # the parent killed (kill -9): do not compute on as an orphan
        while True:
            time.sleep(_WATCH_S)
            if os.getppid() != parent_pid:
                os._exit(1)
    threading.Thread(target=watch, daemon=True).start()
    q.put(("pid", os.getpid()))


def _pool_chunk(job: Job, indices: Sequence[int], known: Mapping[int, tuple]) -> int:
    solve_chunk(job, indices, known, emit=lambda rows: _QUEUE.put(("rows", rows)))
    return len(indices)


def mp_context():
    """fork where it is safe (no other thread in this process: faster start), else spawn."""
    import multiprocessing as mp
    if "fork" in mp.get_all_start_methods() and threading.active_count() == 1:
        return mp.get_context("fork")
    return mp.get_context("spawn")


def run_local(job: Job, todo: list[int], known, workers: int, receive: Receive,
              make_bar) -> int:
    """``workers`` local processes; returns ``workers``."""
    import signal
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp_context()
    q = ctx.Queue()
    pids: list[int] = []
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(q, os.getpid()))
    ok = False
    try:
        # Batched: one contiguous block a worker, so that its waves (along the last key)
        # are as wide as they can be; per point: more chunks balance the load.
        n_chunks = workers if batched(job) else workers * CHUNKS_PER_WORKER
        futures = [ex.submit(_pool_chunk, job, c, known_for(job, c, known))
                   for c in chunks(todo, n_chunks)]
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
                    raise BackendError(f"a sweep worker failed ({type(exc).__name__}: "
                                       f"{one_line(exc)})") from exc
                continue
            if kind == "pid":
                pids.append(item)
            else:
                receive(item)
                received += len(item)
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


def _drain(q, receive: Receive, pids: list, idle: float = 0.5) -> None:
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


# -- dask ----------------------------------------------------------------------------------------
def dask_client(scheduler: Any):
    """``(client, owned)``: a connected ``distributed.Client`` for ``scheduler``.

    Raises
    ------
    ParameterError
        ``backend`` without dask.distributed installed; ``scheduler`` not reachable.
    """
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
                             f"dask scheduler ({one_line(exc) or type(exc).__name__})") from None


def close_client(client) -> None:
    """Close a client this sweep opened, also when its scheduler is gone."""
    try:
        client.close(timeout=5)
    except Exception:               # a dead scheduler: nothing left to close cleanly
        pass


def run_dask(job: Job, todo: list[int], known, client, receive: Receive, make_bar) -> int:
    """The chunks on the cluster of ``client``; returns the cluster's threads."""
    from distributed import as_completed

    futures, ok = [], False
    try:
        threads = _on_cluster(lambda: max(1, sum(client.nthreads().values())))
        n_chunks = max(threads * CHUNKS_PER_WORKER, math.ceil(len(todo) / DASK_CHUNK))
        futures = _on_cluster(lambda: [
            client.submit(solve_chunk, job, c, known_for(job, c, known), pure=False)
            for c in chunks(todo, n_chunks)])
        make_bar()
        done = _on_cluster(lambda: as_completed(futures, loop=client.loop))
        while (fut := _on_cluster(lambda: next(done, None))) is not None:
            receive(list(_on_cluster(fut.result)))  # outside: a failed write is the CSV's
        ok = True
        return threads
    finally:
        if futures and not ok:        # Ctrl-C or a failure: do not leave work on the cluster
            try:
                client.cancel(futures)
            except Exception:         # the scheduler is gone: so is the work
                pass


def _on_cluster(call: Callable[[], Any]) -> Any:
    """``call()``; what the cluster raises (a scheduler or worker gone, a cancelled future,
    a lost connection) as a BackendError."""
    try:
        return call()
    except Exception as exc:
        raise BackendError(f"the dask cluster failed ({type(exc).__name__}: "
                           f"{one_line(exc) or 'no detail'})") from exc
