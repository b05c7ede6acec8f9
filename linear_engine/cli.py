"""The ``linear-engine`` command (design.md section 6).

Every subcommand takes the shared options of :func:`_common_parser`
(``--preset``, ``--params``, ``--set``, ``--json``) and is one function
``cmd_<name>(args) -> int`` plus one entry in :func:`build_parser`.

Exit codes: 0 success; 1 a computation that did not succeed (a solver that
did not converge, a failed integration); 2 bad input. Errors are one line on
stderr, ``linear-engine: error: <key> = <value>: <rule>``, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Callable, NoReturn, Sequence

from .params import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError

__all__ = ["main", "build_parser", "load_params", "parse_set_items"]

PROG = "linear-engine"
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


# -- argument parsing --------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        _print_error(message)
        raise SystemExit(EXIT_BAD_INPUT)


def _one_line(text: str) -> str:
    return " ".join(str(text).split("\n")).strip()


def _print_error(message: str) -> None:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)


def _common_parser() -> argparse.ArgumentParser:
    """The options every subcommand shares (a parent parser)."""
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("parameters and output")
    g.add_argument("--preset", default=DEFAULT_PRESET, metavar="NAME",
                   help=f"base parameter set, one of {', '.join(PRESETS)} "
                        f"(default {DEFAULT_PRESET})")
    g.add_argument("--params", metavar="FILE",
                   help="flat TOML file of key = value lines over the preset")
    g.add_argument("--set", dest="set_items", action="append", default=[], metavar="KEY=VALUE",
                   help="override one parameter (SI units; repeatable; applied after --params)")
    g.add_argument("--json", action="store_true",
                   help="print one JSON document on stdout instead of a summary")
    return common


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``linear-engine`` with all its subcommands."""
    parser = _Parser(prog=PROG, description="Stroke design of free-piston linear generators: "
                                            "the kickback bore scale lam = b_r / b_l.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    common = _common_parser()

    sp = sub.add_parser("simulate", parents=[common], help="integrate one stroke at a given lam",
                        description="Integrate one left-to-right stroke from rest at x0 to its "
                                    "first turning point.")
    sp.add_argument("--lam", required=True, metavar="L",
                    help="bore scale lam = b_r / b_l (a finite number > 0)")
    sp.set_defaults(func=cmd_simulate)

    # Later subcommands (solve, compare, reproduce, sweep): one add_parser with
    # parents=[common] and set_defaults(func=cmd_<name>) each.
    return parser


# -- shared helpers ------------------------------------------------------------
def parse_float(key: str, text: str, rule: str = "must be a number") -> float:
    """``float(text)``, or a ParameterError naming ``key``, ``text`` and ``rule``."""
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ParameterError(key, text, rule) from None


def parse_set_items(items: Sequence[str]) -> dict[str, float]:
    """``["KEY=VALUE", ...]`` -> ``{KEY: float(VALUE)}``; later items win.

    Raises
    ------
    ParameterError
        On an item without ``=`` or without a key, an unknown key (the message
        lists the valid ones) or a value that is not a number.
    """
    valid = EngineParams.keys()
    out: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise ParameterError("--set", item, "must have the form KEY=VALUE, e.g. x_m=0.03")
        if key not in valid:
            raise ParameterError(key, text, f"unknown key; valid keys: {', '.join(valid)}")
        out[key] = parse_float(key, text)
    return out


def load_params(args: argparse.Namespace) -> EngineParams:
    """The parameters of ``args``: preset, then ``--params`` file, then ``--set`` items.

    All ``--set`` items are applied in one ``replace``, so the rules see the
    final set (``--set x_s=0.03 --set x_m=0.04`` works in either order).
    """
    p = EngineParams.from_preset(args.preset)
    if args.params is not None:
        p = EngineParams.from_toml(args.params, base=p)
    changes = parse_set_items(args.set_items)
    return p.replace(**changes) if changes else p


def _jsonable(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (strict JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def print_json(result_dict: dict, p: EngineParams) -> None:
    """One JSON document: the result's fields plus ``"params"``."""
    doc = dict(result_dict)
    doc["params"] = p.to_dict()
    print(json.dumps(_jsonable(doc), allow_nan=False))


def print_summary(rows: Sequence[tuple[str, str]]) -> None:
    """Aligned ``name : value unit`` lines."""
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}} : {value}")


# -- subcommands -----------------------------------------------------------------
def cmd_simulate(args: argparse.Namespace) -> int:
    """``linear-engine simulate --lam L``: one stroke."""
    from .simulate import simulate

    p = load_params(args)
    lam = parse_float("lam", args.lam, "must be a finite number > 0")
    if not math.isfinite(lam) or lam <= 0:
        raise ParameterError("lam", lam, "must be a finite number > 0")
    s = simulate(p, lam)
    if args.json:
        print_json(s.to_dict(), p)
        return EXIT_OK
    print_summary([
        ("preset", args.preset + (f" + {args.params}" if args.params else "")
         + (" + --set" if args.set_items else "")),
        ("lam", f"{s.lam:.10g}"),
        ("x_max", f"{s.x_max:.10g} m ({s.x_max * 1e3:.7g} mm)"),
        ("|x_max - x_s|", f"{abs(s.x_max - p.x_s):.4g} m (x_s = {p.x_s:.10g} m)"),
        ("t_turn", f"{s.t_turn * 1e3:.7g} ms"),
        ("dx_max/dlam", f"{s.dx_max_dlam:.7g} m"),
        ("energy_out", f"{s.energy_out:.7g} J"),
        ("moves", "yes" if s.moves else "no (net force at x0 <= 0: x_max = x0)"),
    ])
    return EXIT_OK


# -- entry point -----------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``linear-engine`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    from .simulate import IntegrationError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # --help (0) or a usage error (2, already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ParameterError as exc:
        _print_error(str(exc))
        return EXIT_BAD_INPUT
    except IntegrationError as exc:
        _print_error(str(exc))
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
