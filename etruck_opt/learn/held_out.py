"""The held-out evaluation of a trained policy for its model card: the policy (greedy) beside the
fleet heuristics on scenarios 0..n−1 of every training setting (the seeds of `etruck simulate --seed 0`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..policies import load_policy
from ..policies.registry import policy_names
from ..scenarios import ScenarioSource
from ..sim.metrics import card_summary
from .graphppo import evaluate_model, evaluate_policy

# the paper's fleet heuristic, our α-conservative variant, and the paper's 1T20S tour heuristic
BASELINES = ("heuristic", "heuristic+", "nn2opt-tour")


@dataclass(frozen=True)
class HeldOutEvaluation:
    """Per setting name, per policy: its card figures (`card_summary`) on scenarios 0..scenarios−1."""

    scenarios: int
    per_setting: dict[str, dict[str, dict[str, float]]]
    policy_mode: str = "greedy"

    @property
    def seeds(self) -> str:
        """The scenario seeds as the card writes them, '0..99'."""
        return f"0..{self.scenarios - 1}"

    def to_dict(self) -> dict[str, Any]:
        """The card's `evaluation` entry (JSON)."""
        return {"scenarios": self.scenarios, "seeds": self.seeds, "policy_mode": self.policy_mode,
                "per_setting": self.per_setting}


def evaluate_held_out(method: str, policy_or_model: Any, source: ScenarioSource, n: int) -> HeldOutEvaluation:
    """Per setting of `source`: the policy (a GraphPPO model when `method` is graphppo, else a policy
    object) and the registered BASELINES (the tour heuristic only on flexible settings) on seeds 0..n−1."""
    seeds = list(range(n))
    per_setting: dict[str, dict[str, dict[str, float]]] = {}
    known = policy_names()
    for k, s in enumerate(source.settings):
        make = (lambda kk: (lambda seed: source.make(seed, kk)))(k)
        if method == "graphppo":
            m = card_summary(evaluate_model(policy_or_model, make, seeds))
        else:
            m = card_summary(evaluate_policy(policy_or_model, make, seeds))
        entry = {method: m}
        for b in BASELINES:
            if b in known and (b != "nn2opt-tour" or s.mode == "flexible"):
                entry[b] = card_summary(evaluate_policy(load_policy(b), make, seeds))
        per_setting[s.name] = entry
    return HeldOutEvaluation(n, per_setting)
