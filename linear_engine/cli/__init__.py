"""The ``linear-engine`` command.

Every subcommand takes the shared options of :func:`.common.common_parser`
(``--preset``, ``--params``, ``--set``, ``--json``) and is one function
``cmd_<name>(args) -> int`` in the module of its family (:mod:`.stroke`,
:mod:`.cycle`, :mod:`.sweeps`, :mod:`.studies`, :mod:`.optimization`) plus its
options, added to :func:`build_parser` by that module.

Exit codes: 0 success; 1 a computation that did not succeed (a solver that
did not converge, a failed integration); 2 bad input. Errors are one line on
stderr, ``linear-engine: error: <key> = <value>: <rule>``, never a traceback.

Every option that writes (``--out``, ``--plot``) is checked by :func:`check_output`
before anything runs, and an option that the chosen mode of a command would not
use (``--format`` without ``--plot``, the cycle's ``--free`` with the stroke, ...)
is refused rather than ignored. ``linear-engine --version`` prints the version; a
bare ``linear-engine`` is a usage error whose line lists the commands.
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

from ..params import ParameterError
from .common import EXIT_BAD_INPUT, EXIT_FAILED, PROG, Parser, check_combinations, \
    common_parser, print_error
from .cycle import add_cycle_parser
from .inputs import load_params, parse_set_items, with_origin
from .optimization import add_optimization_parsers
from .outputs import check_output
from .stroke import add_stroke_parsers
from .studies import add_reproduce_parser
from .sweeps import add_sweep_parser

__all__ = ["main", "build_parser", "load_params", "parse_set_items", "check_output"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``linear-engine`` with all its subcommands."""
    parser = Parser(prog=PROG, description="Stroke design of free-piston linear generators: "
                                           "the kickback bore scale lam = b_r / b_l.",
                    epilog=f"'{PROG} COMMAND --help' shows the options of a command.")
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    common = common_parser()
    # the order of the commands in --help and in the error of a bare `linear-engine`
    add_stroke_parsers(sub, common)         # simulate, solve, compare
    add_sweep_parser(sub, common)
    add_reproduce_parser(sub)
    add_cycle_parser(sub, common)
    add_optimization_parsers(sub, common)   # sensitivity, optimize, optimal-load
    # each command and its one-line help, for the error of a bare `linear-engine`
    parser.commands = [(a.dest, a.help) for a in sub._choices_actions]
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``linear-engine`` with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Without arguments: a usage error (exit 2, nothing was asked for) whose one
    line gives the usage and every command with its one-line help.
    """
    from ..limits import SimulationError

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    if not argv:
        commands = " | ".join(f"{name}: {text}" for name, text in parser.commands)
        print_error(f"COMMAND is required ({parser.format_usage().strip()}); the commands are "
                    f"{commands}; '{PROG} COMMAND --help' shows the options of one")
        return EXIT_BAD_INPUT
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # --help, --version (0) or a usage error (2, printed)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        check_combinations(args)
        return func(args)
    except ParameterError as exc:
        print_error(with_origin(exc, args))
        return EXIT_BAD_INPUT
    except SimulationError as exc:     # a stroke's IntegrationError, a cycle's CycleFailure
        print_error(" ".join(str(exc).split()))
        return EXIT_FAILED
    except OSError as exc:             # e.g. a disk that fills up while writing
        print_error(f"{exc.filename or 'output'}: {exc.strerror or exc}")
        return EXIT_FAILED
    except ArithmeticError as exc:     # a last resort: the input checks should have caught it
        print_error(f"arithmetic {type(exc).__name__} ({exc}) with these parameters; "
                    "please report the command line")
        return EXIT_FAILED
