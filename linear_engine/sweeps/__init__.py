"""Design maps: ``lam*`` and the stroke's output over a grid of operating points.

    table = le.sweep(p, {"q_in": np.linspace(10, 30, 40), "x_m": np.linspace(0.024, 0.04, 25)},
                     out="map.csv", workers=2)

One concept a module:

- :mod:`~linear_engine.sweeps.grid`: grid specs (``KEY=START:STOP:NUM``), their
  checks, and how the points are numbered (C order, the last key fastest).
- :mod:`~linear_engine.sweeps.points`: one point's solve, warm-started from a
  solved neighbour, and a chunk of points in order (what runs in a worker).
- :mod:`~linear_engine.sweeps.store`: the resumable CSV (columns, rows as
  text, the locked and fsync'd writer, :func:`read_sweep`).
- :mod:`~linear_engine.sweeps.backends`: this process, a local process pool
  (with a watchdog against orphans), or a dask.distributed cluster.
- :mod:`~linear_engine.sweeps.table`: :class:`SweepTable`, the frozen result.
- :mod:`~linear_engine.sweeps.runner`: :func:`sweep` itself.

A sweep's answers do not depend on how it ran: serial, parallel, on dask,
interrupted and resumed, every point's ``lam`` agrees to what ``tol`` on
``x_max`` allows (``2 tol / |dx_max/dlam|``; warm starts differ at chunk
edges and after a resume, so not bitwise).
"""
from .backends import BackendError
from .grid import parse_grid, parse_grid_item
from .runner import sweep
from .store import RESULT_COLUMNS, columns, read_sweep
from .table import SweepTable, to_array

__all__ = ["sweep", "SweepTable", "parse_grid", "parse_grid_item", "read_sweep", "to_array",
           "RESULT_COLUMNS", "columns", "BackendError"]
