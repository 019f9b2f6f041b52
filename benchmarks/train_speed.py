"""GraphPPO speed on 10T3S: end-to-end training throughput (collection + PPO update) in environment
steps per second, and per-decision inference latency including the graph building.

    python benchmarks/train_speed.py [--network synthetic|DIR] [--rollouts 3] [--episodes 20] [--model PATH]

Targets (issue 5): ≥ 500 training steps/s; ≤ 2 ms per decision. Runs on one thread. On a shared
machine the figures move with the load, which is printed beside them.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import torch

from etruck_opt.learn.graph_net import NetConfig
from etruck_opt.learn.graph_obs import GraphBuilder, collate
from etruck_opt.learn.graphppo import GraphPPOTrainer, PPOConfig
from etruck_opt.learn.policies import GraphPPOPolicy, load_graphppo
from etruck_opt.policies.base import Decision
from etruck_opt.scenarios import ScenarioSource, Setting
from etruck_opt.sim.engine import Simulator

ROOT = Path(__file__).resolve().parents[1]


def training_throughput(source: ScenarioSource, rollouts: int, out: Path, init: str | None) -> dict:
    trained = None
    if init:  # start from trained weights: episodes as long as in the bulk of a training run
        from etruck_opt.learn.graphppo import load_model

        trained = load_model(init)[0]
    net = trained.cfg if trained is not None else NetConfig()
    tr = GraphPPOTrainer(source, 0, PPOConfig(eval_every=10**12), net, out, out.with_suffix(".csv"), True)
    if trained is not None:
        tr.model.load_state_dict(trained.state_dict())
    tr._update(tr._collect()[0])  # warm-up rollout
    steps = 0
    t_col = t_upd = 0.0
    for _ in range(rollouts):
        t0 = time.perf_counter()
        buf, _ = tr._collect()
        t1 = time.perf_counter()
        tr._update(buf)
        t2 = time.perf_counter()
        steps += len(buf)
        t_col += t1 - t0
        t_upd += t2 - t1
    return {"steps": steps, "steps_per_s": steps / (t_col + t_upd), "collect_ms": 1e3 * t_col / steps,
            "update_ms": 1e3 * t_upd / steps, "epochs": tr.cfg.epochs}


def inference_latency(source: ScenarioSource, policy: GraphPPOPolicy, episodes: int) -> dict:
    per: list[float] = []
    build = actor = torch_s = 0.0
    n = 0
    for s in range(episodes):
        sim = Simulator(source.make(s))
        sim.reset(s)
        policy.reset(sim, s)
        gb = GraphBuilder.for_net(sim, policy.model.cfg)
        while not sim.done:
            t0 = time.perf_counter()
            a = policy.act(Decision(sim))
            per.append(time.perf_counter() - t0)
            # the same decision again, timed by part: the graph, the policy's numpy actor, and the
            # torch network's batch + forward (the training path) for comparison
            t1 = time.perf_counter()
            g = gb.build()
            t2 = time.perf_counter()
            policy.actor.logits(g)
            t3 = time.perf_counter()
            b = collate([g])
            with torch.inference_mode():
                policy.model(b, value=False)
            t4 = time.perf_counter()
            build, actor, torch_s, n = build + t2 - t1, actor + t3 - t2, torch_s + t4 - t3, n + 1
            if isinstance(a, tuple):  # a charge-to-need candidate
                sim.step_charge(a[1])
            else:
                sim.step(a)
    per.sort()
    return {"decisions": len(per), "mean_ms": 1e3 * statistics.fmean(per), "p50_ms": 1e3 * per[len(per) // 2],
            "p95_ms": 1e3 * per[int(0.95 * (len(per) - 1))], "build_ms": 1e3 * build / n, "actor_ms": 1e3 * actor / n,
            "torch_ms": 1e3 * torch_s / n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--network", default="synthetic")
    ap.add_argument("--rollouts", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--model", help="GraphPPO checkpoint for the latency (default: the shipped 10T3S one)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    source = ScenarioSource(args.network, [Setting.parse("10T3S")])
    net = source.network_name.split(":")[0]
    model = args.model or next((str(p) for p in sorted((ROOT / "models").glob(f"graphppo-10T3S-{net}*.pt"))), None)
    cfg = NetConfig()
    print(f"GraphPPO speed, 10T3S on {source.network_name}; torch {torch.__version__}, 1 thread; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"network: hidden {cfg.hidden}, message {cfg.message}, {cfg.layers} state layers, "
          f"{cfg.action_layers} action layers")
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / "etruck_train_speed.pt"
    tp = training_throughput(source, args.rollouts, tmp, model)
    start = f"from {Path(model).name}" if model else "from scratch"
    print(f"training ({start}): {tp['steps']} steps over {args.rollouts} rollouts (64 envs, {tp['epochs']} epochs): "
          f"{tp['steps_per_s']:.0f} env steps/s  (collect {tp['collect_ms']:.3f} ms/step, "
          f"update {tp['update_ms']:.3f} ms/step)   target ≥ 500")
    if model:
        policy = load_graphppo(model)
        label = Path(model).name
    else:
        from etruck_opt.learn.graph_net import GraphActorCritic

        policy, label = GraphPPOPolicy(GraphActorCritic(cfg)), "untrained weights"
    lat = inference_latency(source, policy, args.episodes)
    print(f"inference ({label}, greedy, {lat['decisions']} decisions): {lat['mean_ms']:.3f} ms/decision mean, "
          f"p50 {lat['p50_ms']:.3f}, p95 {lat['p95_ms']:.3f}  (graph {lat['build_ms']:.3f} + numpy actor "
          f"{lat['actor_ms']:.3f}; the torch batch + forward would take {lat['torch_ms']:.3f})   target ≤ 2 ms")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
