"""`etruck import evrpnl`: routes of the shared E-VRP-NL benchmark become valid instances."""
from __future__ import annotations

import json

import pytest

from tests.cli.commands import etruck, ok
from tests.helpers import EVRPNL


@pytest.mark.skipif(not (EVRPNL / "tc0c10s2cf1.xml").is_file(), reason="E-VRP-NL benchmark absent")
def test_import_evrpnl(tmp_path):
    out = tmp_path / "ev.json"
    ok(etruck("import", "evrpnl", str(EVRPNL / "tc0c10s2cf1.xml"), "--route", "2,5,9,7", "--mode", "sequential",
              "-o", str(out)))
    ok(etruck("validate", str(out)))
    d = json.loads(out.read_text())
    (t,) = d["trucks"]
    assert t["deliveries"] == ["2", "5", "9", "7"]
    assert t["start"] == t["end"]
    assert t["max_duration_h"] is not None and t["max_duration_h"] > 0
    assert all(c["curve"]["type"] == "piecewise_linear" for c in d["chargers"])
    r = ok(etruck("simulate", str(out), "--deterministic", "--json"))
    ep = json.loads(r.stdout)["episodes"][0]
    assert ep["deliveries"] == 4
    two = tmp_path / "two.json"
    ok(etruck("import", "evrpnl", str(EVRPNL / "tc0c10s2cf1.xml"), "--route", "2,5", "--route", "9,7",
              "--mode", "flexible", "-o", str(two)))
    d2 = json.loads(two.read_text())
    assert len(d2["trucks"]) == 2 and all(t["order"] == "flexible" for t in d2["trucks"])
    r = etruck("import", "evrpnl", str(EVRPNL / "tc0c10s2cf1.xml"), "--route", "2,x", "-o", str(tmp_path / "n.json"))
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "--route" in r.stderr
