"""Property tests of the simulator: invariants at every decision and in the event trace.

Instances: the paper's generator over the synthetic network (1–12 trucks, 1–4 stops, sequential
and flexible, noise on and off) and tiny hand-made line networks whose 1- or 2-port chargers make
queues form. Policies: random-feasible, the fleet heuristic, and a random policy that also uses
continuous charge durations (`step_charge`).

Every episode here runs with a large step limit, so that it ends by completion, failure or the
time limit. (Truncation by the step limit is tested separately at the end.)
"""
from __future__ import annotations

import dataclasses
import math
import os
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etruck_opt.policies.base import Decision
from etruck_opt.policies.heuristic import FleetHeuristic
from etruck_opt.policies.random_feasible import RandomFeasible
from etruck_opt.sim.actions import CHARGE, NAV_CHARGER, NAV_DELIVERY, NAV_END
from etruck_opt.sim.engine import DONE, FAILED, PENDING, WAITING, Simulator
from etruck_opt.sim.metrics import EpisodeMetrics
from tests.helpers import (
    build,
    charger,
    instance_dict,
    line_network,
    queue_instance,
    random_instance,
    trace_trips,
    truck,
)

EPS = 1e-9
EXAMPLES = int(os.environ.get("ETRUCK_PROPERTY_EXAMPLES", "30"))
PROPS = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True)


def _unlimited_steps(inst):
    return dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, max_steps=10**7))


class ContinuousRandom:
    """Random feasible actions; a third of the charge decisions use an arbitrary duration."""

    name = "continuous"

    def __init__(self, seed: int):
        self.rng = random.Random(seed)

    def reset(self, sim, seed):
        pass

    def act(self, d: Decision):
        a = self.rng.choice(d.actions)
        if d.sim.space.kind(a) == CHARGE and self.rng.random() < 0.33:
            return ("charge", self.rng.uniform(0.05, 14.0))
        return a


def make_policy(name: str, seed: int):
    if name == "random":
        return RandomFeasible(seed)
    if name == "heuristic":
        return FleetHeuristic()
    return ContinuousRandom(seed)


# ---------------------------------------------------------------- state invariants at a decision

def check_state(sim: Simulator) -> None:
    inst = sim.instance
    for i in range(sim.n_trucks):
        if sim.status[i] != FAILED:
            assert sim.bmin[i] - EPS <= sim.energy[i] <= sim.cap[i] + EPS, (i, sim.energy[i])
    holders = [0] * len(sim.ports)
    for i, k in enumerate(sim.port):
        if k >= 0:
            holders[k] += 1
            assert sim.node[i] == sim.charger_node[k], "a port is held by a truck elsewhere"
            assert sim.status[i] < DONE, "a terminated truck still holds a port"
    queued = set()
    for k, q in enumerate(sim.queue):
        assert 0 <= sim.in_use[k] <= sim.ports[k], (k, sim.in_use[k], sim.ports[k])
        assert sim.in_use[k] == holders[k], (k, sim.in_use[k], holders[k])
        if q:
            assert sim.in_use[k] == sim.ports[k], "a truck waits while a port is free"
        for j in q:
            assert j not in queued
            queued.add(j)
            assert sim.status[j] == WAITING and sim.node[j] == sim.charger_node[k] and sim.port[j] < 0
    if sim.done:
        assert sim.active == -1
        return
    i = sim.active
    assert i >= 0 and sim.status[i] == PENDING
    assert sim.feasible, "a decision with no feasible action"
    assert len(sim.feasible) == len(set(sim.feasible)) == len(sim.est_energy) == len(sim.est_time)
    sp = sim.space
    n, b, avail = sim.node[i], sim.energy[i], sim.energy[i] - sim.bmin[i]
    for a in sim.feasible:
        kind = sp.kind(a)
        assert 0 <= a < sp.n
        if kind == CHARGE:
            assert sim.port[i] >= 0 and not sim.just_charged[i] and b < sim.cap[i]
        else:
            v = sp.target_node(sim, i, a)
            assert v != n
            assert inst.decision.alpha * sim.en[n][v] < avail, "α safety violated"
            if kind == NAV_DELIVERY:
                assert v in sim.remaining[i]
                if not sim.flexible[i]:
                    assert v == sim.remaining[i][0]
            elif kind == NAV_END:
                assert not sim.remaining[i]
            else:
                assert kind == NAV_CHARGER
    if sim.just_charged[i]:
        assert not any(sp.kind(a) == CHARGE for a in sim.feasible), "charging twice in a row"


