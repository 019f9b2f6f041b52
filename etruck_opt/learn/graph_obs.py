"""Graph observation for GraphPPO (paper §4.1): the heterogeneous state graph and the action graph.

State graph, built from the simulator's arrays at a decision:
  truck nodes     the trucks still on the road (terminated ones no longer affect anything)
  delivery nodes  every pending delivery of those trucks, plus the end node (depot) of a truck
                  that must return there (flagged `is_end`)
  charger nodes   every station
Directed relations, each edge with the asymmetric features [τ_uv, e_uv, τ_vu, e_vu] (scaled):
  td / dt     truck ↔ its own pending deliveries
  dd / dd_r   delivery → next delivery of the same truck (sequential), or its nearest own
              deliveries (flexible), and the reverse
  tc / ct     truck ↔ the K_TRUCK_CHARGERS stations nearest (in energy) to where it is or goes
  cd          delivery ← its K_DELIVERY_CHARGERS nearest stations
  cc          station ← its K_CHARGER_CHARGERS nearest stations
Restricting charger edges to the nearest stations keeps the edge count linear in the fleet size
(the fully connected graph of the paper grows quadratically). With `view_trucks` = K > 0 the graph
holds only the active truck and the K − 1 trucks nearest to it (and their deliveries); the station
features still count every truck, so a fleet larger than K is seen as a K-truck one in congestion.

Action graph: one node per feasible action with [type one-hot, est. energy after, est. duration,
charge hours, reserve toward the next goal], plus a pointer to the state-graph node it targets
(the station driven to or charged at, the delivery or depot driven to). With `need_charges` = k > 0
the charge-to-need candidates of `charge_menu` follow the simulator's actions as more charge nodes
(ids space.n + j, hours in `need_h`), a station the truck reached since its last delivery is not
offered again (while another action is: a second visit between two stops is never shorter, and
an untrained state can cycle between two stations), and every action gets ROUTE_FEATURES more: the energy it
leaves above the α-level of the whole rest of the route from its target, and the share of the
remaining stops that energy reaches without a charge, each with a station in reach after it (what
tells a charge that suffices from one that does not); k = 0 is the paper's menu. With
`station_features`, every action gets STATION_FEATURES more, non-zero for a drive to a station: its
detour (hours beyond driving straight to the next goal) and the wait for a port it can expect on
arrival (from the charges under way and the queue there), what tells a station on the way and free
from one off the way or taken. With `tour_features`, every action gets TOUR_FEATURES more, non-zero
for a flexible truck's drive to a delivery: how many hours longer the rest of its tour gets when that
delivery comes next and the others follow its reference tour (`charge_menu.reference_tour`),
against the best delivery offered.

`collate(graphs)` stacks many graphs into one `GraphBatch` of torch tensors (one forward per PPO
step for all environments); node indices are offset per graph, actions padded per graph.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..sim.engine import CHARGING, DONE, FAILED, PENDING, ROUTING, UNLOADING, WAITING, Simulator
from .charge_menu import need_charges, reference_tour, route_order

NODE_TYPES = ("truck", "delivery", "charger")
# (name, sender type, receiver type)
RELATIONS = (
    ("td", "truck", "delivery"), ("dt", "delivery", "truck"),
    ("dd", "delivery", "delivery"), ("dd_r", "delivery", "delivery"),
    ("tc", "truck", "charger"), ("ct", "charger", "truck"),
    ("cd", "charger", "delivery"),
    ("cc", "charger", "charger"),
)
# Slots: relation r is the IN_SLOT[r]-th relation into its receiver type and the OUT_SLOT[r]-th out of
# its sender type; the network keeps one message row per (receiver node, incoming relation).
N_IN = {t: sum(1 for _, _, d in RELATIONS if d == t) for t in NODE_TYPES}
N_OUT = {t: sum(1 for _, s, _ in RELATIONS if s == t) for t in NODE_TYPES}
IN_SLOT = [sum(1 for _, _, d in RELATIONS[:r] if d == RELATIONS[r][2]) for r in range(len(RELATIONS))]
OUT_SLOT = [sum(1 for _, s, _ in RELATIONS[:r] if s == RELATIONS[r][1]) for r in range(len(RELATIONS))]
K_TRUCK_CHARGERS = 4
K_DELIVERY_CHARGERS = 2
K_CHARGER_CHARGERS = 3
K_FLEX_DELIVERIES = 6

TRUCK_FEATURES = 17
DELIVERY_FEATURES = 7
CHARGER_FEATURES = 9
EDGE_FEATURES = 4
ACTION_FEATURES = 8
ROUTE_FEATURES = 2  # appended to the action features on a menu with charge-to-need candidates
STATION_FEATURES = 2  # appended after them with `station_features`: a station's detour and expected wait
TOUR_FEATURES = 1  # appended last with `tour_features`: a delivery's tour regret (flexible order)
GLOBAL_FEATURES = 6

TIME_SCALE_H = 10.0  # travel times are divided by this
FAR = 1e6  # stands for "no edge" in the matrices before scaling
CLIP = 5.0

GRAPH_LAYOUT = {
    "version": "etruck-graph/1",
    "truck": TRUCK_FEATURES, "delivery": DELIVERY_FEATURES, "charger": CHARGER_FEATURES,
    "edge": EDGE_FEATURES, "action": ACTION_FEATURES, "global": GLOBAL_FEATURES,
    "relations": [r[0] for r in RELATIONS],
    "k": [K_TRUCK_CHARGERS, K_DELIVERY_CHARGERS, K_CHARGER_CHARGERS, K_FLEX_DELIVERIES],
}

# Status one-hot columns (terminated trucks are not nodes).
_STATUS_LUT = np.zeros(8, dtype=np.int64)
for _s, _c in ((PENDING, 0), (ROUTING, 1), (WAITING, 2), (CHARGING, 3), (UNLOADING, 4)):
    _STATUS_LUT[_s] = _c


class StateGraph:
    """One decision's state graph + action graph, as small numpy arrays."""

    __slots__ = ("x", "edges", "active", "glob", "actions", "a_feat", "a_type", "a_idx", "need_h")

    def __init__(self, x: dict, edges: list, active: int, glob: np.ndarray, actions: np.ndarray,
                 a_feat: np.ndarray, a_type: np.ndarray, a_idx: np.ndarray, need_h: tuple[float, ...] = ()):
        self.x = x            # {node type: float32 [n, F]}
        self.edges = edges    # per relation (src int64 [E], dst int64 [E], feat float32 [E, 4])
        self.active = active  # index of the active truck among the truck nodes
        self.glob = glob      # float32 [GLOBAL_FEATURES]
        self.actions = actions  # int64 [A]: the feasible action ids (the simulator's order)
        self.a_feat = a_feat  # float32 [A, ACTION_FEATURES]
        self.a_type = a_type  # int64 [A]: 0 no target node, 1 delivery node, 2 charger node
        self.a_idx = a_idx    # int64 [A]: index among the nodes of that type
        self.need_h = need_h  # hours of the charge-to-need candidates (action ids space.n + j)

    def n(self, kind: str) -> int:
        """Number of nodes of type `kind`."""
        return len(self.x[kind])

    def permuted(self, perms: dict[str, np.ndarray]) -> "StateGraph":
        """The same graph with nodes of each type reordered: new node k is old node perm[k]."""
        inv = {t: np.argsort(p) for t, p in perms.items()}
        x = {t: self.x[t][perms[t]] for t in NODE_TYPES}
        edges = []
        for (_, s, d), (src, dst, f) in zip(RELATIONS, self.edges):
            edges.append((inv[s][src], inv[d][dst], f))
        a_idx = self.a_idx.copy()
        for code, t in ((1, "delivery"), (2, "charger")):
            m = self.a_type == code
            a_idx[m] = inv[t][self.a_idx[m]]
        return StateGraph(x, edges, int(inv["truck"][self.active]), self.glob, self.actions, self.a_feat,
                          self.a_type, a_idx, self.need_h)


