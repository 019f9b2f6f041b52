"""Run `etruck` as a user would: a fresh interpreter in the repository root."""
from __future__ import annotations

import subprocess
import sys

from tests.helpers import ROOT


def etruck(*args: str, timeout: float = 300, cwd=ROOT) -> subprocess.CompletedProcess:
    """`etruck ARGS…` in a fresh interpreter; its completed process (output captured)."""
    return subprocess.run([sys.executable, "-m", "etruck_opt.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def ok(r: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    """`r`, after checking that it exited 0 without a traceback."""
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    return r