# ---------------------------------------------------------------- the event trace

def check_trace(sim: Simulator, noisy: bool) -> None:
    inst = sim.instance
    rows = sim.trace_rows
    ports = {c.node: c.ports for c in inst.chargers}
    trucks = {t.id: (k, t) for k, t in enumerate(inst.trucks)}
    last_t = 0.0
    at_station: dict[str, tuple[str, int]] = {t.id: (t.start, -1) for t in inst.trucks if t.start in ports}
    waiting: dict[str, dict[str, int]] = {c: {} for c in ports}
    queued_order: dict[str, list[str]] = {c: [] for c in ports}
    granted_order: dict[str, list[str]] = {c: [] for c in ports}
    served: dict[str, list[str]] = {t.id: [] for t in inst.trucks}
    for idx, (t, tid, ev, node, energy, status, in_use, qlen) in enumerate(rows):
        assert t >= last_t - EPS, "time went backwards"
        last_t = t
        k, tr = trucks[tid]
        assert tr.min_energy_kwh - EPS <= energy <= tr.battery_kwh + EPS, (tid, ev, energy)
        if in_use != "" and node in ports:
            assert 0 <= in_use <= ports[node]
        if ev == "depart":
            at_station.pop(tid, None)
        elif ev == "arrive":
            if node in ports:
                at_station[tid] = (node, idx)
        elif ev == "queue":
            assert node in ports and tid not in waiting[node]
            waiting[node][tid] = idx
            queued_order[node].append(tid)
            st_node, _ = at_station.get(tid, (node, idx))
            assert st_node == node
            at_station[tid] = (node, idx)
        elif ev in ("decide", "failed") and node in ports and tid in waiting[node]:
            # the port went to this truck (which then decides, or fails when it has no feasible action)
            del waiting[node][tid]
            granted_order[node].append(tid)
        elif ev == "charge_start":
            assert node in ports and tid not in waiting[node]
            _, joined = at_station[tid]
            for other, q_idx in waiting[node].items():
                # FCFS: nobody still waiting joined this station's queue before this truck arrived
                assert q_idx > joined, f"{tid} charges at {node} before {other}, who queued earlier"
        elif ev == "unloaded":
            served[tid].append(node)
            arrived = next(r for r in reversed(rows[:idx]) if r[1] == tid)
            assert arrived[2] == "arrive" and arrived[3] == node
            u0 = inst.unloading_time_h(node)
            took = t - arrived[0]
            un = inst.uncertainty.unloading
            if noisy and un.enabled:
                lo, hi = max(un.floor_h, un.clip[0] * u0), max(un.floor_h, un.clip[1] * u0)
                assert lo - 1e-9 <= took <= hi + 1e-9, (tid, node, took)
            else:
                assert took == pytest.approx(u0, abs=1e-9)
    for c in ports:
        g = granted_order[c]
        assert g == queued_order[c][: len(g)], f"ports at {c} not granted in queue order"
    for tid, (k, tr) in trucks.items():
        if tr.order == "sequential":
            assert served[tid] == list(tr.deliveries[: len(served[tid])])
        else:
            assert len(set(served[tid])) == len(served[tid]) and set(served[tid]) <= set(tr.deliveries)
        assert sim.done_count[k] == len(served[tid])

    # trips: matrix values exactly with noise off, within the clip bounds with noise on
    tau, en = inst.network.time_h, inst.network.energy_kwh
    unc = inst.uncertainty
    for tid, u, v, t0, t1, e0, e1 in trace_trips(sim):
        _, tr = trucks[tid]
        nominal_t, nominal_e = tau[u, v], en[u, v]
        if not noisy:
            assert t1 - t0 == pytest.approx(nominal_t, abs=1e-9)
            assert e1 == pytest.approx(min(tr.battery_kwh, e0 - nominal_e), abs=1e-9)
        else:
            lo, hi = unc.travel.clip
            assert lo * nominal_t - 1e-9 <= t1 - t0 <= hi * nominal_t + 1e-9
            if e1 < tr.battery_kwh - 1e-9:
                elo, ehi = sorted((unc.energy.clip[0] * nominal_e, unc.energy.clip[1] * nominal_e))
                assert elo - 1e-6 <= e0 - e1 <= ehi + 1e-6


