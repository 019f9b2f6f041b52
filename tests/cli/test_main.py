"""The `etruck` entry point: the console script, the parser's verbs, one-line argument errors, and the
README's first command."""
from __future__ import annotations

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

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--seed", "-1"])
    assert exc.value.code == 2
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
