"""Small instance builders shared by the tests.

Everything here builds plain JSON-like dicts first (so that the malformed-instance tests can
break them field by field) and turns them into `Instance` objects through the package's own
loader (`instance_from_json`), i.e. through the same validation a user file gets.
"""
from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
INSTANCES = ROOT / "instances"
SHARED = ROOT.parent / "shared"
CALIFORNIA = SHARED / "data" / "california"
EVRPNL = SHARED / "benchmarks" / "evrpnl" / "instances"

CCCV = {"type": "cccv", "peak_kw": 50.0, "floor_kw": 25.0, "efficiency": 0.85}


# ---------------------------------------------------------------- tiny networks

def line_network(n: int = 5, hop_h: float = 1.0, hop_kwh: float = 50.0, uphill: float = 0.1,
                 coordinates: bool = True) -> dict:
    """Nodes n0..n{n-1} on a line, one unit apart. Time |i−j|·hop_h; energy |i−j|·hop_kwh,
    ×(1 + uphill) going right and ×(1 − uphill) going left (asymmetric)."""
    nodes = [f"n{i}" for i in range(n)]
    tt = [[abs(i - j) * hop_h for j in range(n)] for i in range(n)]
    ee = [[abs(i - j) * hop_kwh * ((1 + uphill) if j > i else (1 - uphill)) if i != j else 0.0
           for j in range(n)] for i in range(n)]
    out: dict[str, Any] = {"nodes": nodes, "travel_time_h": tt, "energy_kwh": ee}
    if coordinates:
        out["coordinates"] = [[float(i), 0.0] for i in range(n)]
    return out


def truck(tid: str, start: str, deliveries: list[str], battery: float = 400.0, min_energy: float = 20.0,
          initial: float | None = None, order: str = "sequential", end: str | None = None,
          max_duration_h: float | None = None) -> dict:
    return {"id": tid, "battery_kwh": battery, "min_energy_kwh": min_energy,
            "initial_energy_kwh": battery if initial is None else initial, "start": start,
            "deliveries": list(deliveries), "order": order, "end": end, "max_duration_h": max_duration_h}


def charger(node: str, ports: int = 1, curve: dict | None = None) -> dict:
    return {"node": node, "ports": ports, "curve": copy.deepcopy(curve or CCCV)}


def instance_dict(network: dict | None = None, chargers: list[dict] | None = None,
                  trucks: list[dict] | None = None, **top: Any) -> dict:
    """A complete, valid instance object (5-node line, one 1-port charger at n2, one truck)."""
    d: dict[str, Any] = {
        "format": "etruck-opt/instance",
        "version": 1,
        "name": "tiny",
        "network": copy.deepcopy(network) if network is not None else line_network(),
        "chargers": chargers if chargers is not None else [charger("n2", 1)],
        "trucks": trucks if trucks is not None else [truck("T0", "n0", ["n3", "n4"])],
        "unloading_h": 0.2,
        "unloading_h_by_node": {},
        "uncertainty": {"enabled": True},
        "decision": {"alpha": 1.2, "charge_durations_h": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12], "k_chg": 5},
    }
    d.update(top)
    return d


def build(d: dict, source: str | Path = "<test>"):
    from etruck_opt.instance import instance_from_json

    return instance_from_json(copy.deepcopy(d), source)


def write_json(path: Path, obj: Any) -> Path:
    path.write_text(json.dumps(obj, indent=1))
    return path


def queue_instance(n_trucks: int = 4, ports: int = 1, noise: bool = False, battery: float = 200.0,
                   start_at_charger: bool = True, flexible: bool = False) -> dict:
    """Many trucks, one small charger in the middle of a 5-node line, batteries too small for the
    whole route: trucks must charge, so queues form. Half of the trucks start at the charger (they
    queue at time 0 when it has fewer ports than trucks)."""
    trucks = []
    for k in range(n_trucks):
        start = "n2" if (start_at_charger and k % 2 == 0) else "n0"
        dels = ["n4", "n1"] if k % 3 else ["n3", "n4"]
        trucks.append(truck(f"T{k}", start, dels, battery=battery, min_energy=10.0,
                            initial=battery if k % 2 else 0.6 * battery,
                            order="flexible" if flexible else "sequential",
                            end=start if flexible else None))
    return instance_dict(chargers=[charger("n2", ports), charger("n0", 1)], trucks=trucks,
                         uncertainty={"enabled": noise})


# ---------------------------------------------------------------- instances over the synthetic network

def random_instance(seed: int, trucks: int, stops: int, mode: str = "sequential", noise: bool = True):
    """The paper's generator over the shipped synthetic network (seed 0)."""
    from etruck_opt.generate import generate_instance
    from etruck_opt.network import synthetic

    inst = generate_instance(synthetic(0), trucks, stops, mode, seed, network_path="synthetic:0")
    return inst if noise else inst.deterministic()


def pool_of(inst, max_duration_h=None, max_trucks=None):
    """The instance's deliveries as an unassigned pool, served from the first truck's start."""
    t = inst.trucks[0]
    fleet = {"start": t.start, "end": t.start, "battery_kwh": t.battery_kwh, "min_energy_kwh": t.min_energy_kwh,
             "max_trucks": max_trucks, "max_duration_h": max_duration_h}
    return dataclasses.replace(inst, trucks=(), deliveries_pool=t.deliveries, fleet=tuple(sorted(fleet.items())))


def shipped(name: str):
    from etruck_opt.instance import load_instance

    return load_instance(INSTANCES / f"{name}.json")


# ---------------------------------------------------------------- reading the simulator's event trace

def trace_trips(sim) -> list[tuple]:
    """Every completed trip in `sim.trace_rows` (a Simulator built with trace=True), in order:
    (truck id, from index, to index, t_depart, t_arrive, energy at departure, energy on arrival)."""
    idx = sim.instance.network.index
    start = {t.id: t.start for t in sim.instance.trucks}
    last_node: dict[str, str] = dict(start)
    open_: dict[str, tuple] = {}
    out = []
    for t, tid, ev, node, energy, *_ in sim.trace_rows:
        if ev == "depart":
            open_[tid] = (last_node[tid], node, t, energy)
        elif ev == "arrive":
            u, v, t0, e0 = open_.pop(tid)
            assert v == node, (tid, u, v, node)
            out.append((tid, idx[u], idx[v], t0, t, e0, energy))
        elif ev in ("failed", "completed"):
            open_.pop(tid, None)
        if ev in ("decide", "arrive"):
            last_node[tid] = node
    return out


def follow_plan(inst, plan, trace: bool = False):
    """Execute a plan with PlanFollower in the deterministic simulator (the run loop of
    etruck_opt.sim.runner, which sends ("charge", h) / ("drive", v) to step_charge / step_drive)."""
    from etruck_opt.plan import PlanFollower
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode

    sim = Simulator(inst.deterministic(), trace=trace)
    follower = PlanFollower(plan)
    run_episode(sim, follower, 0)
    return sim, follower