# ---------------------------------------------------------------- metrics

def check_metrics(sim: Simulator, step_rewards: float) -> EpisodeMetrics:
    inst = sim.instance
    m = sim.metrics()
    by_time = sim.truncated and sim.t == pytest.approx(inst.decision.max_time_h)
    assert not sim.truncated or by_time, "these episodes can only be cut by the time limit"
    rows = sim.trace_rows
    for k, tm in enumerate(m.trucks):
        tid = inst.trucks[k].id
        assert tm.truck == tid
        span = tm.finish_time_h - 0.0  # every truck starts at hour 0
        if tm.status in ("completed", "failed") or by_time:
            parts = tm.routing_time_h + tm.charging_time_h + tm.waiting_time_h + tm.unloading_time_h
            assert parts == pytest.approx(span, abs=1e-6), (tid, tm)
            assert tm.total_time_h == pytest.approx(parts)
        for x in (tm.routing_time_h, tm.charging_time_h, tm.waiting_time_h, tm.unloading_time_h):
            assert x >= -EPS
        if tm.status == "truncated":
            assert tm.finish_time_h == pytest.approx(inst.decision.max_time_h)
        if tm.status == "completed":
            tr = inst.trucks[k]
            assert tm.deliveries == len(tr.deliveries)
            if tr.end is not None:
                assert inst.network.nodes[sim.node[k]] == tr.end
        assert tm.success == (tm.status == "completed" and (inst.trucks[k].max_duration_h is None
                                                           or tm.finish_time_h <= inst.trucks[k].max_duration_h + 1e-9))
        assert tm.deliveries == sum(1 for r in rows if r[1] == tid and r[2] == "unloaded")
        assert tm.charging_sessions == sum(1 for r in rows if r[1] == tid and r[2] == "charged")
        assert tm.soc_at_finish == pytest.approx(sim.energy[k] / inst.trucks[k].battery_kwh)
    # episode totals are the sums of the per-truck figures
    ts = m.trucks
    assert m.deliveries == sum(t.deliveries for t in ts)
    assert m.charging_sessions == sum(t.charging_sessions for t in ts)
    for name in ("routing_time_h", "charging_time_h", "waiting_time_h", "unloading_time_h", "total_time_h"):
        assert getattr(m, name) == pytest.approx(sum(getattr(t, name) for t in ts), abs=1e-9)
    assert m.soc_at_finish == pytest.approx(sum(t.soc_at_finish for t in ts) / len(ts))
    assert m.failures == sum(t.status == "failed" for t in ts)
    assert m.success == all(t.success for t in ts)
    assert m.steps == sim.steps and m.truncated == sim.truncated
    # the reward is exactly −λ1·(truck-hours) + λ2·deliveries + λ3·failures
    w = inst.decision.reward
    expected = (-w.time * sum(t.finish_time_h for t in ts) + w.delivery * m.deliveries + w.failure * m.failures)
    assert m.reward == pytest.approx(expected, abs=1e-6)
    assert m.reward == pytest.approx(step_rewards, abs=1e-6)
    row = m.row()
    assert row["success"] == float(m.success) and "trucks" not in row
    return m


