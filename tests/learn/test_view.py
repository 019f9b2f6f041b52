"""The truck view (`NetConfig.view_trucks`): the state graph holds the active truck and its nearest
others only, while stations and actions still see the whole fleet."""
from __future__ import annotations

import numpy as np
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.graph_obs import GraphBuilder
from etruck_opt.network import synthetic
from etruck_opt.sim.engine import DONE, ROUTING, Simulator

torch.set_num_threads(1)
NET = synthetic(0)


def _decisions(seed: int, trucks: int = 8):
    sim = Simulator(generate_instance(NET, trucks, 3, "sequential", seed, network_path="synthetic:0"),
                    deterministic=True)
    sim.reset(seed)
    rng = np.random.default_rng(seed)
    while not sim.done:
        yield sim
        sim.step(sim.feasible[int(rng.integers(len(sim.feasible)))])


def _where(sim, i: int) -> int:
    return sim.target[i] if sim.status[i] == ROUTING else sim.node[i]


def test_a_view_as_large_as_the_fleet_changes_nothing():
    for k, sim in enumerate(_decisions(0, trucks=5)):
        alive = np.flatnonzero(np.asarray(sim.status) < DONE)
        if sim.active >= 0:  # the view itself, asked for as many trucks as there are, keeps them all
            wide = GraphBuilder(sim, 4, view_trucks=len(alive))
            np.testing.assert_array_equal(wide._view(np.asarray(sim.status), alive, sim.active), alive)
        a, b = GraphBuilder(sim, 4).build(), GraphBuilder(sim, 4, view_trucks=5).build()
        for t in a.x:
            np.testing.assert_array_equal(a.x[t], b.x[t])
        for (s1, d1, f1), (s2, d2, f2) in zip(a.edges, b.edges):
            np.testing.assert_array_equal(s1, s2)
            np.testing.assert_array_equal(d1, d2)
            np.testing.assert_array_equal(f1, f2)
        np.testing.assert_array_equal(a.a_feat, b.a_feat)
        if k > 40:
            break


def test_a_small_view_holds_the_nearest_trucks_and_keeps_the_fleets_stations_and_actions():
    K, seen = 3, 0
    for sim in _decisions(1):
        b = GraphBuilder(sim, 4, view_trucks=K)
        full, g = GraphBuilder(sim, 4).build(), b.build()
        alive = [j for j in range(sim.n_trucks) if sim.status[j] < DONE]
        i = sim.active
        if len(alive) <= K or i < 0:
            continue
        assert g.n("truck") == K and g.x["truck"][g.active, 11] == 1.0  # the active truck is in view
        # the others in view are the nearest by travel time (ties aside)
        dist = {j: sim.tau[_where(sim, i)][_where(sim, j)] for j in alive if j != i}
        view = b._view(np.asarray(sim.status), np.asarray(alive), i).tolist()
        assert i in view and len(view) == K and view == sorted(view)
        inside = [dist[j] for j in view if j != i]
        outside = [dist[j] for j in alive if j not in view]
        assert max(inside) <= min(outside)
        # deliveries of the trucks in view only
        assert g.n("delivery") < full.n("delivery")
        np.testing.assert_array_equal(g.x["charger"], full.x["charger"])  # stations count every truck
        np.testing.assert_array_equal(g.actions, full.actions)
        np.testing.assert_array_equal(g.a_feat, full.a_feat)
        seen += 1
    assert seen > 10
