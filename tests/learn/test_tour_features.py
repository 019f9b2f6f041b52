"""The tour feature (`NetConfig.tour_features`): a flexible truck's delivery action carries how many
hours longer its remaining tour gets when that delivery comes next (the rest in reference order),
against the best one offered; other actions and sequential trucks carry 0."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.charge_menu import reference_tour
from etruck_opt.learn.graph_obs import TIME_SCALE_H, TOUR_FEATURES, GraphBuilder, action_width
from etruck_opt.network import synthetic
from etruck_opt.sim.engine import Simulator
from etruck_opt.solvers.heuristics.tsp import tour_cost

torch.set_num_threads(1)
NET = synthetic(0)


def _decisions(seed: int, mode: str = "flexible", trucks: int = 2, stops: int = 6):
    """Every decision of a deterministic episode that takes a random feasible action."""
    sim = Simulator(generate_instance(NET, trucks, stops, mode, seed, network_path="synthetic:0"), deterministic=True)
    sim.reset(seed)
    rng = np.random.default_rng(seed)
    while not sim.done:
        yield sim
        sim.step(sim.feasible[int(rng.integers(len(sim.feasible)))])


def _by_hand(sim, b: GraphBuilder, i: int, v: int) -> float:
    """Hours of here → v → the other remaining deliveries in reference order → the end."""
    ref = [u for u in reference_tour(sim, i) if u in sim.remaining[i] and u != v]
    end = sim.end_node[i] if sim.end_node[i] >= 0 else None
    return sim.tau[sim.node[i]][v] + tour_cost(sim.tau, v, ref, end)


@pytest.mark.parametrize("need", [0, 4])
def test_the_regret_of_every_delivery_action_follows_its_definition(need):
    seen = 0
    for seed in range(3):
        for sim in _decisions(seed):
            i = sim.active
            b = GraphBuilder(sim, need, tour_features=True)
            g = b.build()
            plain = GraphBuilder(sim, need).build()
            assert g.a_feat.shape[1] == action_width(need, False, True) == plain.a_feat.shape[1] + TOUR_FEATURES
            np.testing.assert_array_equal(g.a_feat[:, :-TOUR_FEATURES], plain.a_feat)
            C, D = sim.space.n_chargers, sim.space.max_deliveries
            reg = g.a_feat[:, -1].astype(np.float64) * TIME_SCALE_H
            is_d = (g.actions >= C) & (g.actions < C + D)
            assert np.all(reg[~is_d] == 0.0)
            if not is_d.any():
                continue
            cost = np.array([_by_hand(sim, b, i, sim.stops[i][a - C]) for a in g.actions[is_d].tolist()])
            np.testing.assert_allclose(reg[is_d], cost - cost.min(), atol=1e-5)
            assert reg[is_d].min() == 0.0
            seen += int(is_d.sum() > 1)
    assert seen > 10  # decisions among several deliveries were met


def test_the_reference_tour_is_a_local_optimum_and_sequential_trucks_get_no_regret():
    sim = next(_decisions(0))
    tour = reference_tour(sim, 0)
    assert sorted(tour) == sorted(sim.stops[0])
    end = sim.end_node[0] if sim.end_node[0] >= 0 else None
    best = tour_cost(sim.tau, sim.start_node[0], tour, end)
    for a in range(len(tour) - 1):  # no single swap of neighbours shortens it
        t = list(tour)
        t[a], t[a + 1] = t[a + 1], t[a]
        assert tour_cost(sim.tau, sim.start_node[0], t, end) >= best - 1e-9
    for s in _decisions(1, mode="sequential"):
        assert np.all(GraphBuilder(s, tour_features=True).build().a_feat[:, -1] == 0.0)