def run_checked(inst, policy_name: str, scenario: int) -> Simulator:
    sim = Simulator(inst, trace=True)
    sim.reset(scenario)
    policy = make_policy(policy_name, scenario)
    policy.reset(sim, scenario)
    last_t = sim.t
    total = sim.total_reward  # what was realised before the first decision (failures at hour 0)
    while not sim.done:
        check_state(sim)
        assert sim.t >= last_t - EPS
        last_t = sim.t
        a = policy.act(Decision(sim))
        if isinstance(a, tuple):
            assert any(sim.space.kind(x) == CHARGE for x in sim.feasible)
            total += sim.step_charge(a[1])
        else:
            assert a in sim.feasible
            total += sim.step(a)
    check_state(sim)
    assert sim.t >= last_t - EPS
    check_trace(sim, inst.uncertainty.enabled)
    check_metrics(sim, total)
    return sim


# ---------------------------------------------------------------- the properties

DECISIONS = {
    "alpha": st.sampled_from([1.0, 1.2, 2.0]),
    "k_chg": st.integers(0, 3),
    "detour_metric": st.sampled_from(["energy", "time"]),
    "require_reachable_charger": st.booleans(),
    "charge_durations_h": st.sampled_from([[1, 2, 3], [0.25, 0.5, 30.0], [4]]),
}


@PROPS
@given(seed=st.integers(0, 10_000), trucks=st.integers(1, 12), stops=st.integers(1, 4),
       mode=st.sampled_from(["sequential", "flexible"]), noise=st.booleans(),
       policy=st.sampled_from(["random", "heuristic", "continuous"]), scenario=st.integers(0, 2**40),
       decision=st.fixed_dictionaries({}, optional=DECISIONS))
def test_invariants_generated_instances(seed, trucks, stops, mode, noise, policy, scenario, decision):
    inst = _unlimited_steps(random_instance(seed, trucks, stops, mode, noise=noise))
    if "charge_durations_h" in decision:
        decision["charge_durations_h"] = tuple(float(h) for h in decision["charge_durations_h"])
    inst = dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, **decision))
    run_checked(inst, policy, scenario)


@PROPS
@given(n_trucks=st.integers(2, 7), ports=st.integers(1, 2), noise=st.booleans(), flexible=st.booleans(),
       battery=st.sampled_from([150.0, 200.0, 400.0]), policy=st.sampled_from(["random", "heuristic", "continuous"]),
       unloading_noise=st.booleans(), decision=st.fixed_dictionaries({}, optional=DECISIONS),
       scenario=st.integers(0, 2**40))
def test_invariants_tiny_queueing_instances(n_trucks, ports, noise, flexible, battery, policy, unloading_noise,
                                            decision, scenario):
    d = queue_instance(n_trucks, ports, noise, battery, flexible=flexible)
    d["unloading_h_by_node"] = {"n4": 0.5}
    d["decision"].update(decision)
    if unloading_noise:
        d["uncertainty"]["unloading"] = {"enabled": True}
    inst = _unlimited_steps(build(d))
    run_checked(inst, policy, scenario)


def test_queues_form_and_are_served_fcfs():
    """The tiny instances really exercise the queue: waiting time and queue events do occur."""
    waited = queued = 0
    for scenario in range(12):
        for policy in ("random", "heuristic"):
            inst = _unlimited_steps(build(queue_instance(5, 1, noise=scenario % 2 == 1)))
            sim = run_checked(inst, policy, scenario)
            m = sim.metrics()
            waited += m.waiting_time_h > 0
            queued += sum(r[2] == "queue" for r in sim.trace_rows)
    assert waited >= 6 and queued >= 12