class _Static:
    """What does not change within a network and charger set: scaled matrices, nearest stations."""

    def __init__(self, sim: Simulator):
        net = sim.instance.network
        self.tau = np.nan_to_num(np.asarray(net.time_h, dtype=np.float64), nan=FAR)
        self.en = np.nan_to_num(np.asarray(net.energy_kwh, dtype=np.float64), nan=FAR)
        cn = np.asarray(sim.charger_node, dtype=np.int64)
        self.cn = cn
        C = len(cn)
        e_to_c = self.en[:, cn] if C else np.zeros((net.n, 0))
        k1 = min(K_TRUCK_CHARGERS, C)
        k2 = min(K_DELIVERY_CHARGERS, C)
        order = np.argsort(e_to_c, axis=1, kind="stable")
        self.knn_truck = order[:, :k1]
        self.knn_deliv = order[:, :k2]
        k3 = min(K_CHARGER_CHARGERS, max(C - 1, 0))
        if k3:
            ecc = e_to_c[cn].copy()
            ecc[np.arange(C), np.arange(C)] = np.inf
            self.knn_cc = np.argsort(ecc, axis=1, kind="stable")[:, :k3]  # [C, k3]
        else:
            self.knn_cc = np.zeros((C, 0), dtype=np.int64)
        ecc_big = e_to_c.copy()
        ecc_big[cn, np.arange(C)] = np.inf
        self.min_charger_e = ecc_big.min(axis=1) if C else np.full(net.n, np.inf)


_STATIC_CACHE: dict[tuple, _Static] = {}


def action_width(need_charges: int = 0, station_features: bool = False, tour_features: bool = False) -> int:
    """The number of features of an action node."""
    return (ACTION_FEATURES + (ROUTE_FEATURES if need_charges > 0 else 0)
            + (STATION_FEATURES if station_features else 0) + (TOUR_FEATURES if tour_features else 0))


def _static(sim: Simulator) -> _Static:
    key = (id(sim.instance.network), tuple(sim.charger_node))
    st = _STATIC_CACHE.get(key)
    if st is None:
        if len(_STATIC_CACHE) > 16:
            _STATIC_CACHE.clear()
        st = _STATIC_CACHE[key] = _Static(sim)
        st.network = sim.instance.network  # keep it alive so that its id stays unique
    return st


