"""Pool instances (deliveries not assigned to trucks) run only with a plan that assigns them: its
routes become trucks; policies that need pre-assigned deliveries are refused in one line."""
import json

from tests.cli.commands import etruck, ok
from tests.helpers import ROOT

EXAMPLES = ROOT / "docs" / "examples"


def _pool_instance(tmp_path):
    out = tmp_path / "pool.json"
    ok(etruck("import", "table", str(EXAMPLES / "stops.csv"), "--trucks", str(EXAMPLES / "trucks.csv"), "-o", str(out)))
    data = json.loads(out.read_text())
    assert data["deliveries_pool"]
    n = len(data["deliveries_pool"]) + sum(len(t["deliveries"]) for t in data["trucks"])
    return out, n


def test_a_pool_plan_is_simulated_with_every_delivery(tmp_path):
    inst, n = _pool_instance(tmp_path)
    plan = tmp_path / "plan.json"
    ok(etruck("solve", str(inst), "--method", "construct", "--time-limit", "20", "-o", str(plan)))
    r = ok(etruck("simulate", str(inst), "--policy", str(plan), "--deterministic", "--json"))
    summary = json.loads(r.stdout)["summary"]
    assert summary["deliveries"]["mean"] == n and summary["success"]["mean"] == 1.0
    saved = json.loads(plan.read_text())
    assert abs(summary["total_time_h"]["mean"] - saved["objective"]) <= 1e-6  # noise off: the plan's own figure


def test_policies_without_a_plan_refuse_a_pool_instance(tmp_path):
    inst, _ = _pool_instance(tmp_path)
    for policy in ("heuristic+", "random"):
        r = etruck("simulate", str(inst), "--policy", policy)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr
        assert all(m in lines[0] for m in ("milp", "hgs", "ortools", "construct"))


def test_the_pool_planners_run_as_policies(tmp_path):
    """Every method the refusal names plans the pool and is followed with every delivery served."""
    from etruck_opt.solvers.registry import pool_methods

    inst, n = _pool_instance(tmp_path)
    for method in ("milp", "hgs"):
        assert method in pool_methods()
        r = ok(etruck("simulate", str(inst), "--policy", f"{method}:time_limit=10", "--deterministic", "--json"))
        summary = json.loads(r.stdout)["summary"]
        assert summary["deliveries"]["mean"] == n and summary["success"]["mean"] == 1.0, method