def test_fcfs_order_exact_scenario():
    """Three trucks start at a 1-port charger at hour 0: T0 holds the port, T1 then T2 queue; the port
    goes to T1 when T0 leaves, then to T2."""
    d = instance_dict(chargers=[charger("n2", 1)], uncertainty={"enabled": False},
                      trucks=[truck(f"T{k}", "n2", ["n4"], initial=200.0) for k in range(3)])
    sim = Simulator(build(d), trace=True)
    sp = sim.space
    one_hour = sp.charge0
    order = []
    while not sim.done:
        i = sim.active
        order.append((sim.t, i, "charge" if one_hour in sim.feasible else "drive"))
        sim.step(one_hour if one_hour in sim.feasible else next(a for a in sim.feasible if sp.kind(a) == NAV_DELIVERY))
    starts = [(r[0], r[1]) for r in sim.trace_rows if r[2] == "charge_start"]
    assert starts == [(0.0, "T0"), (1.0, "T1"), (2.0, "T2")]
    m = sim.metrics()
    assert [t.waiting_time_h for t in m.trucks] == pytest.approx([0.0, 1.0, 2.0])
    check_trace(sim, noisy=False)


def test_time_limit_truncation_books_every_truck():
    inst = build(queue_instance(4, 1, noise=True))
    inst = dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, max_time_h=3.0, max_steps=10**6))
    sim = run_checked(inst, "random", 1)
    assert sim.truncated and sim.t == 3.0


def test_downhill_energy_is_capped_and_overrides_apply():
    net = line_network(uphill=1.5)  # going left the battery gains energy (negative kWh)
    assert net["energy_kwh"][4][0] < 0
    d = instance_dict(network=net, uncertainty={"enabled": False}, unloading_h_by_node={"n0": 0.7},
                      trucks=[truck("T0", "n4", ["n0"], initial=390.0), truck("T1", "n1", [], end="n3")])
    sim = run_checked(_unlimited_steps(build(d)), "heuristic", 0)
    t0, t1 = sim.metrics().trucks
    assert t0.status == t1.status == "completed"
    assert t0.soc_at_finish == 1.0  # 390 kWh + 100 kWh downhill, capped at 400
    assert t0.unloading_time_h == pytest.approx(0.7) and t0.finish_time_h == pytest.approx(4.7)
    assert t1.deliveries == 0 and t1.finish_time_h == pytest.approx(2.0)  # no deliveries, drives to its end


def test_max_duration_exceeded_is_not_a_success():
    d = instance_dict(trucks=[truck("T0", "n0", ["n1"], max_duration_h=0.5),
                              truck("T1", "n0", ["n1"], max_duration_h=2.0)],
                      uncertainty={"enabled": False})
    sim = run_checked(_unlimited_steps(build(d)), "heuristic", 0)
    late, fine = sim.metrics().trucks
    assert late.status == "completed" and not late.success and late.fail_reason == "exceeded max_duration_h"
    assert fine.success and not sim.metrics().success


def test_stochastic_unloading_varies():
    d = instance_dict(trucks=[truck(f"T{k}", "n0", ["n1", "n3", "n4"]) for k in range(6)],
                      uncertainty={"enabled": True, "unloading": {"enabled": True}})
    sim = run_checked(_unlimited_steps(build(d)), "heuristic", 0)
    times = [t.unloading_time_h for t in sim.metrics().trucks]
    assert len({round(x, 9) for x in times}) > 1 and all(x != pytest.approx(0.6) for x in times)


def test_stranded_truck_fails_at_minimum_energy():
    # α = 1 and a trip that needs almost all usable energy: with noise, some scenarios strand the truck
    d = instance_dict(trucks=[truck("T0", "n0", ["n4"], battery=240.0, min_energy=10.0)],
                      chargers=[charger("n2", 1)], uncertainty={"enabled": True, "energy": {"noise_cv": 0.3}},
                      decision={"alpha": 1.0, "require_reachable_charger": False})
    failed = 0
    for scenario in range(40):
        sim = run_checked(_unlimited_steps(build(d)), "random", scenario)
        tm = sim.metrics().trucks[0]
        if tm.fail_reason == "battery depleted on the road":
            failed += 1
            assert sim.energy[0] == pytest.approx(10.0)
            assert tm.routing_time_h > 0
    assert failed > 0


