"""Argument helpers shared by the verbs: the one-line parser, argument types, settings and scenario sources."""
from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from ..errors import InstanceError

if TYPE_CHECKING:
    from ..scenarios import ScenarioSource

EXIT_BAD_INPUT = 2


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2 (the error contract)."""

    def error(self, message: str) -> None:
        sys.stderr.write(f"{self.prog}: arguments: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def nonneg_int(text: str) -> int:
    """argparse type: an integer ≥ 0 (seeds, counts)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text} must be ≥ 0")
    return v


def setting_args(args: argparse.Namespace) -> tuple[int, int, str]:
    """Trucks, stops and mode from --setting / --trucks / --stops / --mode."""
    from ..generate import default_mode, parse_setting

    trucks, stops = (parse_setting(args.setting) if args.setting else (None, None))
    trucks = args.trucks if args.trucks is not None else trucks
    stops = args.stops if args.stops is not None else stops
    if trucks is None or stops is None:
        raise InstanceError("--setting", "setting", "give --setting NTSS or both --trucks and --stops")
    if trucks < 1 or stops < 0:
        raise InstanceError("--trucks", "trucks", "need at least one truck and a non-negative number of stops")
    # the setting's own mode only with --setting: explicit --trucks/--stops alone stay sequential
    mode = args.mode or (default_mode(trucks, stops) if args.setting else "sequential")
    return trucks, stops, mode


def scenario_source(args: argparse.Namespace) -> ScenarioSource:
    """The instances of the scenarios: a fresh draw of --setting per seed, or the instance file `args.file`."""
    from ..scenarios import ScenarioSource, Setting

    if args.setting:
        trucks, stops, mode = setting_args(args)
        return ScenarioSource(args.network, [Setting(trucks, stops, mode)])
    if not args.file:
        raise InstanceError("simulate", "file", "give an instance file or --setting")
    return ScenarioSource.from_file(args.file)
