"""Charge-to-need candidates: what they charge, that they keep the route drivable, and how the graph,
the expert and the policy carry them."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.charge_menu import command, need_charges, route_order, take
from etruck_opt.learn.graph_net import NetConfig
from etruck_opt.learn.graph_obs import ACTION_FEATURES, ROUTE_FEATURES, GraphBuilder
from etruck_opt.learn.imitation import ActionSetFollower, new_model, plan_scenario, record_episode
from etruck_opt.learn.policies import GraphPPOPolicy
from etruck_opt.network import synthetic
from etruck_opt.sim.actions import precomputed
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode

torch.set_num_threads(1)
NET = synthetic(0)


def _inst(seed: int, trucks: int = 3, stops: int = 3, mode: str = "sequential"):
    return generate_instance(NET, trucks, stops, mode, seed, network_path="synthetic:0")


def _at_a_port(seed: int, mode: str = "sequential"):
    """A deterministic simulator whose active truck holds a port and has charge-to-need candidates
    (every truck drives to the first charger offered, or on); None if the episode has no such state."""
    sim = Simulator(_inst(seed, trucks=4, stops=4, mode=mode), deterministic=True)
    sim.reset(seed)
    for _ in range(400):
        if sim.done:
            return None
        i = sim.active
        if need_charges(sim, i, 4):
            return sim
        if sim.port[i] >= 0:
            sim.step(sim.feasible[0])
            continue
        to_charger = [a for a in sim.feasible if a < sim.space.n_chargers]
        sim.step(to_charger[0] if to_charger else sim.feasible[0])
    return None


def _drive_after(sim, i: int, target: float) -> list[float]:
    """Margins b − b_min − α·e of each leg of truck i's remaining route (and to its end), in energy
    order, starting with battery `target` at its node (no charge on the way)."""
    b, here, out = target, sim.node[i], []
    legs = route_order(sim, i) + ([sim.end_node[i]] if sim.end_node[i] >= 0 else [])
    for v in legs:
        e = sim.en[here][v]
        out.append(b - sim.bmin[i] - sim.alpha * e)
        b -= e
        here = v
    return out


def _states_with_candidates(mode: str, seeds: range):
    """(sim, truck) at every decision of deterministic episodes where the active truck has charge-to-need
    candidates (trucks at a port take its first action, the others drive to the first charger offered)."""
    for seed in seeds:
        sim = Simulator(_inst(seed, trucks=4, stops=4, mode=mode), deterministic=True)
        sim.reset(seed)
        while not sim.done:
            i = sim.active
            if need_charges(sim, i, 4):
                yield sim, i
                if sim.done:
                    break
                if sim.active != i:
                    continue
            to_charger = [a for a in sim.feasible if a < sim.space.n_chargers]
            sim.step(sim.feasible[0] if sim.port[i] >= 0 or not to_charger else to_charger[0])


@pytest.mark.parametrize("mode", ["sequential", "flexible"])
def test_each_candidate_charges_the_alpha_level_of_a_route_prefix(mode):
    checked = charged = 0
    for sim, i in _states_with_candidates(mode, range(4)):
        cand = need_charges(sim, i, 4)
        table = sim.tables[i][sim.port[i]]
        b0 = sim.energy[i]
        hours = [h for h, _ in cand]
        assert len(set(np.round(hours, 3))) == len(hours)  # no two candidates alike
        # the α-levels of the prefixes: the first k legs, then the station the screening ranks first
        # toward the next leg (nothing after the last leg)
        legs = route_order(sim, i) + ([sim.end_node[i]] if sim.end_node[i] >= 0 else [])
        prefixes, here, drive = [], sim.node[i], 0.0
        for k, v in enumerate(legs):
            drive += sim.en[here][v]
            here = v
            if k + 1 == len(legs):
                prefixes.append((k, drive, None))
            else:
                c = sim.charger_node[precomputed(sim).ranking(v, legs[k + 1])[0]]
                prefixes.append((k, drive + sim.en[v][c], c))
                # the nearest station, the fallback when the first needs more than a full battery
                near = min(sim.charger_node, key=lambda c: sim.en[v][c] if c != v else np.inf)
                prefixes.append((k, drive + sim.en[v][near], near))
        for h, target in cand:
            assert b0 < target < sim.cap[i] and h > 0
            # the hours are the charging curve's time from b0 to the target
            assert table.energy_from_time(table.time_from_empty(b0) + h) == pytest.approx(target, abs=1e-6)
            k, need, c = min(prefixes, key=lambda p: abs(sim.bmin[i] + sim.alpha * p[1] - target))
            assert target - sim.bmin[i] - sim.alpha * need == pytest.approx(0.0, abs=1e-5)
            # with that energy, every leg of the prefix (and the drive to its station) passes the
            # simulator's test α·e < b − b_min
            margins = _drive_after(sim, i, target)[: k + 1]
            if c is not None:
                margins.append(target - sum(sim.en[u][v] for u, v in zip([sim.node[i]] + legs[:k], legs[: k + 1]))
                               - sim.bmin[i] - sim.alpha * sim.en[legs[k]][c])
            assert min(margins) > 0
            checked += 1
        # charging one in the simulator gives that energy, at the truck's next decision
        j = len(cand) - 1
        take(sim, sim.space.n + j, tuple(hours))
        while not sim.done and sim.active != i:
            sim.step(sim.feasible[0])
        if not sim.done:  # (a truncated episode ends with the truck still charging)
            assert sim.energy[i] == pytest.approx(cand[j][1], abs=1e-6)
            charged += 1
    assert checked >= 5 and charged >= 2


def test_no_candidates_where_charging_is_not_allowed():
    sim = Simulator(_inst(0), deterministic=True)
    sim.reset(0)
    i = sim.active
    if sim.port[i] < 0:
        assert need_charges(sim, i, 4) == []
    assert need_charges(sim, i, 0) == []


def test_graph_appends_candidates_after_the_simulators_actions():
    sim = _at_a_port(1)
    if sim is None:
        pytest.skip("no decision at a port in this scenario")
    plain = GraphBuilder(sim).build()
    g = GraphBuilder(sim, 4).build()
    k = len(g.need_h)
    assert k == len(need_charges(sim, sim.active, 4)) and k > 0
    n = sim.space.n
    assert g.actions[: len(plain.actions)].tolist() == plain.actions.tolist()
    assert g.actions[len(plain.actions):].tolist() == list(range(n, n + k))
    np.testing.assert_array_equal(g.a_feat[: len(plain.actions), :ACTION_FEATURES], plain.a_feat)
    assert g.a_feat.shape[1] == ACTION_FEATURES + ROUTE_FEATURES
    extra = g.a_feat[len(plain.actions):]
    # route features: a candidate short of the whole route leaves a deficit (< 0) and reaches only part
    # of the stops; the surplus grows with the charge
    assert (extra[:, 8] < 0).all() or np.isclose(extra[:, 8].max(), 0.0, atol=1e-6)
    assert (np.diff(extra[np.argsort(g.need_h), 8]) > 0).all()
    assert ((extra[:, 9] > 0) & (extra[:, 9] <= 1)).all()
    assert (extra[:, 3] == 1).all()  # charge nodes
    np.testing.assert_allclose(extra[:, 6] * 12.0, g.need_h, rtol=1e-6)
    assert (g.a_type[len(plain.actions):] == 2).all()
    # reordering the nodes keeps the candidates' hours
    perms = {t: np.random.default_rng(0).permutation(g.n(t)) for t in g.x}
    assert g.permuted(perms).need_h == g.need_h
    # a policy returns a candidate as a continuous charge the runner executes
    assert command(sim, n, g.need_h) == ("charge", g.need_h[0])
    assert command(sim, int(plain.actions[0]), g.need_h) == int(plain.actions[0])


def test_the_expert_with_candidates_rounds_less_and_its_demonstrations_replay():
    seed = 2
    inst = _inst(seed)
    plan = plan_scenario(inst, {"discrete": False, "time_limit": 20})
    runs = {}
    for k in (0, 4):
        expert = ActionSetFollower(plan, k)
        data, m = record_episode(Simulator(inst, deterministic=True), expert, seed)
        assert m.success
        runs[k] = (expert.stats, m, data)
    (s0, m0, _), (s4, m4, d4) = runs[0], runs[4]
    assert s4.rounding_h < s0.rounding_h  # the planned amounts are on the menu
    assert m4.total_time_h <= m0.total_time_h + 1e-9
    assert any(len(g.need_h) for g in d4.graphs)
    # replay the labels: the same menu at every recorded decision, the same episode
    sim = Simulator(inst, deterministic=True)
    sim.reset(seed)
    b = GraphBuilder(sim, 4)
    j = 0
    while not sim.done:
        g = b.build()
        if len(g.actions) > 1:
            assert g.actions.tolist() == d4.graphs[j].actions.tolist()
            a = int(g.actions[d4.slots[j]])
            j += 1
        else:
            a = int(g.actions[0])
        take(sim, a, g.need_h)
    assert j == len(d4)
    assert sim.metrics().total_time_h == pytest.approx(m4.total_time_h, abs=1e-9)


def test_a_policy_with_candidates_runs_and_is_reproducible():
    model = new_model(0, NetConfig(need_charges=4))
    inst = _inst(5, trucks=4)
    res = []
    for _ in range(2):
        pol = GraphPPOPolicy(model, greedy=False, seed=3)
        res.append(run_episode(Simulator(inst), pol, 7))
    assert res[0].total_time_h == res[1].total_time_h and res[0].reward == res[1].reward


def _route_features_by_hand(sim, g):
    """Columns 8, 9 of every action, computed leg by leg from their definition."""
    i = sim.active
    order = route_order(sim, i)
    end = sim.end_node[i]
    bmin, cap, alpha = sim.bmin[i], sim.cap[i], sim.alpha
    n_legs = max(len(order) + (end >= 0), 1)
    out = []
    energy_after = dict(zip(sim.feasible, sim.est_energy))
    energy_after.update((sim.space.n + j, e) for j, (_, e) in enumerate(need_charges(sim, i, 4)))
    for j, a in enumerate(g.actions.tolist()):
        eb = energy_after[a]
        kind = int(np.argmax(g.a_feat[j, :4]))
        if kind == 2:  # the end
            out.append(((eb - bmin) / cap, 1.0))
            continue
        if kind == 0:
            u = sim.charger_node[a]
        elif kind == 1:
            u = sim.stops[i][a - sim.space.n_chargers]
        else:
            u = sim.node[i]
        rest = [v for v in order if v != u] if kind == 1 else order
        legs = rest + ([end] if end >= 0 else [])
        drive, covered, here, in_a_row = 0.0, 0, u, True
        for k, v in enumerate(legs):
            drive += sim.en[here][v]
            here = v
            # reached with a station in reach after it (the simulator's screening rule), or the last
            station = 0.0 if k == len(legs) - 1 else precomputed(sim).min_charger_energy[v]
            in_a_row &= alpha * (drive + station) < eb - bmin
            covered += in_a_row
        out.append(((eb - bmin - alpha * drive) / cap, (covered + (kind == 1)) / n_legs))
    return np.array(out)


@pytest.mark.parametrize("mode", ["sequential", "flexible"])
def test_route_features_follow_their_definition(mode):
    import random

    checked = 0
    for seed in range(3):
        sim = Simulator(_inst(seed, trucks=3, stops=4, mode=mode))
        sim.reset(seed)
        rng = random.Random(seed)
        b = GraphBuilder(sim, 4)
        while not sim.done:
            g = b.build()
            np.testing.assert_allclose(g.a_feat[:, 8:10], _route_features_by_hand(sim, g), atol=1e-5)
            checked += 1
            take(sim, int(g.actions[rng.randrange(len(g.actions))]), g.need_h)
    assert checked > 20


def test_no_station_is_offered_twice_between_two_deliveries():
    import random

    seen_filter = 0
    for seed in range(4):
        sim = Simulator(_inst(seed, trucks=3, stops=3))
        sim.reset(seed)
        rng = random.Random(seed)
        b = GraphBuilder(sim, 4)
        plain = GraphBuilder(sim)
        while not sim.done:
            g, p = b.build(), plain.build()
            i = sim.active
            offered = {int(a) for a in g.actions if a < sim.space.n_chargers}
            left_out = {int(a) for a in p.actions if a < sim.space.n_chargers} - offered
            assert left_out <= sim.stations_since_stop[i]  # only repeated stations are left out
            if left_out:
                seen_filter += 1
                assert len(g.actions) >= 1
            assert not offered & sim.stations_since_stop[i] or len(g.actions) == len(p.actions)
            take(sim, int(g.actions[rng.randrange(len(g.actions))]), g.need_h)
    assert seen_filter > 0


def test_a_truck_lost_between_stations_hands_the_decision_to_the_replanner():
    model = new_model(3, NetConfig(need_charges=4))
    pol = GraphPPOPolicy(model, greedy=True)
    seen_at_escape = []
    escape = pol._escape

    def watched(decision):
        sim, i = decision.sim, decision.truck
        seen_at_escape.append((len(sim.stations_since_stop[i]), all(a < sim.space.n_chargers for a in sim.feasible)))
        assert decision.sim.port[i] < 0 or len(sim.stations_since_stop[i]) > 2  # a charge only when past a leg
        return escape(decision)

    pol._escape = watched
    deviations = 0
    for seed in range(6):
        m = run_episode(Simulator(_inst(seed, trucks=3, stops=3)), pol, seed)
        deviations += m.plan_deviations
    assert seen_at_escape, "an untrained network gets lost somewhere in these episodes"
    assert all(n > 2 or (n == 2 and only_stations) for n, only_stations in seen_at_escape)
    assert deviations == len(seen_at_escape)  # every hand-over is reported


def test_a_lost_flexible_truck_is_re_planned_by_the_label_dp_not_the_milp():
    model = new_model(1, NetConfig(need_charges=4))
    pol = GraphPPOPolicy(model, greedy=True)
    escapes, by_dp = 0, 0
    escape = pol._escape

    def watched(decision):
        nonlocal escapes, by_dp
        escapes += 1
        a = escape(decision)
        by_dp += pol._replan is None
        return a

    pol._escape = watched
    deviations = 0
    for seed in range(3):
        m = run_episode(Simulator(_inst(seed, trucks=2, stops=10, mode="flexible")), pol, seed)
        deviations += m.plan_deviations
    assert escapes > 0, "an untrained network gets lost somewhere in these episodes"
    assert by_dp == escapes  # the DP found a plan each time: the MILP re-planner was never built
    assert deviations == escapes
