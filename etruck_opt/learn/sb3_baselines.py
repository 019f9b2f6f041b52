"""The paper's baselines: Stable-Baselines3 PPO and sb3-contrib MaskablePPO on the flat observation.

Both run with the libraries' default hyper-parameters (as the paper) on `EtruckEnv` unmodified:
one environment, a fresh instance of the setting drawn at every reset. PPO sees no mask (an
infeasible choice strands the truck, with the failure penalty); MaskablePPO reads `action_masks()`.
The checkpoint keeps the policy's state dict (no pickled objects) and the flat layout it was
trained for, so that `weights_only=True` loading works and a mismatched instance is refused.
SB3 trains whole rollouts (`n_steps`, 2048 by default): a run stops at the first rollout that
reaches the asked steps, and `SB3Run.steps` says how many it took.
"""
from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ..errors import InstanceError
from .checkpoint import load_checkpoint, load_state, save_checkpoint

FLAT_VERSION = "etruck-flat/1"


def flat_layout(sim: Any) -> dict:
    """The flat observation's layout for a simulator (what a PPO / MaskPPO net was sized for)."""
    from ..sim.observation import flat_size

    sp = sim.space
    return {"version": FLAT_VERSION, "flat_size": flat_size(sim), "n_actions": sp.n, "n_chargers": sp.n_chargers,
            "max_deliveries": sp.max_deliveries, "durations": list(sp.durations)}


def flat_layout_of_instance(inst: Any) -> dict:
    """The flat observation's layout for an instance, without building a simulator."""
    from ..sim.actions import ActionSpace
    from ..sim.observation import FLEET_FEATURES, TRUCK_FEATURES

    sp = ActionSpace.of(inst)
    return {"version": FLAT_VERSION, "flat_size": 3 * sp.n + 2 * len(inst.chargers) + TRUCK_FEATURES + FLEET_FEATURES,
            "n_actions": sp.n, "n_chargers": sp.n_chargers, "max_deliveries": sp.max_deliveries,
            "durations": list(sp.durations)}


def _algo(method: str):
    if method == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if method == "maskppo":
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    raise ValueError(f"unknown SB3 method {method!r}")


def build_net(method: str, layout: dict, path: Any = "checkpoint") -> torch.nn.Module:
    """The default SB3 MLP actor-critic for a flat layout, with untrained weights."""
    try:
        obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(int(layout["flat_size"]),), dtype=np.float32)
        act_space = gym.spaces.Discrete(int(layout["n_actions"]))
    except (KeyError, TypeError, ValueError):
        raise InstanceError(path, "layout", "not a flat-observation layout") from None
    if method == "maskppo":
        from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy as Pol
    else:
        from stable_baselines3.common.policies import ActorCriticPolicy as Pol
    return Pol(obs_space, act_space, lambda _: 3e-4)


class _CsvLog:
    """SB3 callback: one CSV row per rollout (steps, wall time, mean episode reward and length)."""

    def __init__(self, path: Path, t0: float, wall0: float):
        from stable_baselines3.common.callbacks import BaseCallback

        outer = self

        class Cb(BaseCallback):
            def _on_step(self) -> bool:
                return True

            def _on_rollout_end(self) -> None:
                buf = self.model.ep_info_buffer
                r = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
                n = float(np.mean([e["l"] for e in buf])) if buf else float("nan")
                outer.write({"step": self.model.num_timesteps, "wall_s": round(wall0 + time.perf_counter() - t0, 2),
                             "train_reward": r, "episode_len": n})

        self.path = path
        self.cb = Cb()

    def write(self, row: dict) -> None:
        new = not self.path.exists()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)


@dataclass(frozen=True)
class SB3Run:
    """What a PPO / MaskablePPO run did: environment steps in total (whole rollouts of `rollout`
    steps, so possibly more than asked), wall time, and the flat layout it was trained for."""

    steps: int
    wall_s: float
    rollout: int
    layout: dict


def train_sb3(method: str, source: Any, steps: int, seed: int, out: str | os.PathLike, resume: bool = False,
              log: str | os.PathLike | None = None, quiet: bool = False, threads: int = 1,
              algo_kwargs: dict | None = None) -> SB3Run:
    """Train PPO / MaskablePPO (library defaults, or `algo_kwargs`) on `threads` torch threads until
    the first whole rollout that reaches `steps` environment steps; save the checkpoint (the caller
    writes the card)."""
    from ..sim.env import EtruckEnv
    from .progress import TrainProgress

    if len(source.settings) != 1:
        raise InstanceError("--settings", "settings", f"{method} uses the flat observation, whose size depends on "
                                                      "the setting: train one setting at a time")
    torch.set_num_threads(max(1, int(threads)))
    out = Path(out)
    env = EtruckEnv(generator=lambda s: source.make(s, 0))
    Algo = _algo(method)
    model = Algo("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **(algo_kwargs or {}))
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default makes a /tmp/SB3-* folder per run
    layout = flat_layout(env.sim)
    done, wall0 = 0, 0.0
    if resume and out.exists():
        data = load_checkpoint(out, method=method, layout=layout)
        load_state(model.policy, data["model"], out)
        if "optimizer" in data:
            model.policy.optimizer.load_state_dict(data["optimizer"])
        tr = data.get("train", {})
        done, wall0 = int(tr.get("steps", 0)), float(tr.get("wall_s", 0.0))
        model.num_timesteps = done
    t0 = time.perf_counter()
    logger = _CsvLog(Path(log) if log else out.with_suffix(".csv"), t0, wall0)
    rollout = int(model.n_steps * model.n_envs)
    if steps > done:
        target = done + -(-(steps - done) // rollout) * rollout  # what SB3 will train: whole rollouts
        with TrainProgress(target, f"{method} {source.settings[0].name}", done, quiet) as bar:
            model.learn(total_timesteps=steps - done, callback=[logger.cb, bar.sb3_callback()],
                        reset_num_timesteps=not resume)
    wall = wall0 + time.perf_counter() - t0
    total = max(int(model.num_timesteps), done)
    train = {"steps": total, "wall_s": wall, "seed": seed, "network": source.network_spec,
             "settings": [s.__dict__ for s in source.settings]}
    save_checkpoint(out, {"method": method, "layout": layout, "model": model.policy.state_dict(),
                          "optimizer": model.policy.optimizer.state_dict(), "train": train})
    if not quiet:
        rate = (total - done) / max(wall - wall0, 1e-9)
        sys.stderr.write(f"{method}: {total} steps in {wall:.0f} s ({rate:.0f} steps/s)\n")
    return SB3Run(total, wall, rollout, layout)
