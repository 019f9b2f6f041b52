"""Argument helpers shared by the verbs: the one-line parser, argument types, settings and scenario sources."""
from __future__ import annotations

import argparse
import copy
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InstanceError

if TYPE_CHECKING:
    from ..scenarios import ScenarioSource

EXIT_BAD_INPUT = 2


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """`--help` shows every option's default, also of options without help text; not None, nor the
    False of a flag."""

    def _format_action(self, action: argparse.Action) -> str:
        if not action.help and _shows_default(action):
            action = copy.copy(action)
            action.help = "default: %(default)s"
        return super()._format_action(action)

    def _get_help_string(self, action: argparse.Action) -> str:
        if _shows_default(action):
            return super()._get_help_string(action)
        return action.help or ""


def _shows_default(action: argparse.Action) -> bool:
    if action.default is None or action.default is argparse.SUPPRESS or not action.option_strings:
        return False
    return not (action.nargs == 0 and isinstance(action.default, bool))  # flags: store_true / store_false


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2 (the error contract), and
    whose `--help` shows the defaults (every subparser made with `parser_class=OneLineParser` too)."""

    def __init__(self, *args, **kwargs):
        if kwargs.get("formatter_class") in (None, argparse.ArgumentDefaultsHelpFormatter):
            kwargs["formatter_class"] = DefaultsHelpFormatter  # the same, without "default: None"
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:
        sys.stderr.write(f"{self.prog}: arguments: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _number(text: str, kind: type, ok, bound: str) -> float | int:
    """`text` as a finite `kind` for which `ok(value)` holds, else an argparse error saying `bound`."""
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    if not ok(v):
        raise argparse.ArgumentTypeError(f"{text} must be {bound}")
    return v


def nonneg_int(text: str) -> int:
    """argparse type: an integer ≥ 0 (seeds, counts)."""
    return _number(text, int, lambda v: v >= 0, "≥ 0")


def positive_int(text: str) -> int:
    """argparse type: an integer ≥ 1 (steps, environments, sizes)."""
    return _number(text, int, lambda v: v >= 1, "≥ 1")


def seed_int(text: str) -> int:
    """argparse type: a seed, an integer in [0, 2^63)."""
    return _number(text, int, lambda v: 0 <= v < 2 ** 63, "in [0, 2^63)")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (time limits, rates, speeds)."""
    return _number(text, float, lambda v: v > 0, "> 0")


def nonneg_float(text: str) -> float:
    """argparse type: a finite number ≥ 0 (gaps, coefficients)."""
    return _number(text, float, lambda v: v >= 0, "≥ 0")


def unit_float(text: str) -> float:
    """argparse type: a number in (0, 1] (discount factors)."""
    return _number(text, float, lambda v: 0 < v <= 1, "in (0, 1]")


def output_path(text: str) -> str:
    """argparse type: a file path that can be written, checked before any work starts (its folder
    exists and is a writable folder, on a writable file system; the path is not a folder)."""
    path = Path(text)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, not a file")
    if not parent.exists():
        raise argparse.ArgumentTypeError(f"{text}: the folder {parent} does not exist")
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {parent} is not a folder")
    read_only = bool(os.statvfs(parent).f_flag & os.ST_RDONLY)
    if read_only or not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f"{text}: cannot be written (read-only)")
    return text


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
