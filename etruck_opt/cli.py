"""`etruck`: generate | validate | import | simulate | solve | … (one verb per module in cli_*.py).

Human output (tables, progress) goes to stderr, except the table of `simulate` without --json;
`--json` prints one JSON object on stdout. Bad input: exit code 2 and one line
`FILE: FIELD: reason` on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable

from .errors import InstanceError, SolverError

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: arguments: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    from . import cli_generate, cli_simulate

    parser = _Parser(prog="etruck", description="Electric-truck fleet routing and charging under uncertainty.")
    sub = parser.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    cli_generate.add_generate(sub)
    cli_generate.add_validate(sub)
    cli_generate.add_import(sub)
    cli_simulate.add_simulate(sub)
    for name in ("cli_solve", "cli_train", "cli_evaluate", "cli_plot"):
        try:
            mod = __import__(f"{__package__}.{name}", fromlist=["add"])
        except ImportError:
            continue
        mod.add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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


if __name__ == "__main__":
    raise SystemExit(main())