class GraphBuilder:
    """Builds the StateGraph of the current decision of one simulator (numpy, no pairwise loops)."""

    def __init__(self, sim: Simulator, need_charges: int = 0, station_features: bool = False,
                 tour_features: bool = False, view_trucks: int = 0):
        self.sim = sim
        self.view_trucks = int(view_trucks)
        self.need_charges = need_charges
        self.station_features = station_features
        self.tour_features = tour_features
        self.width = action_width(need_charges, station_features, tour_features)
        self.st = _static(sim)
        inst = sim.instance
        self.cap = np.asarray(sim.cap, dtype=np.float64)
        self.bmin = np.asarray(sim.bmin, dtype=np.float64)
        self.e_scale = float(max(self.cap.max(initial=1.0), 1.0))
        self.max_stops = max(sim.space.max_deliveries, 1)
        self.inv_T = 1.0 / sim.max_time
        self.end = np.asarray(sim.end_node, dtype=np.int64)
        self.flexible = np.asarray(sim.flexible, dtype=bool)
        ports = np.asarray(sim.ports, dtype=np.float64)
        self.ports = ports
        self.inv_ports = 1.0 / np.maximum(ports, 1.0)
        C = len(ports)
        cf = np.zeros((C, CHARGER_FEATURES), dtype=np.float32)
        cf[:, 0] = ports / 10.0
        cf[:, 4] = [c.curve.peak_kw / 100.0 for c in inst.chargers]
        cf[:, 5] = [c.curve.floor_kw / 100.0 for c in inst.chargers]
        cf[:, 6] = [c.curve.efficiency for c in inst.chargers]
        self.charger_base = cf
        self.charger_at = np.asarray(sim.charger_at, dtype=np.int64)
        self.unload = np.asarray(sim.unload, dtype=np.float64)
        k = self.st.knn_cc.shape[1]
        self.cc_src = self.st.knn_cc.reshape(-1)
        self.cc_dst = np.repeat(np.arange(C), k)
        self.cc_feat = self._pair(self.st.cn[self.cc_src], self.st.cn[self.cc_dst])
        sp = sim.space
        self.C, self.D, self.c0 = sp.n_chargers, sp.max_deliveries, sp.charge0
        self.hours = np.asarray(sp.durations, dtype=np.float64)
        # energy to the nearest other station from each node (the screening's "a station in reach")
        ec = self.st.en[:, self.st.cn].copy() if C else np.full((len(self.st.en), 1), np.inf)
        if C:
            ec[self.st.cn, np.arange(C)] = np.inf
        self.min_charger_energy = ec.min(axis=1)

    @classmethod
    def for_net(cls, sim: Simulator, net) -> "GraphBuilder":
        """The builder of the observation a network of config `net` (a `NetConfig`) reads."""
        return cls(sim, net.need_charges, net.station_features, net.tour_features, net.view_trucks)

    def _pair(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Edge features [τ_uv, e_uv, τ_vu, e_vu] (scaled, clipped) for node-index arrays u → v."""
        st = self.st
        f = np.empty((len(u), 4), dtype=np.float32)
        f[:, 0] = st.tau[u, v] * (1.0 / TIME_SCALE_H)
        f[:, 1] = st.en[u, v] * (1.0 / self.e_scale)
        f[:, 2] = st.tau[v, u] * (1.0 / TIME_SCALE_H)
        f[:, 3] = st.en[v, u] * (1.0 / self.e_scale)
        return f

    def build(self) -> StateGraph:
        """The StateGraph of the simulator's current decision."""
        sim, st = self.sim, self.st
        i_act = sim.active
        status = np.asarray(sim.status, dtype=np.int64)
        alive = np.flatnonzero(status < DONE)
        heading = self._heading(status, alive)
        if 0 < self.view_trucks < len(alive) and i_act >= 0:
            alive = self._view(status, alive, i_act)
        nt = len(alive)
        if i_act >= 0:
            active = int(np.searchsorted(alive, i_act))
        else:
            active = 0
        t = sim.t
        s_al = status[alive]
        node = np.asarray(sim.node, dtype=np.int64)[alive]
        target = np.asarray(sim.target, dtype=np.int64)[alive]
        routing = s_al == ROUTING
        pos = np.where(routing, target, node)
        energy = np.asarray(sim.energy, dtype=np.float64)[alive]
        cap, bmin = self.cap[alive], self.bmin[alive]
        act_end = np.asarray(sim.act_end, dtype=np.float64)[alive]
        end = self.end[alive]
        flex = self.flexible[alive]

        # ---- deliveries (pending, in order) and depots
        rem_lists = [sim.remaining[i] for i in alive]
        nrem = np.fromiter(map(len, rem_lists), dtype=np.int64, count=nt)
        d_nodes_list: list[int] = []
        for r in rem_lists:
            d_nodes_list.extend(r)
        nd_real = len(d_nodes_list)
        d_truck = np.repeat(np.arange(nt), nrem)
        d_start = np.concatenate(([0], np.cumsum(nrem)[:-1])) if nt else np.zeros(0, dtype=np.int64)
        d_posn = np.arange(nd_real) - np.repeat(d_start, nrem)
        has_end = end >= 0
        e_trucks = np.flatnonzero(has_end)
        d_nodes = np.asarray(d_nodes_list + end[e_trucks].tolist(), dtype=np.int64)
        d_truck = np.concatenate((d_truck, e_trucks))
        nd = len(d_nodes)
        xd = np.zeros((nd, DELIVERY_FEATURES), dtype=np.float32)
        inv_k = 1.0 / self.max_stops
        if nd_real:
            xd[:nd_real, 0] = d_posn * inv_k
            nr_d = nrem[d_truck[:nd_real]]
            xd[:nd_real, 1] = nr_d * inv_k
            fl = flex[d_truck[:nd_real]]
            xd[:nd_real, 2] = np.where(fl, 1.0, d_posn == 0)
            xd[:nd_real, 4] = self.unload[d_nodes[:nd_real]]
            xd[:nd_real, 5] = np.where(fl, nr_d == 1, d_posn == nr_d - 1)
        if nd > nd_real:
            xd[nd_real:, 6] = 1.0
            xd[nd_real:, 2] = nrem[e_trucks] == 0
            xd[nd_real:, 1] = nrem[e_trucks] * inv_k
        xd[:, 3] = d_truck == active

        # ---- trucks
        xt = np.zeros((nt, TRUCK_FEATURES), dtype=np.float32)
        inv_cap = 1.0 / cap
        xt[:, 0] = energy * inv_cap
        xt[:, 1] = (energy - bmin) * inv_cap
        xt[np.arange(nt), 2 + _STATUS_LUT[s_al]] = 1.0
        xt[:, 7] = nrem * inv_k
        xt[:, 8] = t * self.inv_T
        busy = routing | (s_al == CHARGING) | (s_al == UNLOADING)
        xt[:, 9] = np.where(busy, (act_end - t) * (1.0 / TIME_SCALE_H), 0.0)
        if (s_al == WAITING).any():
            ws = np.asarray(sim.wait_since, dtype=np.float64)[alive]
            xt[:, 10] = np.where(s_al == WAITING, (t - ws) * (1.0 / TIME_SCALE_H), 0.0)
        xt[active, 11] = 1.0 if i_act >= 0 else 0.0
        port = np.asarray(sim.port, dtype=np.int64)[alive]
        xt[:, 12] = port >= 0
        xt[:, 13] = np.asarray(sim.just_charged, dtype=bool)[alive]
        xt[:, 14] = has_end
        if has_end.any():
            endc = np.where(has_end, end, pos)
            xt[:, 15] = np.where(has_end, st.tau[pos, endc] * (1.0 / TIME_SCALE_H), 0.0)
            xt[:, 16] = np.where(has_end, st.en[pos, endc] * (1.0 / self.e_scale), 0.0)

        # ---- chargers
        xc = self.charger_base.copy()
        in_use = np.asarray(sim.in_use, dtype=np.float64)
        qlen = np.fromiter(map(len, sim.queue), dtype=np.float64, count=len(in_use))
        xc[:, 1] = in_use * self.inv_ports
        xc[:, 2] = qlen * self.inv_ports
        if heading is not None:
            xc[:, 3] = heading * self.inv_ports
        if i_act >= 0:
            k_here = self.charger_at[sim.node[i_act]]
            if k_here >= 0:
                xc[k_here, 7] = 1.0
        xc[:, 8] = (self.ports - in_use) * self.inv_ports

        # ---- edges (features of all node pairs gathered at once)
        cn = st.cn
        dd_src, dd_dst = self._dd_edges(nrem, d_start, flex, d_nodes, nd_real, e_trucks)
        kt = st.knn_truck.shape[1]
        tc_src = np.repeat(np.arange(nt), kt)
        tc_dst = st.knn_truck[pos].reshape(-1)
        kd = st.knn_deliv.shape[1]
        dc_src = np.repeat(np.arange(nd), kd)
        dc_dst = st.knn_deliv[d_nodes].reshape(-1)
        u = np.concatenate((pos[d_truck], d_nodes[dd_src], pos[tc_src], d_nodes[dc_src]))
        v = np.concatenate((d_nodes, d_nodes[dd_dst], cn[tc_dst], cn[dc_dst]))
        f = self._pair(u, v)
        a, b, c = nd, nd + len(dd_src), nd + len(dd_src) + len(tc_src)
        f_td, f_dd, f_tc, f_dc = f[:a], f[a:b], f[b:c], f[c:]
        sw = [2, 3, 0, 1]
        d_idx = np.arange(nd)
        edges = [
            (d_truck, d_idx, f_td), (d_idx, d_truck, f_td[:, sw]),
            (dd_src, dd_dst, f_dd), (dd_dst, dd_src, f_dd[:, sw]),
            (tc_src, tc_dst, f_tc), (tc_dst, tc_src, f_tc[:, sw]),
            (dc_dst, dc_src, f_dc[:, sw]),
            (self.cc_src, self.cc_dst, self.cc_feat),
        ]

        # ---- global
        n_all = len(status)
        glob = np.array([
            t * self.inv_T, float((status == DONE).sum()) / n_all, float((status == FAILED).sum()) / n_all,
            sim.steps / max(sim.max_steps, 1), math.log1p(nt) / 5.0, math.log1p(nd_real) / 5.0,
        ], dtype=np.float32)

        # ---- actions
        a_feat, a_type, a_idx, acts, need_h = self._actions(i_act, active, d_start, nrem, e_trucks, nd_real, pos)
        return StateGraph({"truck": xt, "delivery": xd, "charger": xc}, edges, active, glob, acts,
                          a_feat, a_type, a_idx, need_h)

    def _heading(self, status: np.ndarray, alive: np.ndarray) -> np.ndarray | None:
        """Per station, how many trucks (all of them, in view or not) are driving to it now."""
        routing = alive[status[alive] == ROUTING]
        if not len(routing):
            return None
        k_in = self.charger_at[np.asarray(self.sim.target, dtype=np.int64)[routing]]
        k_in = k_in[k_in >= 0]
        return np.bincount(k_in, minlength=len(self.ports)) if len(k_in) else None

    def _view(self, status: np.ndarray, alive: np.ndarray, i_act: int) -> np.ndarray:
        """The active truck and the view_trucks − 1 others nearest to it (travel time from where it
        is to where each is, or is driving to), in index order: a fleet larger than the view is seen
        as the network saw its training fleet, at a cost that no longer grows with the fleet."""
        sim = self.sim
        node = np.asarray(sim.node, dtype=np.int64)[alive]
        target = np.asarray(sim.target, dtype=np.int64)[alive]
        pos = np.where(status[alive] == ROUTING, target, node)
        d = self.st.tau[pos[int(np.searchsorted(alive, i_act))], pos]
        d[alive == i_act] = -1.0  # the active truck first
        keep = np.argsort(d, kind="stable")[: self.view_trucks]
        return alive[np.sort(keep)]

    def _dd_edges(self, nrem, d_start, flex, d_nodes, nd_real, e_trucks) -> tuple[np.ndarray, np.ndarray]:
        src: list[np.ndarray] = []
        dst: list[np.ndarray] = []
        seq = ~flex
        # sequential: consecutive pending deliveries of one truck (earlier → next)
        m = seq & (nrem > 1)
        if m.any():
            starts, counts = d_start[m], nrem[m] - 1
            base = np.repeat(starts, counts)
            off = np.arange(counts.sum()) - np.repeat(np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
            src.append(base + off)
            dst.append(base + off + 1)
        # flexible: each delivery receives from its nearest own deliveries (and its depot)
        end_pos = {int(tr): nd_real + k for k, tr in enumerate(e_trucks)}
        tau = self.st.tau
        for tr in np.flatnonzero(flex):
            s, n = int(d_start[tr]), int(nrem[tr])
            ids = list(range(s, s + n))
            if int(tr) in end_pos:
                ids.append(end_pos[int(tr)])
            if len(ids) < 2:
                continue
            ids_a = np.asarray(ids)
            nodes = d_nodes[ids_a]
            m2 = tau[np.ix_(nodes, nodes)].copy()  # m2[u, v] travel u → v
            np.fill_diagonal(m2, np.inf)
            k = min(K_FLEX_DELIVERIES, len(ids) - 1)
            nb = np.argsort(m2.T, axis=1, kind="stable")[:, :k]  # for receiver v: senders nearest to v
            src.append(ids_a[nb.reshape(-1)])
            dst.append(np.repeat(ids_a, k))
        if seq.any() and len(e_trucks):
            # a sequential truck with a fixed end: its last delivery → its end
            for k, tr in enumerate(e_trucks):
                if not flex[tr] and nrem[tr] > 0:
                    src.append(np.array([d_start[tr] + nrem[tr] - 1]))
                    dst.append(np.array([nd_real + k]))
        if not src:
            z = np.zeros(0, dtype=np.int64)
            return z, z
        return np.concatenate(src).astype(np.int64), np.concatenate(dst).astype(np.int64)

    def _actions(self, i_act, active, d_start, nrem, e_trucks, nd_real, pos):
        sim = self.sim
        acts = np.asarray(sim.feasible, dtype=np.int64)
        eb = np.asarray(sim.est_energy, dtype=np.float64)
        et = np.asarray(sim.est_time, dtype=np.float64)
        need_h: tuple[float, ...] = ()
        if self.need_charges > 0 and i_act >= 0 and len(acts) > 1:
            # no station twice between two deliveries (never shorter), while another action remains
            seen = sim.stations_since_stop[i_act]
            keep = np.array([not (a < self.C and a in seen) for a in acts.tolist()])
            if seen and keep.any() and not keep.all():
                acts, eb, et = acts[keep], eb[keep], et[keep]
        if self.need_charges > 0 and i_act >= 0 and len(acts) and acts[-1] >= self.c0:
            cand = need_charges(sim, i_act, self.need_charges)
            if cand:
                need_h = tuple(h for h, _ in cand)
                n = sim.space.n
                acts = np.concatenate((acts, np.arange(n, n + len(cand), dtype=np.int64)))
                eb = np.concatenate((eb, [e for _, e in cand]))
                et = np.concatenate((et, [sim.t + h for h in need_h]))
        A = len(acts)
        a_feat = np.zeros((A, self.width), dtype=np.float32)
        a_type = np.zeros(A, dtype=np.int64)
        a_idx = np.zeros(A, dtype=np.int64)
        if A == 0 or i_act < 0:
            return a_feat, a_type, a_idx, acts, need_h
        C, D, c0 = self.C, self.D, self.c0
        cap = self.cap[i_act]
        bmin = self.bmin[i_act]
        st = self.st
        alpha = sim.alpha
        is_c = acts < C
        is_d = (acts >= C) & (acts < C + D)
        is_e = acts == C + D
        is_h = acts >= c0
        kind = np.where(is_c, 0, np.where(is_d, 1, np.where(is_e, 2, 3)))
        a_feat[np.arange(A), kind] = 1.0
        a_feat[:, 4] = eb / cap
        a_feat[:, 5] = (et - sim.t) * (1.0 / TIME_SCALE_H)
        hrs = np.zeros(A)
        listed = is_h & (acts < c0 + len(self.hours))
        hrs[listed] = self.hours[acts[listed] - c0]
        hrs[is_h & ~listed] = need_h
        a_feat[:, 6] = hrs / 12.0
        # target node in the network, and the goal after it (for the reserve feature)
        rem = sim.remaining[i_act]
        stops = sim.stops[i_act]
        n_here = sim.node[i_act]
        end = sim.end_node[i_act]
        tgt = np.full(A, n_here, dtype=np.int64)
        tgt[is_c] = st.cn[acts[is_c]]
        a_type[is_c] = 2
        a_idx[is_c] = acts[is_c]
        s0 = int(d_start[active])
        nxt_goal = np.full(A, -1, dtype=np.int64)
        goal_now = (rem[0] if not sim.flexible[i_act] else min(rem, key=sim.tau[n_here].__getitem__)) if rem else end
        nxt_goal[:] = goal_now
        for j in np.flatnonzero(is_d):
            v = stops[int(acts[j]) - C]
            tgt[j] = v
            p = rem.index(v)
            a_type[j] = 1
            a_idx[j] = s0 + p
            if not sim.flexible[i_act]:
                nxt_goal[j] = rem[p + 1] if p + 1 < len(rem) else end
            else:
                others = [u for u in rem if u != v]
                nxt_goal[j] = min(others, key=sim.tau[v].__getitem__) if others else end
        if is_e.any():
            k = int(np.searchsorted(e_trucks, active))
            a_type[is_e] = 1
            a_idx[is_e] = nd_real + k
            tgt[is_e] = end
            nxt_goal[is_e] = -1
        if is_h.any():
            k_here = self.charger_at[n_here]
            a_type[is_h] = 2
            a_idx[is_h] = k_here
        has_goal = nxt_goal >= 0
        need = np.zeros(A)
        need[has_goal] = alpha * st.en[tgt[has_goal], nxt_goal[has_goal]]
        # after the last goal: no further need; otherwise the goal must leave a charger reachable
        a_feat[:, 7] = (eb - bmin - need) / cap
        if self.need_charges > 0:
            self._route_features(a_feat, i_act, acts, tgt, eb, is_d, is_e)
        if self.station_features and is_c.any():
            # a station's detour (hours beyond driving straight to the next goal) and its expected wait
            col = ACTION_FEATURES + (ROUTE_FEATURES if self.need_charges > 0 else 0)
            g = np.where(has_goal, nxt_goal, tgt)[is_c]
            s_c = tgt[is_c]
            a_feat[is_c, col] = (st.tau[n_here, s_c] + st.tau[s_c, g] - st.tau[n_here, g]) * (1.0 / TIME_SCALE_H)
            a_feat[is_c, col + 1] = np.maximum(0.0, self._port_free_at()[acts[is_c]] - et[is_c]) * (1.0 / TIME_SCALE_H)
        if self.tour_features and sim.flexible[i_act] and is_d.any():
            a_feat[is_d, self.width - TOUR_FEATURES] = self.tour_regret(i_act, tgt[is_d]) * (1.0 / TIME_SCALE_H)
        return a_feat, a_type, a_idx, acts, need_h

    def tour_regret(self, i: int, targets: np.ndarray) -> np.ndarray:
        """Hours by which truck i's remaining tour (from where it is, through all remaining
        deliveries in reference order, to its end) grows when delivery `targets[j]` comes next,
        against the best of `targets`."""
        sim, tau = self.sim, self.st.tau
        left = set(sim.remaining[i])
        seq = [v for v in reference_tour(sim, i) if v in left]
        pos = {v: k for k, v in enumerate(seq)}
        if sim.end_node[i] >= 0:
            seq.append(sim.end_node[i])
        n = len(seq)
        sq = np.asarray(seq, dtype=np.int64)
        legs = np.concatenate(([0.0], tau[sq[:-1], sq[1:]], [0.0]))  # legs[k]: into seq[k]; legs[n]: none
        k = np.fromiter(map(pos.__getitem__, targets.tolist()), dtype=np.int64, count=len(targets))
        v = sq[k]
        # the rest without v: the tour's legs, less the two at v, plus the one that bridges it
        bridge = np.where((k > 0) & (k + 1 < n), tau[sq[np.maximum(k - 1, 0)], sq[np.minimum(k + 1, n - 1)]], 0.0)
        rest = legs.sum() - legs[k] - legs[k + 1] + bridge
        first = np.where(k > 0, sq[0], sq[min(1, n - 1)])
        cost = tau[sim.node[i], v] + np.where((k > 0) | (n > 1), tau[v, first] + rest, 0.0)
        return cost - cost.min()

    def _port_free_at(self) -> np.ndarray:
        """Per station, when a truck arriving now would get a port: now while one is free after the
        queue, else the charging end that frees one for it (the queued trucks' own charges are not
        known yet, so this is a lower bound on the wait)."""
        sim = self.sim
        free = np.full(self.C, sim.t)
        full = [k for k in range(self.C) if sim.in_use[k] + len(sim.queue[k]) >= sim.ports[k]]
        if full:
            status, port = np.asarray(sim.status), np.asarray(sim.port)
            ends_all = np.asarray(sim.act_end, dtype=np.float64)
            for k in full:
                ends = np.sort(ends_all[(status == CHARGING) & (port == k)])
                if len(ends):
                    free[k] = ends[min(sim.in_use[k] + len(sim.queue[k]) - sim.ports[k], len(ends) - 1)]
        return free

    def _route_features(self, a_feat, i, acts, tgt, eb, is_d, is_e) -> None:
        """Columns 8, 9: (b − b_min − α·E_rest) / cap, and the share of the remaining stops that b
        reaches in a row under the α margin, each with a station still in reach after it (the last
        stop: none needed), where b is the action's energy after and E_rest the energy of the rest of
        the route from its target (the expected order of `charge_menu.route_order`)."""
        sim = self.sim
        en, alpha, bmin, cap = self.st.en, sim.alpha, self.bmin[i], self.cap[i]
        order = route_order(sim, i)
        end = sim.end_node[i]
        legs = np.asarray(order + ([end] if end >= 0 else []), dtype=np.int64)
        inv = 1.0 / max(len(legs), 1)
        steps = en[legs[:-1], legs[1:]]  # the route's own legs, in order
        mce = self.min_charger_energy
        a_feat[is_e, 8], a_feat[is_e, 9] = (eb[is_e] - bmin) / cap, 1.0
        rows = np.flatnonzero(~is_e & ~is_d)  # stations and charges: the whole rest of the route from the target
        if len(rows) and len(legs):
            drive = en[tgt[rows], legs[0]][:, None] + np.concatenate(([0.0], np.cumsum(steps)))[None, :]
            room = (eb[rows] - bmin)[:, None]
            a_feat[rows, 8] = (room[:, 0] - alpha * drive[:, -1]) / cap
            tail = mce[legs].copy()
            tail[-1] = 0.0
            short = alpha * (drive + tail[None, :]) >= room
            a_feat[rows, 9] = np.where(short.any(axis=1), short.argmax(axis=1), len(legs)) * inv
        elif len(rows):
            a_feat[rows, 8], a_feat[rows, 9] = (eb[rows] - bmin) / cap, 0.0
        for j in np.flatnonzero(is_d):
            u = int(tgt[j])
            if len(legs) and legs[0] == u:
                rest, inner = legs[1:], steps[1:]
            else:  # a flexible truck's delivery out of the expected order: the order without it
                rest = legs[legs != u]
                inner = en[rest[:-1], rest[1:]]
            if len(rest) == 0:
                a_feat[j, 8], a_feat[j, 9] = (eb[j] - bmin) / cap, float(is_d[j])
                continue
            drive = np.cumsum(np.concatenate(([en[u, rest[0]]], inner)))
            a_feat[j, 8] = (eb[j] - bmin - alpha * drive[-1]) / cap
            # stops reached in a row, each leaving a station in reach (the screening's rule), or the last
            tail = mce[rest]
            tail[-1] = 0.0
            short = np.flatnonzero(alpha * (drive + tail) >= eb[j] - bmin)
            covered = int(short[0]) if len(short) else len(rest)
            a_feat[j, 9] = (covered + is_d[j]) * inv


@dataclass
class GraphBatch:
    """Many state graphs stacked: node features per type, edges with batch-wide indices, padded actions."""

    x: dict            # {type: float32 [N_type, F]}
    graph_of: dict     # {type: int64 [N_type]} graph id of each node
    count: dict        # {type: float32 [B]} nodes of each type per graph
    edges: list        # per relation (src, dst, feat, 1/in-degree of the receivers, uniform fan-in k or 0)
    active: torch.Tensor   # int64 [B]: global truck index of the active truck
    glob: torch.Tensor     # float32 [B, G]
    a_feat: torch.Tensor   # float32 [B, Amax, Fa]
    a_tgt: torch.Tensor    # int64 [B, Amax]: row of cat(h_delivery, h_charger, zero)
    a_mask: torch.Tensor   # bool [B, Amax]
    actions: torch.Tensor  # int64 [B, Amax] action ids, −1 on padding
    size: int


def fan_in(dst: np.ndarray, n_recv: int) -> tuple[np.ndarray, int]:
    """1 / in-degree of each receiver, and k when every receiver has exactly k senders and the edges
    are sorted by receiver (then the network aggregates by a reshape instead of a scatter), else 0."""
    deg = np.bincount(dst, minlength=n_recv)
    k = int(deg[0]) if n_recv and deg.min() == deg.max() and deg[0] > 0 and (
        len(dst) < 2 or bool((np.diff(dst) >= 0).all())) else 0
    return 1.0 / np.maximum(deg, 1).astype(np.float32), k


def collate(graphs: list[StateGraph]) -> GraphBatch:
    """One GraphBatch from a list of StateGraphs (numpy concatenation, then tensors without copies)."""
    B = len(graphs)
    if B == 1:
        return _collate_one(graphs[0])
    counts = {t: np.fromiter((g.x[t].shape[0] for g in graphs), dtype=np.int64, count=B) for t in NODE_TYPES}
    offs = {t: np.concatenate(([0], np.cumsum(c)[:-1])) for t, c in counts.items()}
    # features are clipped here, once per batch (a few "no edge" distances are huge)
    x = {t: torch.from_numpy(np.clip(np.concatenate([g.x[t] for g in graphs]), -CLIP, CLIP)) for t in NODE_TYPES}
    gid = {t: torch.from_numpy(np.repeat(np.arange(B), counts[t])) for t in NODE_TYPES}
    cnt = {t: torch.from_numpy(counts[t].astype(np.float32)) for t in NODE_TYPES}
    n_tot = {t: int(counts[t].sum()) for t in NODE_TYPES}
    edges = []
    for r, (_, s, d) in enumerate(RELATIONS):
        ne = np.fromiter((len(g.edges[r][0]) for g in graphs), dtype=np.int64, count=B)
        src = np.concatenate([g.edges[r][0] for g in graphs]) + np.repeat(offs[s], ne)
        dst = np.concatenate([g.edges[r][1] for g in graphs]) + np.repeat(offs[d], ne)
        feat = np.clip(np.concatenate([g.edges[r][2] for g in graphs]), -CLIP, CLIP)
        inv, k = fan_in(dst, n_tot[d])
        edges.append((torch.from_numpy(src), torch.from_numpy(dst), torch.from_numpy(np.ascontiguousarray(feat)),
                      torch.from_numpy(inv), k))
    active = torch.from_numpy(np.fromiter((g.active for g in graphs), dtype=np.int64, count=B) + offs["truck"])
    glob = torch.from_numpy(np.stack([g.glob for g in graphs]))
    na = np.fromiter((len(g.actions) for g in graphs), dtype=np.int64, count=B)
    amax = max(int(na.max(initial=0)), 1)
    width = graphs[0].a_feat.shape[1]
    a_feat = np.zeros((B, amax, width), dtype=np.float32)
    a_tgt = np.full((B, amax), n_tot["delivery"] + n_tot["charger"], dtype=np.int64)
    a_mask = np.zeros((B, amax), dtype=bool)
    actions = np.full((B, amax), -1, dtype=np.int64)
    rows = np.repeat(np.arange(B), na)
    colsx = np.arange(int(na.sum())) - np.repeat(np.concatenate(([0], np.cumsum(na)[:-1])), na)
    if len(rows):
        a_feat[rows, colsx] = np.clip(np.concatenate([g.a_feat for g in graphs]), -CLIP, CLIP)
        a_type = np.concatenate([g.a_type for g in graphs])
        a_idx = np.concatenate([g.a_idx for g in graphs])
        tg = np.where(a_type == 1, a_idx + np.repeat(offs["delivery"], na),
                      np.where(a_type == 2, n_tot["delivery"] + a_idx + np.repeat(offs["charger"], na),
                               n_tot["delivery"] + n_tot["charger"]))
        a_tgt[rows, colsx] = tg
        a_mask[rows, colsx] = True
        actions[rows, colsx] = np.concatenate([g.actions for g in graphs])
    return GraphBatch(x, gid, cnt, edges, active, glob, torch.from_numpy(a_feat), torch.from_numpy(a_tgt),
                      torch.from_numpy(a_mask),
                      torch.from_numpy(actions), B)


def _collate_one(g: StateGraph) -> GraphBatch:
    """collate([g]) without the concatenations (the inference path: one decision at a time)."""
    x = {t: torch.from_numpy(np.clip(g.x[t], -CLIP, CLIP)) for t in NODE_TYPES}
    gid = {t: torch.zeros(g.x[t].shape[0], dtype=torch.int64) for t in NODE_TYPES}
    cnt = {t: torch.tensor([float(g.x[t].shape[0])]) for t in NODE_TYPES}
    edges = []
    for r, (_, _, d) in enumerate(RELATIONS):
        src, dst, feat = g.edges[r]
        inv, k = fan_in(dst, g.x[d].shape[0])
        edges.append((torch.from_numpy(np.asarray(src, dtype=np.int64)),
                      torch.from_numpy(np.asarray(dst, dtype=np.int64)),
                      torch.from_numpy(np.clip(feat, -CLIP, CLIP)), torch.from_numpy(inv), k))
    A = len(g.actions)
    nd, nc = g.x["delivery"].shape[0], g.x["charger"].shape[0]
    tg = np.where(g.a_type == 1, g.a_idx, np.where(g.a_type == 2, nd + g.a_idx, nd + nc))
    if A == 0:
        a_feat, tg = np.zeros((1, g.a_feat.shape[1]), np.float32), np.array([nd + nc])
        mask, acts = np.zeros(1, bool), np.array([-1])
    else:
        a_feat, mask, acts = np.clip(g.a_feat, -CLIP, CLIP), np.ones(A, dtype=bool), g.actions
    return GraphBatch(x, gid, cnt, edges, torch.tensor([g.active]), torch.from_numpy(g.glob[None]),
                      torch.from_numpy(a_feat[None]), torch.from_numpy(tg[None].astype(np.int64)),
                      torch.from_numpy(mask[None]), torch.from_numpy(acts[None].astype(np.int64)), 1)
