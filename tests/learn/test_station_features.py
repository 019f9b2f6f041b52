"""Station features (`NetConfig.station_features`): a station action's detour and the wait for a port
expected on arrival, appended after the other action features (the checkpoint and numpy actor:
test_net_options.py)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from etruck_opt.generate import generate_instance
from etruck_opt.learn.graph_obs import STATION_FEATURES, TIME_SCALE_H, GraphBuilder, action_width
from etruck_opt.network import synthetic
from etruck_opt.sim.engine import CHARGING, Simulator

NET = synthetic(0)


def _one_port_instance(seed: int, trucks: int = 10):
    """Trucks that start low (long charges) and stations of one port: queues."""
    inst = generate_instance(NET, trucks, 4, "sequential", seed, network_path="synthetic:0")
    return dataclasses.replace(inst, chargers=tuple(dataclasses.replace(c, ports=1) for c in inst.chargers),
                               trucks=tuple(dataclasses.replace(t, initial_energy_kwh=0.35 * t.battery_kwh)
                                            for t in inst.trucks))


def _decisions(seed: int):
    """Every decision of a deterministic episode in which each truck drives to the station nearest
    in time when it is offered one and charges as long as it may (so that one-port stations fill up),
    else takes the first action."""
    sim = Simulator(_one_port_instance(seed), deterministic=True)
    sim.reset(seed)
    C = sim.space.n_chargers
    while not sim.done:
        yield sim
        i = sim.active
        if sim.port[i] >= 0:
            sim.step(max(sim.feasible))
            continue
        to = [a for a in sim.feasible if a < C]
        sim.step(min(to, key=lambda a: sim.tau[sim.node[i]][sim.charger_node[a]]) if to else sim.feasible[-1])


@pytest.mark.parametrize("need", [0, 4])
def test_the_detour_and_the_expected_wait_of_every_station_action(need):
    busy_seen = free_seen = 0
    for seed in range(2):
        for sim in _decisions(seed):
            i = sim.active
            g = GraphBuilder(sim, need, station_features=True).build()
            plain = GraphBuilder(sim, need).build()
            assert g.a_feat.shape[1] == action_width(need, True) == plain.a_feat.shape[1] + STATION_FEATURES
            np.testing.assert_array_equal(g.a_feat[:, :-STATION_FEATURES], plain.a_feat)
            here = sim.node[i]
            goal = sim.remaining[i][0] if sim.remaining[i] else sim.end_node[i]
            for j, a in enumerate(g.actions.tolist()):
                detour, wait = g.a_feat[j, -2:] * TIME_SCALE_H
                if a >= sim.space.n_chargers:  # deliveries, the end, charges: neither
                    assert detour == 0.0 and wait == 0.0
                    continue
                s = sim.charger_node[a]
                if goal >= 0:
                    assert detour == pytest.approx(sim.tau[here][s] + sim.tau[s][goal] - sim.tau[here][goal],
                                                   rel=1e-5, abs=1e-5)
                arrive = sim.est_time[sim.feasible.index(a)]
                charging = [sim.act_end[t] for t in range(sim.n_trucks)
                            if sim.status[t] == CHARGING and sim.port[t] == a]
                if sim.in_use[a] < sim.ports[a] and not sim.queue[a]:
                    assert wait == 0.0  # a port is free: no wait expected
                    free_seen += 1
                elif not sim.queue[a]:  # one port, held: wait until that charge ends
                    assert wait == pytest.approx(max(0.0, min(charging) - arrive), abs=1e-4)
                    busy_seen += wait > 0
                else:  # a queue: at least as long as behind the charge that ends first
                    assert wait >= max(0.0, min(charging) - arrive) - 1e-4
    assert busy_seen > 0 and free_seen > 0  # both cases were met
