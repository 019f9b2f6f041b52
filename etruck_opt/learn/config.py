"""GraphPPO's hyper-parameters, importable without torch (the CLI shows them as defaults)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PPOConfig:
    """PPO hyper-parameters, rollout sizes, credit assignment and the validation schedule."""

    n_envs: int = 64
    n_steps: int = 64            # decisions per environment per rollout (at least; episodes are finished)
    epochs: int = 3
    minibatch: int = 512
    lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scale: float = 1.0 / 500.0
    credit: str = "truck"
    eval_every: int = 25_000     # environment steps between validations (and checkpoints)
    eval_scenarios: int = 20     # per setting
