"""Run a policy through episodes of the simulator and collect metrics."""
from __future__ import annotations

import time
from typing import Any

from ..policies.base import Decision
from .engine import Simulator
from .metrics import EpisodeMetrics


def run_episode(sim: Simulator, policy: Any, seed: int) -> EpisodeMetrics:
    """One scenario: reset(seed), ask the policy at each decision; exec_time_s is policy time."""
    sim.reset(seed)
    policy.reset(sim, seed)
    spent = 0.0
    while not sim.done:
        t0 = time.perf_counter()
        a = policy.act(Decision(sim))
        spent += time.perf_counter() - t0
        if isinstance(a, tuple):  # planners: ("charge", hours) or ("drive", node_index)
            (sim.step_charge if a[0] == "charge" else sim.step_drive)(a[1])
        else:
            sim.step(a)
    deviations = int(getattr(policy, "deviations", 0))
    m = sim.metrics(spent)
    if deviations:
        from dataclasses import replace

        m = replace(m, plan_deviations=deviations)
    return m
