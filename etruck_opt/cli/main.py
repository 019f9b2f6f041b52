"""`etruck`: the parser of every verb and the error contract.

Human output (tables, progress) goes to stderr, except the table of `simulate` without --json;
`--json` prints one JSON object on stdout. Bad input: exit code 2 and one line
`FILE: FIELD: reason` on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable

from .. import __version__
from ..errors import InstanceError, SolverError
from . import evaluate, generalize, generate, import_cmd, plot, report, simulate, solve, train, validate
from .args import EXIT_BAD_INPUT, OneLineParser

# in the order `etruck --help` lists them; each module adds its verb with register(subparsers)
VERBS = (generate, validate, import_cmd, simulate, solve, train, evaluate, report, generalize, plot)


def build_parser() -> argparse.ArgumentParser:
    """The `etruck` parser with one subcommand per verb module."""
    parser = OneLineParser(prog="etruck", description="Electric-truck fleet routing and charging under uncertainty.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="verb", required=True, parser_class=OneLineParser)
    for verb in VERBS:
        verb.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one `etruck` command; returns the exit code (2 for bad input, 130 when interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a bad argument (2, its line already printed)
        return int(exc.code or 0)
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        return int(run(args) or 0)
    except (InstanceError, SolverError) as exc:
        sys.stderr.write(f"{exc}\n")
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # e.g. `etruck simulate --json | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        sys.stderr.write("etruck: interrupted\n")
        return 130
