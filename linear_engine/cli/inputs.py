"""The command line's values read: numbers, ``KEY=VALUE`` items, the parameters.

Every reader raises :class:`~linear_engine.params.ParameterError` naming the
option and the value as typed, so that :func:`linear_engine.cli.main` reports
it as one line with exit 2.
"""
from __future__ import annotations

import argparse
from typing import Any, Sequence

from ..params import EngineParams, ParameterError, read_toml

__all__ = ["parse_float", "parse_optional", "split_item", "parse_set_items", "parse_options",
           "solver_inputs", "sim_options", "load_params", "with_origin"]


def parse_float(key: str, text: str, rule: str = "must be a number") -> float:
    """``float(text)``, or a ParameterError naming ``key``, ``text`` and ``rule``."""
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ParameterError(key, text, rule) from None


def parse_optional(key: str, text: str | None) -> float | None:
    """:func:`parse_float` of an option that may be absent (None stays None)."""
    return None if text is None else parse_float(key, text)


def split_item(flag: str, item: str, example: str) -> tuple[str, str]:
    """``"KEY=VALUE"`` -> ``(KEY, VALUE)``, or a ParameterError naming ``flag``."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ParameterError(flag, item, f"must have the form KEY=VALUE, e.g. {example}")
    return key.strip(), text.strip()


def parse_set_items(items: Sequence[str]) -> dict[str, Any]:
    """``["KEY=VALUE", ...]`` -> ``{KEY: float(VALUE)}``; later items win.

    The value of a key that is not a parameter stays text: the library's
    check of the keys (``EngineParams.replace``) names it with the valid ones.

    Raises
    ------
    ParameterError
        On an item without ``=`` or without a key, or a value that is not a number.
    """
    valid = EngineParams.keys()
    out: dict[str, Any] = {}
    for item in items:
        key, text = split_item("--set", item, "x_m=0.03")
        out[key] = parse_float(key, text) if key in valid else text
    return out


def parse_options(items: Sequence[str]) -> dict[str, Any]:
    """``["KEY=VALUE"]`` -> options; values become int, float, bool or stay text."""
    out: dict[str, Any] = {}
    for item in items:
        key, text = split_item("--option", item, "max_iter=20")
        value: Any = text
        if text.lower() in ("true", "false"):
            value = text.lower() == "true"
        else:
            for conv in (int, float):
                try:
                    value = conv(text)
                    break
                except ValueError:
                    pass
        out[key] = value
    return out


def solver_inputs(args) -> tuple[float | None, float | None]:
    """``--lam0`` and ``--tol`` as numbers (None where not given: the library's defaults)."""
    rule = "must be a finite number > 0"
    lam0 = None if args.lam0 is None else parse_float("lam0", args.lam0, rule)
    tol = None if args.tol is None else parse_float("tol", args.tol, rule)
    return lam0, tol


def sim_options(args: argparse.Namespace):
    """The ``SimOptions`` of ``--sim KEY=VALUE`` items (None without any)."""
    import dataclasses
    from ..stroke import SimOptions
    items = parse_options(getattr(args, "sim_items", []))
    if not items:
        return None
    valid = [f.name for f in dataclasses.fields(SimOptions)]
    for key, value in items.items():
        if key not in valid:
            raise ParameterError(key, value,
                                 f"unknown integrator option; valid: {', '.join(valid)}")
    try:
        return SimOptions(**items)
    except TypeError as exc:
        raise ParameterError("--sim", " ".join(args.sim_items), str(exc)) from None


def load_params(args: argparse.Namespace) -> EngineParams:
    """The parameters of ``args``: preset, then ``--params`` file, then ``--set`` items.

    All ``--set`` items are applied in one ``replace``, so the rules see the
    final set (``--set x_s=0.03 --set x_m=0.04`` works in either order).
    Where each key that was not set comes from (the preset, the file) is kept
    in ``args.origins`` for :func:`with_origin`, the error line of ``main``.
    """
    changes = parse_set_items(args.set_items)
    args.origins = {k: f"the preset {args.preset}" for k in EngineParams.keys()}
    p = EngineParams.from_preset(args.preset)
    if args.params is not None:
        items = read_toml(args.params)
        args.origins.update((k, f"the file {args.params}") for k in items)
        for k in changes:
            args.origins.pop(k, None)
        p = EngineParams.from_dict(items, base=p)
    for k in changes:
        args.origins.pop(k, None)
    return p.replace(**changes) if changes else p


def with_origin(exc: ParameterError, args: argparse.Namespace) -> str:
    """The library's error, plus where its value came from when the user did not type it."""
    origin = getattr(args, "origins", {}).get(exc.key)
    if origin is None:
        return str(exc)
    return (f"{exc} ({exc.key} = {exc.value!r} came from {origin}, not from the command "
            f"line: set it with --set {exc.key}=VALUE)")
