"""Determinism and common random numbers: same seed ⇒ same metrics, in this process and in fresh ones."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from etruck_opt.policies.base import Decision
from etruck_opt.policies.heuristic import FleetHeuristic
from etruck_opt.policies.random_feasible import RandomFeasible
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.helpers import ROOT, build, queue_instance, random_instance, shipped, trace_trips


def _row(m) -> dict:
    r = m.row()
    r.pop("exec_time_s")  # wall-clock time of the policy: the only non-deterministic figure
    return r


@pytest.mark.parametrize("policy", ["heuristic", "random"])
def test_same_seed_same_metrics_two_simulators(policy):
    inst = shipped("10T3S")
    make = (lambda: FleetHeuristic()) if policy == "heuristic" else (lambda: RandomFeasible(3))
    a, b = Simulator(inst, trace=True), Simulator(inst, trace=True)
    for seed in (0, 1, 17):
        ma, mb = run_episode(a, make(), seed), run_episode(b, make(), seed)
        assert _row(ma) == _row(mb)
        assert ma.trucks == mb.trucks
        assert a.trace_rows == b.trace_rows


def test_reset_restores_the_scenario():
    inst = build(queue_instance(5, 1, noise=True))
    sim = Simulator(inst, trace=True)
    first = _row(run_episode(sim, RandomFeasible(1), 4))
    trace = list(sim.trace_rows)
    run_episode(sim, RandomFeasible(1), 5)  # something else in between
    again = _row(run_episode(sim, RandomFeasible(1), 4))
    assert again == first and sim.trace_rows == trace


def test_different_seeds_differ():
    inst = shipped("10T3S")
    sim = Simulator(inst)
    rows = {json.dumps(_row(run_episode(sim, FleetHeuristic(), s)), sort_keys=True) for s in range(4)}
    assert len(rows) > 1


def _simulate_json(seed_env: str) -> dict:
    env = dict(os.environ, PYTHONHASHSEED=seed_env)
    r = subprocess.run([sys.executable, "-m", "etruck_opt.cli", "simulate", "instances/10T3S.json", "--scenarios", "3",
                        "--seed", "5", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_same_seed_same_episodes_in_fresh_processes():
    # different hash seeds too, so nothing may depend on str/set hashing
    with ThreadPoolExecutor(max_workers=2) as pool:
        one, two = pool.map(_simulate_json, ["1", "12345"])
    strip = lambda out: [{k: v for k, v in e.items() if k != "exec_time_s"} for e in out["episodes"]]  # noqa: E731
    assert len(one["episodes"]) == 3
    assert strip(one) == strip(two)
    assert [e["scenario"] for e in one["episodes"]] == [5, 6, 7]
    # and identical to a run in this process
    inst = shipped("10T3S")
    sim = Simulator(inst)
    here = [_row(run_episode(sim, FleetHeuristic(), s)) for s in (5, 6, 7)]
    for mine, theirs in zip(here, strip(one)):
        for k, v in mine.items():
            assert theirs[k] == pytest.approx(v, abs=1e-9), k


class _FirstTripThenRandom:
    """Follows `lead` for the given truck's first decision; random for everything else."""

    def __init__(self, truck: int, lead, seed: int):
        self.truck, self.lead, self.rnd = truck, lead, RandomFeasible(seed)
        self.first_done = False

    def reset(self, sim, seed):
        self.first_done = False
        self.rnd.reset(sim, seed)
        self.lead.reset(sim, seed)

    def act(self, d: Decision):
        if d.truck == self.truck and not self.first_done:
            self.first_done = True
            return self.lead.act(d)
        return self.rnd.act(d)


def _first_trip(sim, tid):
    return next(t for t in trace_trips(sim) if t[0] == tid)


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_common_random_numbers_first_trip(seed):
    """Two different policies whose truck T9 makes the same first trip (at hour 0) see the same
    realised travel time and energy on it, although the other trucks acted differently before."""
    inst = shipped("10T3S")
    a, b = Simulator(inst, trace=True), Simulator(inst, trace=True)
    last = len(inst.trucks) - 1
    tid = inst.trucks[last].id
    run_episode(a, FleetHeuristic(), seed)
    run_episode(b, _FirstTripThenRandom(last, FleetHeuristic(), 99 + seed), seed)
    # the policies really did act differently on the trucks deciding before T9
    firsts_a = [r[3] for r in a.trace_rows if r[2] == "depart"][:last]
    firsts_b = [r[3] for r in b.trace_rows if r[2] == "depart"][:last]
    assert firsts_a != firsts_b
    ta, tb = _first_trip(a, tid), _first_trip(b, tid)
    assert ta[1:4] == tb[1:4]  # same from, to, departure time
    assert ta[4] == tb[4]      # same realised arrival time …
    assert ta[6] == tb[6]      # … and energy
    assert ta[4] - ta[3] != pytest.approx(inst.network.time_h[ta[1], ta[2]], abs=1e-6)  # and it was noisy


def test_common_random_numbers_same_trip_same_bucket_any_history():
    """The realised noise of a trip depends on (scenario, truck, from, to, half-hour, repeat) only."""
    inst = random_instance(2, 3, 2, "sequential")
    a = Simulator(inst, trace=True)
    run_episode(a, FleetHeuristic(), 8)
    b = Simulator(inst, trace=True)
    run_episode(b, FleetHeuristic(), 8)
    c = Simulator(inst, trace=True)
    run_episode(c, FleetHeuristic(), 9)
    assert trace_trips(a) == trace_trips(b)
    assert trace_trips(a) != trace_trips(c)