def _screening_trap() -> dict:
    """S → D1 → D2 with chargers A (behind D1, near) and B (just before D2, out of reach from D1)."""
    nodes = ["S", "D1", "D2", "A", "B"]
    e = {("S", "D1"): 100, ("D1", "D2"): 160, ("D1", "A"): 30, ("A", "D1"): 30, ("D1", "B"): 150,
         ("B", "D2"): 20, ("A", "D2"): 170, ("A", "B"): 140, ("B", "A"): 140}
    ee = [[0.0 if u == v else float(e.get((u, v), 200.0)) for v in nodes] for u in nodes]
    net = {"nodes": nodes, "energy_kwh": ee, "travel_time_h": [[x / 50.0 for x in row] for row in ee]}
    return instance_dict(network=net, trucks=[truck("T0", "S", ["D1", "D2"], battery=250.0, min_energy=10.0)],
                         chargers=[charger("A", 1), charger("B", 1)], uncertainty={"enabled": False},
                         decision={"alpha": 1.2, "k_chg": 1, "require_reachable_charger": True})


def test_charger_screening_offers_the_reachable_charger_that_admitted_the_delivery():
    """k_chg = 1. After delivering at D1 the smallest-detour charger toward D2 is B (out of reach);
    A is reachable, and it is what made D1 admissible (require_reachable_charger). The screening
    ranks only reachable chargers, so A is offered and the truck is not stranded."""
    d = _screening_trap()
    sim = Simulator(build(d))
    sim.reset(0)
    C = sim.space.n_chargers
    assert C in Decision(sim).actions  # drive to the first delivery
    sim.step(C)
    assert sim.node[0] == sim.instance.network.index["D1"]
    assert Decision(sim).actions == [0]  # charger A only: D2 and B are out of reach
    m = run_checked(_unlimited_steps(build(d)), "heuristic", 0).metrics()  # charges at A, then D2
    assert m.success and m.charging_sessions == 1, m.trucks[0].fail_reason


# ---------------------------------------------------------------- known bugs: truncation by the step limit

def _two_trucks_sharing_a_stop(max_steps: int):
    d = instance_dict(trucks=[truck("T0", "n0", ["n1", "n3"]), truck("T1", "n0", ["n1", "n4"])],
                      uncertainty={"enabled": False})
    inst = build(d)
    return dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, max_steps=max_steps))


def test_step_limit_truncation_does_not_double_count():
    # T0 and T1 both unload at n1 until 1.2 h; T0's decision at 1.2 h is the 3rd and last step, while
    # T1's decision at 1.2 h is still in the event queue (status still 'unloading').
    sim = Simulator(_two_trucks_sharing_a_stop(3), trace=True)
    while not sim.done:
        sim.step(next(a for a in sim.feasible if sim.space.kind(a) == NAV_DELIVERY))
    assert sim.truncated
    for tm in sim.metrics().trucks:
        assert tm.unloading_time_h == pytest.approx(0.2)  # T1 gets 0.4
        assert tm.total_time_h == pytest.approx(tm.finish_time_h)  # T1: 1.4 h of activity in 1.2 h


def test_step_limit_truncation_when_a_port_was_just_handed_over():
    d = instance_dict(trucks=[truck("T0", "n2", ["n3"]), truck("T1", "n2", ["n4"])],
                      uncertainty={"enabled": False})
    inst = build(d)
    inst = dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, max_steps=1))
    sim = Simulator(inst)
    assert sim.active == 0 and list(sim.queue[0]) == [1]  # T1 waits for T0's port
    leave = next(a for a in sim.feasible if sim.space.kind(a) == NAV_DELIVERY)
    sim.step(leave)  # T0 leaves, the port passes to T1, the step limit is reached
    assert sim.truncated
    assert sim.metrics().trucks[1].waiting_time_h == 0.0


def test_end_node_at_a_charger_completes():
    d = instance_dict(trucks=[truck("T0", "n2", ["n3"], order="flexible", end="n2")], uncertainty={"enabled": False})
    sim = Simulator(build(d), trace=True)
    while not sim.done:
        sim.step(FleetHeuristic().act(Decision(sim)))
    tm = sim.metrics().trucks[0]
    assert tm.status == "completed" and tm.success  # got: failed, 'no feasible action'
    assert math.isclose(tm.finish_time_h, 2.2)
