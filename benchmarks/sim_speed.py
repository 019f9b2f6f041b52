"""Simulator speed: decision steps/s and events/s, counting step + feasible action set + flat
observation (and separately with the policy's own time), for 10T3S and 100T3S.

    python benchmarks/sim_speed.py [--network DIR] [--seconds 3]

Uses the California network when ../shared/data/california exists (or --network), else synthetic.
Runs on one core (the process is single-threaded).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from etruck_opt.generate import generate_instance
from etruck_opt.network import resolve_network
from etruck_opt.policies import load_policy
from etruck_opt.policies.base import Decision
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.observation import FlatObserver

CALIFORNIA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "california"


def measure(sim: Simulator, policy, seconds: float) -> dict:
    """Run whole episodes for `seconds`; time the simulator part and the policy part apart."""
    obs = FlatObserver(sim)
    steps = events = episodes = 0
    sim_time = pol_time = 0.0
    wall0 = time.perf_counter()
    while time.perf_counter() - wall0 < seconds:
        t0 = time.perf_counter()
        sim.reset(episodes)
        obs.observe()
        sim_time += time.perf_counter() - t0
        policy.reset(sim, episodes)
        while not sim.done:
            t1 = time.perf_counter()
            a = policy.act(Decision(sim))
            t2 = time.perf_counter()
            sim.step(a)
            obs.observe()
            sim_time += time.perf_counter() - t2
            pol_time += t2 - t1
            steps += 1
        events += sim.events
        episodes += 1
    return {"steps": steps, "episodes": episodes, "sim_steps_per_s": steps / sim_time,
            "events_per_s": events / sim_time, "with_policy_steps_per_s": steps / (sim_time + pol_time)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--network", default=str(CALIFORNIA) if CALIFORNIA.exists() else "synthetic")
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    net, _ = resolve_network(args.network)
    label = "california" if Path(args.network).name == "california" else args.network
    print(f"network: {label}")
    print(f"{'setting':8} {'policy':10} {'decisions/s':>12} {'events/s':>10} {'with policy/s':>14} {'episodes':>9}")
    for trucks in (10, 100):
        inst = generate_instance(net, trucks, 3, "sequential", seed=0)
        sim = Simulator(inst)
        for name in ("random", "heuristic"):
            r = measure(sim, load_policy(name, inst, 0), args.seconds)
            print(f"{trucks}T3S{'':4} {name:10} {r['sim_steps_per_s']:12,.0f} {r['events_per_s']:10,.0f} "
                  f"{r['with_policy_steps_per_s']:14,.0f} {r['episodes']:9d}")


if __name__ == "__main__":
    main()
