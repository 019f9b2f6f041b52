"""`etruck generate`: reproducible files that validate, on the synthetic and the California network."""
from __future__ import annotations

import json

import pytest

from tests.cli.commands import etruck, ok
from tests.helpers import CALIFORNIA, ROOT


def test_generate_validate_and_reproducible(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    ok(etruck("generate", "--setting", "5T3S", "--seed", "4", "-o", str(a)))
    ok(etruck("generate", "--setting", "5T3S", "--seed", "4", "-o", str(b)))
    assert a.read_bytes() == b.read_bytes()  # same seed ⇒ identical file
    r = ok(etruck("validate", str(a)))
    assert "ok" in r.stdout and "5 trucks" in r.stdout
    d = json.loads(a.read_text())
    assert d["network"] == {"synthetic": {"seed": 0}}
    assert len(d["trucks"]) == 5 and all(len(t["deliveries"]) == 3 for t in d["trucks"])
    assert all(t["order"] == "sequential" and t["end"] is None for t in d["trucks"])
    assert all(c["curve"] == {"type": "cccv", "peak_kw": 50.0, "floor_kw": 25.0, "efficiency": 0.85}
               for c in d["chargers"])
    c = tmp_path / "c.json"
    ok(etruck("generate", "--setting", "5T3S", "--seed", "5", "-o", str(c)))
    assert c.read_bytes() != a.read_bytes()


def test_generate_1T20S_is_flexible_round_trip(tmp_path):
    out = tmp_path / "evrp.json"
    ok(etruck("generate", "--setting", "1T20S", "--seed", "2", "-o", str(out)))
    d = json.loads(out.read_text())
    (t,) = d["trucks"]
    assert t["order"] == "flexible" and t["end"] == t["start"]
    assert len(t["deliveries"]) == 20 and len(set(t["deliveries"])) == 20
    assert d["unloading_h"] == pytest.approx(0.1)
    ok(etruck("validate", str(out)))


def test_generate_explicit_options_and_network_file(tmp_path):
    out = tmp_path / "x.json"
    ok(etruck("generate", "--network", str(ROOT / "instances" / "synthetic_network.json"), "--trucks", "3",
              "--stops", "2", "--mode", "flexible", "--deterministic", "--seed", "1", "-o", str(out)))
    d = json.loads(out.read_text())
    assert d["uncertainty"]["enabled"] is False
    ref = d["network"]["path"]
    assert not ref.startswith("/")
    assert (out.parent / ref).resolve() == (ROOT / "instances" / "synthetic_network.json").resolve()
    assert all(t["order"] == "flexible" for t in d["trucks"])
    ok(etruck("validate", str(out)))


@pytest.mark.skipif(not CALIFORNIA.is_dir(), reason="California data absent")
def test_generate_on_california(tmp_path):
    out = tmp_path / "cal.json"
    ok(etruck("generate", "--network", str(CALIFORNIA), "--setting", "10T3S", "-o", str(out)))
    r = ok(etruck("validate", str(out)))
    assert "258 nodes" in r.stdout and "25 chargers" in r.stdout
    ok(etruck("simulate", str(out), "--scenarios", "2", "--json"))
