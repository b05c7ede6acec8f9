"""Grid specs: which parameter values a sweep visits, and how its points are numbered.

A grid maps parameter keys to 1-D value sequences; its points are their full
Cartesian product, numbered in C order (the last key varies fastest; a
point's ``index`` is its flat position).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping

import numpy as np

from ..params import EngineParams, ParameterError

__all__ = ["GRID_FORM", "Grid", "parse_grid", "parse_grid_item", "check_grid"]

#: The text form of one ``--grid`` item.
GRID_FORM = "KEY=START:STOP:NUM (linspace) or KEY=V1,V2,..."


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
        raise ParameterError("--grid", item, f"must have the form {GRID_FORM}, "
                             "e.g. x_m=0.024:0.04:25")
    name = f"--grid {key}"
    valid = EngineParams.keys()
    if key not in valid:
        raise ParameterError(name, text, f"unknown key; valid keys: {', '.join(valid)}")
    if not text:
        raise ParameterError(name, text, f"needs values: {GRID_FORM}")

    def number(part, what):
        try:
            v = float(part)
        except ValueError:
            raise ParameterError(name, text, f"{what} {part.strip()!r} is not a number "
                                 f"(the form is {GRID_FORM})") from None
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
        raise ParameterError("--grid", None, f"is required: {GRID_FORM}")
    return grid


def check_grid(grid: Mapping[str, Any]) -> dict[str, tuple[float, ...]]:
    """``grid`` as ``{key: (values...)}`` of finite floats, or a ParameterError naming the key."""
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


@dataclasses.dataclass(frozen=True)
class Grid:
    """A checked grid: ``axes`` = ``((key, (values...)), ...)`` in grid order (picklable)."""

    axes: tuple

    @classmethod
    def of(cls, grid: Mapping[str, Any]) -> "Grid":
        """The grid of a ``{key: values}`` mapping (checked by :func:`check_grid`)."""
        return cls(tuple(check_grid(grid).items()))

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.axes)

    @property
    def n_points(self) -> int:
        return math.prod(self.shape)

    def as_dict(self) -> dict[str, tuple[float, ...]]:
        return dict(self.axes)

    def point(self, index: int) -> dict[str, float]:
        """The swept values of point ``index``."""
        multi = np.unravel_index(index, self.shape)
        return {k: vals[i] for (k, vals), i in zip(self.axes, multi)}

    def neighbours(self, index: int) -> list[tuple[int, int | None]]:
        """``(one step back, two steps back or None)`` along the last axis, then the one
        before, ... (the axes along which ``index`` has a predecessor)."""
        shape = self.shape
        multi = np.unravel_index(index, shape)
        strides = np.cumprod((shape[1:] + (1,))[::-1])[::-1]
        return [(index - int(strides[a]), index - 2 * int(strides[a]) if multi[a] > 1 else None)
                for a in range(len(shape) - 1, -1, -1) if multi[a] > 0]
