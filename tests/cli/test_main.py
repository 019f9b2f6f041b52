"""The `etruck` entry point: the console script, the parser's verbs, one-line argument errors, and the
README's first command."""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess

import pytest

from tests.helpers import ROOT


def test_console_script_installed():
    exe = shutil.which("etruck")
    if exe is None:
        pytest.skip("console script not on PATH")
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0
    for verb in ("generate", "validate", "import", "simulate"):
        assert verb in r.stdout


# ---------------------------------------------------------------- the parser

def test_build_parser_has_every_verb():
    from etruck_opt.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "verb"]
    assert list(sub.choices) == ["generate", "validate", "import", "simulate", "solve", "train", "evaluate",
                                 "report", "generalize", "plot"]
    for verb, p in sub.choices.items():  # every verb runs something, and its errors keep the one-line contract
        assert callable(p.get_default("run")) or verb == "plot", verb
        assert type(p) is type(parser)


def test_bad_arguments_are_one_line_exit_2(capsys):
    from etruck_opt.cli import main

    assert main(["simulate", "--seed", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("etruck simulate: arguments:")


# ---------------------------------------------------------------- the README

def _readme_first_command() -> str | None:
    readme = ROOT / "README.md"
    if not readme.is_file():
        return None
    m = re.search(r"```bash\n(.*?)```", readme.read_text(), re.S)
    if not m:
        return None
    lines = [ln for ln in m.group(1).splitlines() if ln.strip() and not ln.strip().startswith("#")]
    return lines[0] if lines else None


def test_readme_first_command_works():
    cmd = _readme_first_command()
    if cmd is None:
        pytest.skip("README.md or its first ```bash block is absent")
    r = subprocess.run(cmd, shell=True, cwd=ROOT, capture_output=True, text=True, timeout=900,
                       executable="/bin/bash")
    assert r.returncode == 0, (cmd, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    if "simulate" in cmd and "--json" not in cmd:
        assert "success" in r.stdout


# ---------------------------------------------------------------- --version and defaults in --help

def test_version_is_the_package_version(capsys):
    from importlib.metadata import version

    import etruck_opt
    from etruck_opt.cli import main

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"etruck {etruck_opt.__version__}"
    assert etruck_opt.__version__ == version("etruck-opt")


def _verbs():
    from etruck_opt.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if a.dest == "verb"]
    return sub.choices


def _shows(action) -> bool:
    return (action.option_strings and action.default not in (None, False, argparse.SUPPRESS)
            and action.help is not argparse.SUPPRESS)


def _leaf_parsers():
    for verb, p in _verbs().items():
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        yield verb, p
        for s in subs:  # e.g. `plot gantt`
            for name, q in s.choices.items():
                yield f"{verb} {name}", q


def test_every_verb_help_shows_its_defaults():
    checked = 0
    for verb, p in _leaf_parsers():
        text = " ".join(p.format_help().split())
        for action in p._actions:
            if _shows(action):
                one = " ".join(p.formatter_class(prog=p.prog)._format_action(action).split())
                assert "default: " in one, (verb, one)
                checked += 1
        assert "default: None" not in text and "default: False" not in text, verb
    assert checked > 20


def test_defaults_are_shown_for_train_and_match_the_configs():
    from etruck_opt.cli.train import NET_DEFAULTS
    from etruck_opt.learn.config import PPOConfig
    from etruck_opt.learn.graph_net import NetConfig

    p = _verbs()["train"]
    args = p.parse_args(["--steps", "10", "-o", "x.pt"])
    cfg, net = PPOConfig(), NetConfig()
    assert (args.envs, args.rollout, args.epochs, args.minibatch) == (cfg.n_envs, cfg.n_steps, cfg.epochs,
                                                                      cfg.minibatch)
    assert (args.lr, args.gamma, args.ent_coef, args.credit) == (cfg.lr, cfg.gamma, cfg.ent_coef, cfg.credit)
    assert (args.eval_every, args.eval_scenarios) == (cfg.eval_every, cfg.eval_scenarios)
    assert NET_DEFAULTS == {"hidden": net.hidden, "layers": net.layers, "need_charges": net.need_charges,
                            "station_features": net.station_features, "tour_features": net.tour_features,
                            "view_trucks": net.view_trucks} == {
        "hidden": args.hidden, "layers": args.layers, "need_charges": args.need_charges,
        "station_features": args.station_features, "tour_features": args.tour_features,
        "view_trucks": args.view_trucks}
    text = " ".join(p.format_help().split())
    assert f"environments stepped together (default: {cfg.n_envs})" in text
    assert "whole rollout" in text  # how --steps rounds
