"""The stranding rule (`sim.actions.strands`, `charged_energy`) and GraphPPO's guard built on it:
a charge after which the truck can drive nowhere fails it, so the policy never chooses one while
another action remains."""
from __future__ import annotations

import copy

import numpy as np
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.imitation import new_model
from etruck_opt.learn.policies import GraphPPOPolicy
from etruck_opt.network import synthetic
from etruck_opt.policies.base import Decision
from etruck_opt.sim.actions import charged_energy, strands
from etruck_opt.sim.engine import Simulator

torch.set_num_threads(1)
NET = synthetic(0)


def _port_states(seeds: range):
    """(sim, truck, charge actions) at every port decision of one-truck deterministic episodes that
    drive to far chargers and charge briefly once low, so that some charges strand the truck."""
    for seed in seeds:
        sim = Simulator(generate_instance(NET, 1, 4, "sequential", seed, network_path="synthetic:0"),
                        deterministic=True)
        sim.reset(seed)
        while not sim.done:
            i, sp = sim.active, sim.space
            charges = [a for a in sim.feasible if a >= sp.charge0]
            if charges:
                yield sim, i, charges
            to_c = [a for a in sim.feasible if a < sp.n_chargers]
            low = sim.energy[i] < 0.3 * sim.cap[i]
            sim.step(charges[0] if charges and low else (to_c[-1] if to_c else sim.feasible[0]))


def test_strands_predicts_the_simulators_failure_exactly():
    seen = {True: 0, False: 0}
    for sim, i, charges in _port_states(range(12)):
        sp = sim.space
        outcome = []
        for a in charges:
            e = charged_energy(sim, i, sp.durations[a - sp.charge0])
            assert abs(e - sim.est_energy[sim.feasible.index(a)]) < 1e-9  # the simulator's own timing
            after = copy.deepcopy(sim)
            after.step(a)
            failed = after.fail_reason[i] == "no feasible action"
            assert strands(sim, i, e) == failed
            seen[failed] += 1
            outcome.append((e, failed))
        # monotone in the energy: the stranding charges are the lowest ones
        by_energy = [f for _, f in sorted(outcome)]
        assert by_energy == sorted(by_energy, reverse=True)
    assert seen[True] and seen[False]  # both outcomes occur in these episodes


def _stranding_state():
    for sim, i, charges in _port_states(range(12)):
        sp = sim.space
        bad = [a for a in charges if strands(sim, i, charged_energy(sim, i, sp.durations[a - sp.charge0]))]
        if bad and len(bad) < len(sim.feasible):
            return copy.deepcopy(sim), bad
    raise AssertionError("no state with a stranding charge and another action")


def test_the_policy_never_chooses_a_stranding_charge_and_otherwise_keeps_its_argmax():
    sim, bad = _stranding_state()
    pol = GraphPPOPolicy(new_model(0), greedy=True)
    pol.reset(sim, 0)
    acts = list(sim.feasible)
    # logits that rank the stranding charges first, then the others in reverse order
    forced = np.array([10.0 + k if a in bad else -float(k) for k, a in enumerate(acts)], dtype=np.float32)
    pol.actor.logits = lambda g: forced.copy()
    chosen = pol.act(Decision(sim))
    assert chosen not in bad
    assert chosen == next(a for a in acts if a not in bad)  # the best of the rest, by the same logits
    dist = pol.distribution(sim)
    assert all(dist[a] == 0.0 for a in bad) and abs(sum(dist.values()) - 1.0) < 1e-6
    # without a stranding charge among the favoured ones, the choice is the plain argmax
    plain = np.array([-10.0 if a in bad else float(k) for k, a in enumerate(acts)], dtype=np.float32)
    pol.actor.logits = lambda g: plain.copy()
    assert pol.act(Decision(sim)) == acts[int(plain.argmax())]
