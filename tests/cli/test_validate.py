"""`etruck validate` on the shipped instances."""
from __future__ import annotations

from tests.cli.commands import etruck, ok


def test_validate_shipped_instances():
    for name in ("1T3S", "10T3S", "1T20S"):
        r = ok(etruck("validate", f"instances/{name}.json"))
        assert r.stdout.startswith(f"instances/{name}.json: ok")
