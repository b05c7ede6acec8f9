"""The options several commands share, the error line and the exit codes.

:func:`common_parser` is the parent parser of every subcommand (``--preset``,
``--params``, ``--set``, ``--sim``, ``--json``); the other ``*_args`` helpers add
an option group that more than one command takes, with one help text. An option
that the chosen mode of a command does not use is refused, not ignored: such
options are recorded as given (:class:`Given`) and checked here.
"""
from __future__ import annotations

import argparse
import sys
from typing import NoReturn, Sequence

from ..io import FORMATS
from ..params import DEFAULT_PRESET, PRESETS, ParameterError
from ..sweeps.store import one_line

__all__ = ["PROG", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "Parser", "print_error",
           "Given", "given", "common_parser", "format_arg", "plot_dir_arg", "solver_args",
           "target_args", "problem_args", "refuse_cycle_options", "check_problem",
           "check_combinations", "methods"]

PROG = "linear-engine"
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        print_error(message)
        raise SystemExit(EXIT_BAD_INPUT)


def print_error(message: str) -> None:
    """``linear-engine: error: <message>`` as one line on stderr."""
    print(f"{PROG}: error: {one_line(message)}", file=sys.stderr)


class Given(argparse.Action):
    """``store`` that also records its ``dest`` in ``namespace.given``.

    A value typed on the command line can then be told from the default, so
    that an option the chosen mode does not use is refused, not ignored.
    """

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        setattr(namespace, "given", set(getattr(namespace, "given", ())) | {self.dest})


def given(args: argparse.Namespace, dest: str) -> bool:
    """Whether the option of ``dest`` was on the command line (a :class:`Given` option)."""
    return dest in getattr(args, "given", ())


def common_parser(preset_default: str | None = DEFAULT_PRESET) -> argparse.ArgumentParser:
    """The options every subcommand shares (a parent parser).

    ``preset_default=None`` (for ``reproduce``) means every preset.
    """
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("parameters and output")
    g.add_argument("--preset", default=preset_default, metavar="NAME", action=Given,
                   help=f"base parameter set, one of {', '.join(PRESETS)} "
                        f"(default {preset_default or 'all'})")
    g.add_argument("--params", metavar="FILE",
                   help="flat TOML file of key = value lines over the preset")
    g.add_argument("--set", dest="set_items", action="append", default=[], metavar="KEY=VALUE",
                   help="override one parameter (SI units; repeatable; applied after --params)")
    g.add_argument("--sim", dest="sim_items", action="append", default=[], metavar="KEY=VALUE",
                   help="an integrator option of SimOptions (repeatable), e.g. "
                        "max_num_steps=500000, rtol=1e-13, method=bdf")
    g.add_argument("--json", action="store_true",
                   help="print one JSON document on stdout instead of a summary")
    return common


def format_arg(sp, help_text, default="png"):
    """The ``--format png|pdf|svg`` option of a figure-writing subcommand.

    Recorded as given (:class:`Given`): without ``--plot`` it is refused
    (:func:`check_combinations`).
    """
    sp.add_argument("--format", dest="fmt", default=default, choices=FORMATS, action=Given,
                    help=help_text)


def plot_dir_arg(sp, help_text: str) -> None:
    """``--plot DIR`` (``help_text``) and its ``--format`` (default png)."""
    sp.add_argument("--plot", metavar="DIR", help=help_text)
    format_arg(sp, "format of --plot (default png)")


def solver_args(sp, lam0_help: str, lam0_default=None) -> None:
    """``--lam0`` (``lam0_help``) and ``--tol`` of the stroke's solvers (solve, compare,
    sweep)."""
    sp.add_argument("--lam0", default=lam0_default, metavar="L", help=lam0_help)
    sp.add_argument("--tol", default=None, metavar="T",
                    help="tolerance on |x_max - x_s|, m (default 1e-12)")


def target_args(sp) -> None:
    """``--x-l``/``--x-r``: the cycle's turning points (sweep, compare, sensitivity,
    optimize, optimal-load)."""
    sp.add_argument("--x-l", dest="x_l", default=None, metavar="X",
                    help="the cycle's left turning point, m (default -x_s)")
    sp.add_argument("--x-r", dest="x_r", default=None, metavar="X",
                    help="the cycle's right turning point, m (default +x_s)")


def problem_args(sp) -> None:
    """``--problem`` and the cycle's ``--free``, ``--x-l``, ``--x-r``, ``--start``
    (sweep and compare)."""
    sp.add_argument("--problem", default="stroke", metavar="P",
                    help="stroke (lam* of the stroke from rest, default) or cycle (the periodic "
                         "cycle's design: lam and the --free key with turning points "
                         "--x-l/--x-r)")
    sp.add_argument("--free", default=None, metavar="KEY",
                    help="the cycle's second unknown (default c_e; --problem cycle)")
    target_args(sp)
    sp.add_argument("--start", default=None, metavar="V",
                    help="the cycle's start of the free key (default: estimated from the "
                         "energy invariant; a sweep's other points start from a neighbour)")


#: Why each of the cycle's options means nothing to the stroke (its error's reason).
_CYCLE_ONLY = {"--free": "the stroke has one unknown, lam",
               "--start": "the stroke has one unknown, lam",
               "--x-l": "the stroke starts from rest at x0: --set x0=X",
               "--x-r": "the stroke's target is x_s: --set x_s=X"}


def refuse_cycle_options(args, flags: Sequence[str]) -> None:
    """The cycle's ``flags`` (None when not given) refused with ``--problem stroke``."""
    if args.problem != "stroke":
        return
    for flag in flags:
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None:
            raise ParameterError(flag, value, f"applies to --problem cycle only, not to "
                                 f"--problem stroke ({_CYCLE_ONLY[flag]})")


def check_problem(args) -> bool:
    """Whether ``args`` ask for the cycle; the cycle's flags refused with the stroke."""
    if args.problem not in ("stroke", "cycle"):
        raise ParameterError("--problem", args.problem, "must be one of stroke, cycle")
    refuse_cycle_options(args, ("--free", "--x-l", "--x-r", "--start"))
    return args.problem == "cycle"


def check_combinations(args: argparse.Namespace) -> None:
    """Options that only some mode of a command uses, refused in the others.

    Every command with ``--plot`` uses ``--format`` only with it (reproduce,
    without ``--plot``, always writes its figures).
    """
    if hasattr(args, "plot") and args.plot is None and given(args, "fmt"):
        raise ParameterError("--format", args.fmt, "needs --plot: without --plot no figure is "
                             "written")


def methods():
    """The stroke's solver methods (imported when a parser is built, not with the package)."""
    from ..solvers import METHODS
    return METHODS
