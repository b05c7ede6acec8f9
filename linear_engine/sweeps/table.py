"""The result of a sweep: its rows and how it ran."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from .store import BOOL_COLUMNS, INT_COLUMNS, TEXT_COLUMNS

__all__ = ["SweepTable", "to_array"]


@dataclasses.dataclass(frozen=True)
class SweepTable:
    """The rows of a sweep, sorted by ``index``, and how it ran.

    A sequence of row dicts: ``len(t)``, ``t[i]``, ``for row in t``. Each row
    holds ``index``, the swept keys and the problem's result columns
    (:data:`~linear_engine.sweeps.store.RESULT_COLUMNS` for the stroke,
    :func:`~linear_engine.sweeps.problems.cycle_columns` for the cycle).

    Attributes
    ----------
    rows : tuple of dict
    grid : dict of str to tuple of float
        ``{key: values}`` in grid order.
    out : Path or None
        The CSV.
    n_resumed, n_computed : int
        Rows kept from the CSV, rows computed by this call.
    elapsed_s : float
        Wall time of this call, s (nan for a table read from a file).
    workers : int
        Processes (local) or cluster threads (dask) used (0: none, or unknown).
    backend : str
        ``"local"`` or ``"dask"`` (``""`` for a table read from a file).
    sweep_id : str
        The fingerprint of the sweep's definition (see :func:`~linear_engine.sweeps.sweep`).
    problem : str
        ``"stroke"`` or ``"cycle"``.
    free : str or None
        The cycle's free key (its column holds the value found); None for the stroke.
    """

    rows: tuple
    grid: Mapping[str, tuple]
    out: Path | None = None
    n_resumed: int = 0
    n_computed: int = 0
    elapsed_s: float = math.nan
    workers: int = 0
    backend: str = ""
    sweep_id: str = ""
    problem: str = "stroke"
    free: str | None = None

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[dict]:
        return iter(self.rows)

    def __getitem__(self, i):
        return self.rows[i]

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept keys, in grid order."""
        return tuple(self.grid)

    @property
    def n_points(self) -> int:
        """Points of the grid (``len(self)`` unless a file was read part-way)."""
        return math.prod(len(v) for v in self.grid.values())

    @property
    def failed(self) -> tuple[dict, ...]:
        """The rows that did not converge."""
        return tuple(r for r in self.rows if not r["converged"])

    @property
    def n_failed(self) -> int:
        return len(self.failed)

    @property
    def n_converged(self) -> int:
        return len(self.rows) - self.n_failed

    @property
    def all_converged(self) -> bool:
        """Every row converged (a command's exit 0)."""
        return self.n_failed == 0

    def to_array(self) -> np.ndarray:
        """The rows as a NumPy structured array (see :func:`to_array`)."""
        return to_array(self.rows)


def to_array(rows: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """The rows as a NumPy structured array (one field per column, in column order)."""
    rows = list(rows)
    if not rows:
        return np.zeros(0, dtype=[("index", "i8")])
    names = list(rows[0])
    dtype = []
    for name in names:
        if name in INT_COLUMNS:
            dtype.append((name, "i8"))
        elif name in BOOL_COLUMNS:
            dtype.append((name, "?"))
        elif name in TEXT_COLUMNS:
            dtype.append((name, f"U{max(1, max(len(r[name]) for r in rows))}"))
        else:
            dtype.append((name, "f8"))
    return np.array([tuple(r[n] for n in names) for r in rows], dtype=dtype)
