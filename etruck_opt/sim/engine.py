"""The event-driven fleet simulator: the single judge of every method.

Continuous time, one event queue. Truck states: action_pending, routing, waiting, charging,
unloading, terminated. Each charger has `ports` ports and a FCFS waitlist: a truck that arrives
at a full station waits; when a port frees it goes to the longest-waiting truck, which then
decides (charge h hours, or leave). Charging ends after the chosen duration or at 100 %.
A truck fails (stranded) when a realised trip would take it below its minimum energy, or when
it has no feasible action. Episode limits: `max_time_h` and `max_steps` decisions (truncation).

State is kept as per-truck Python lists (struct of arrays): a decision costs a few µs.
"""
from __future__ import annotations

import heapq
import math
from collections import deque

from ..instance import Instance
from ..uncertainty import key_normals
from .actions import ActionSpace, feasible_actions
from .metrics import EpisodeMetrics, TruckMetrics

PENDING, ROUTING, WAITING, CHARGING, UNLOADING, DONE, FAILED = range(7)
STATUS_NAMES = ("action_pending", "routing", "waiting", "charging", "unloading", "completed", "failed")
_DECIDE, _ARRIVE, _UNLOADED, _CHARGED, _STRANDED = range(5)


class Simulator:
    """Runs one instance under one scenario seed at a time. `reset(seed)` then `step(a)`."""

    def __init__(self, instance: Instance, trace: bool = False, deterministic: bool | None = None):
        self.instance = inst = instance
        net = inst.network
        self.space = ActionSpace.of(inst)
        self.n_trucks = len(inst.trucks)
        self.noisy = inst.uncertainty.enabled if deterministic is None else not deterministic
        self.unc = inst.uncertainty
        self.tau = net.time_rows
        self.en = net.energy_rows
        idx = net.index
        self.charger_node = [idx[c.node] for c in inst.chargers]
        self.charger_at = [-1] * net.n
        for k, v in enumerate(self.charger_node):
            self.charger_at[v] = k
        self.ports = [c.ports for c in inst.chargers]
        trucks = inst.trucks
        self.cap = [t.battery_kwh for t in trucks]
        self.bmin = [t.min_energy_kwh for t in trucks]
        self.b0 = [t.initial_energy_kwh for t in trucks]
        self.start_node = [idx[t.start] for t in trucks]
        self.stops = [[idx[d] for d in t.deliveries] for t in trucks]
        self.flexible = [t.order == "flexible" for t in trucks]
        self.end_node = [idx[t.end] if t.end is not None else -1 for t in trucks]
        self.max_dur = [t.max_duration_h for t in trucks]
        self.tables = [[c.curve.table(cap) for c in inst.chargers] for cap in self.cap]
        u_by = dict(inst.unloading_h_by_node)
        self.unload = [u_by.get(n, inst.unloading_h) for n in net.nodes]
        dec = inst.decision
        self.alpha = dec.alpha
        self.w_time, self.w_del, self.w_fail = dec.reward.time, dec.reward.delivery, dec.reward.failure
        self.max_time = dec.max_time_h
        self.max_steps = inst.max_steps
        self.tracing = trace
        self.seed = 0
        self.reset(0)

    # ------------------------------------------------------------------ episode control
    def reset(self, seed: int = 0) -> None:
        """Start the scenario `seed` at hour 0 and advance to the first decision."""
        self.seed = int(seed) & ((1 << 63) - 1)
        n = self.n_trucks
        self.t = 0.0
        self.node = list(self.start_node)
        self.energy = list(self.b0)
        self.status = [PENDING] * n
        self.next_k = [0] * n
        self.remaining = [list(s) for s in self.stops]
        self.done_count = [0] * n
        self.just_charged = [False] * n
        self.port = [-1] * n
        self.target = [-1] * n
        self.act_start = [0.0] * n
        self.act_end = [0.0] * n
        self.new_energy = [0.0] * n
        self.wait_since = [0.0] * n
        self.last_t = [0.0] * n
        self.finish_t = [math.nan] * n
        self.routing_h = [0.0] * n
        self.charging_h = [0.0] * n
        self.waiting_h = [0.0] * n
        self.unloading_h = [0.0] * n
        self.sessions = [0] * n
        self.fail_reason = [""] * n
        self.repeats = [dict() for _ in range(n)]
        self.stations_since_stop = [set() for _ in range(n)]  # stations reached since the last delivery
        self.in_use = [0] * len(self.ports)
        self.queue = [deque() for _ in self.ports]
        self.heap: list = []
        self.seq = 0
        self.steps = 0
        self.events = 0
        self.n_terminated = 0
        self.reward_acc = 0.0
        self.total_reward = 0.0
        self.truncated = False
        self.done = False
        self.trace_rows: list[tuple] = []
        self.active = -1
        self.feasible: list[int] = []
        self.est_energy: list[float] = []
        self.est_time: list[float] = []
        for i in range(n):
            v = self.node[i]
            if not self.stops[i] and (self.end_node[i] < 0 or self.end_node[i] == v):
                self._terminate(i, DONE)
            elif self.charger_at[v] >= 0:
                self._arrive_at_charger(i, self.charger_at[v])
            else:
                self._push(0.0, _DECIDE, i)
        self._advance()
        self.total_reward = self.reward_acc  # failures before the first decision count too

    def step(self, action: int) -> float:
        """Apply `action` for the active truck, advance to the next decision; returns the reward
        realised meanwhile (all trucks' time, deliveries and failures since the last decision)."""
        if self.done:
            raise RuntimeError("episode is over; call reset()")
        i = self.active
        if action not in self.feasible:
            raise ValueError(f"action {action} is not feasible for truck {i} (feasible: {self.feasible})")
        sp = self.space
        if action >= sp.charge0:
            return self._apply(lambda j: self._start_charge(j, sp.durations[action - sp.charge0]))
        return self._apply(lambda j: self._depart(j, sp.target_node(self, j, action)))

    def step_charge(self, hours: float) -> float:
        """Charge the active truck for any positive duration (planners' continuous charging).
        Allowed exactly when the discrete charge actions are feasible."""
        if self.done or not any(a >= self.space.charge0 for a in self.feasible):
            raise ValueError("charging is not feasible for the active truck now")
        if not hours > 0.0:
            raise ValueError("charge duration must be > 0")
        return self._apply(lambda i: self._start_charge(i, float(hours)))

    def step_drive(self, node: int) -> float:
        """Drive the active truck to any node (bypassing the k_chg screening) if α·e < b − b_min."""
        if self.done:
            raise RuntimeError("episode is over; call reset()")
        i = self.active
        n = self.node[i]
        if node == n or not self.alpha * self.en[n][node] < self.energy[i] - self.bmin[i]:
            raise ValueError(f"driving truck {i} to node {node} is not feasible now")
        return self._apply(lambda j: self._depart(j, node))

    def step_invalid(self, reason: str = "infeasible action chosen") -> float:
        """The active truck chose an infeasible action (unmasked RL): it fails, with the penalty."""
        if self.done:
            raise RuntimeError("episode is over; call reset()")
        return self._apply(lambda j: self._fail(j, reason))

    def _apply(self, do) -> float:
        self.steps += 1
        self.reward_acc = 0.0
        do(self.active)
        if self.steps >= self.max_steps and any(s < DONE for s in self.status):
            self._truncate(self.t)
        else:
            self._advance()
        r = self.reward_acc
        self.total_reward += r
        return r

    # ------------------------------------------------------------------ actions
    def _depart(self, i: int, v: int) -> None:
        t, n = self.t, self.node[i]
        k = self.port[i]
        if k >= 0:
            self._release(k, i)
        self.just_charged[i] = False
        tau, e = self.tau[n][v], self.en[n][v]
        if self.noisy:
            bucket = int(t * 2.0)
            rep = self.repeats[i]
            key = (n, v, bucket)
            r = rep.get(key, 0)
            rep[key] = r + 1
            z1, z2 = key_normals(self.seed, i, n, v, bucket, r)
            tau, e = self.unc.trip(tau, e, t, z1, z2)
        b = self.energy[i]
        avail = b - self.bmin[i]
        self.status[i] = ROUTING
        self.target[i] = v
        self.act_start[i] = t
        if e > avail:
            frac = avail / e
            self.new_energy[i] = self.bmin[i]
            self.act_end[i] = t + tau * frac
            self._push(t + tau * frac, _STRANDED, i)
        else:
            self.new_energy[i] = min(self.cap[i], b - e)
            self.act_end[i] = t + tau
            self._push(t + tau, _ARRIVE, i)
        if self.tracing:
            self._trace(i, "depart", v)

    def _start_charge(self, i: int, hours: float) -> None:
        k = self.charger_at[self.node[i]]
        table = self.tables[i][k]
        b = self.energy[i]
        t0 = table.time_from_empty(b)
        if t0 + hours >= table.full_h:
            dur, b1 = table.full_h - t0, self.cap[i]
        else:
            dur, b1 = hours, table.energy_from_time(t0 + hours)
        self.status[i] = CHARGING
        self.act_start[i] = self.t
        self.act_end[i] = self.t + dur
        self.new_energy[i] = max(b, b1)
        self._push(self.t + dur, _CHARGED, i)
        if self.tracing:
            self._trace(i, "charge_start", self.node[i])

    # ------------------------------------------------------------------ events
    def _push(self, t: float, kind: int, i: int) -> None:
        self.seq += 1
        heapq.heappush(self.heap, (t, self.seq, kind, i))

    def _advance(self) -> None:
        heap = self.heap
        while heap:
            t, _, kind, i = heap[0]
            if t > self.max_time:
                self._truncate(self.max_time)
                return
            heapq.heappop(heap)
            self.events += 1
            self.t = t
            if kind == _DECIDE:
                self._collect(i)
                fs = feasible_actions(self, i)
                if fs:
                    self.active = i
                    self.status[i] = PENDING
                    if self.tracing:
                        self._trace(i, "decide", self.node[i])
                    return
                self._fail(i, "no feasible action")
            elif kind == _ARRIVE:
                self._on_arrive(i)
            elif kind == _UNLOADED:
                self.unloading_h[i] += t - self.act_start[i]
                self.status[i] = PENDING
                self.done_count[i] += 1
                self.reward_acc += self.w_del
                if self.tracing:
                    self._trace(i, "unloaded", self.node[i])
                if not self.remaining[i] and (self.end_node[i] < 0 or self.end_node[i] == self.node[i]):
                    self._terminate(i, DONE)
                else:
                    self._push(t, _DECIDE, i)
            elif kind == _CHARGED:
                self.charging_h[i] += t - self.act_start[i]
                self.status[i] = PENDING
                self.energy[i] = self.new_energy[i]
                self.sessions[i] += 1
                self.just_charged[i] = True
                if self.tracing:
                    self._trace(i, "charged", self.node[i])
                self._release(self.port[i], i)
                self._push(t, _DECIDE, i)
            else:  # _STRANDED
                self.routing_h[i] += t - self.act_start[i]
                self.energy[i] = self.new_energy[i]
                self._fail(i, "battery depleted on the road")
        self.active = -1
        self.done = True

    def _on_arrive(self, i: int) -> None:
        t = self.t
        v = self.target[i]
        self.routing_h[i] += t - self.act_start[i]
        self.status[i] = PENDING
        self.node[i] = v
        self.energy[i] = self.new_energy[i]
        if self.tracing:
            self._trace(i, "arrive", v)
        rem = self.remaining[i]
        serve = (rem and v == rem[0]) if not self.flexible[i] else (v in rem)
        if serve:
            rem.remove(v)
            self.stations_since_stop[i].clear()
            self.status[i] = UNLOADING
            self.act_start[i] = t
            u = self.unload[v]
            if self.noisy and self.unc.unloading.enabled:
                z, _ = key_normals(self.seed, i, v, int(t * 2.0), -1)
                u = self.unc.unloading_time(u, t, z)
            self.act_end[i] = t + u
            self._push(t + u, _UNLOADED, i)
            return
        k = self.charger_at[v]
        if k >= 0:
            self.stations_since_stop[i].add(k)
        if not rem and v == self.end_node[i]:
            self._terminate(i, DONE)
        elif k >= 0:
            self._arrive_at_charger(i, k)
        else:
            self._push(t, _DECIDE, i)

    def _arrive_at_charger(self, i: int, k: int) -> None:
        if self.in_use[k] < self.ports[k] and not self.queue[k]:
            self.in_use[k] += 1
            self.port[i] = k
            self._push(self.t, _DECIDE, i)
        else:
            self.queue[k].append(i)
            self.status[i] = WAITING
            self.wait_since[i] = self.t
            self.act_start[i] = self.t
            if self.tracing:
                self._trace(i, "queue", self.node[i])

    def _release(self, k: int, i: int) -> None:
        self.port[i] = -1
        q = self.queue[k]
        if q:
            j = q.popleft()
            self.port[j] = k
            self.status[j] = PENDING
            self.waiting_h[j] += self.t - self.wait_since[j]
            self._push(self.t, _DECIDE, j)
        else:
            self.in_use[k] -= 1

    def _collect(self, i: int) -> None:
        """Book the reward for truck i's time since it was last accounted."""
        self.reward_acc -= self.w_time * (self.t - self.last_t[i])
        self.last_t[i] = self.t

    def _terminate(self, i: int, how: int) -> None:
        self._collect(i)
        self.status[i] = how
        self.n_terminated += 1
        self.finish_t[i] = self.t
        k = self.port[i]
        if k >= 0:
            self._release(k, i)
        if self.tracing:
            self._trace(i, STATUS_NAMES[how], self.node[i])

    def _fail(self, i: int, reason: str) -> None:
        self.fail_reason[i] = reason
        self.reward_acc += self.w_fail
        self._terminate(i, FAILED)

    def _truncate(self, t_end: float) -> None:
        """A limit cut the episode: book every unfinished truck's activity up to t_end."""
        self.t = max(self.t, t_end) if t_end == self.max_time else self.t
        for i in range(self.n_trucks):
            s = self.status[i]
            if s >= DONE:
                continue
            if s == WAITING:
                k = self.charger_at[self.node[i]]
                self.waiting_h[i] += self.t - self.wait_since[i]
                self.queue[k].remove(i)
            elif s in (ROUTING, CHARGING, UNLOADING):
                span = min(self.t, self.act_end[i]) - self.act_start[i]
                if s == ROUTING:
                    self.routing_h[i] += span
                elif s == CHARGING:
                    self.charging_h[i] += span
                else:
                    self.unloading_h[i] += span
            self._collect(i)
            self.finish_t[i] = self.t
        self.heap.clear()
        self.truncated = True
        self.done = True
        self.active = -1

    def _trace(self, i: int, event: str, node: int) -> None:
        k = self.charger_at[node] if node >= 0 else -1
        self.trace_rows.append((self.t, self.instance.trucks[i].id, event, self.instance.network.nodes[node],
                                self.energy[i], STATUS_NAMES[self.status[i]],
                                self.in_use[k] if k >= 0 else "", len(self.queue[k]) if k >= 0 else ""))

    # ------------------------------------------------------------------ results
    def truck_metrics(self, i: int) -> TruckMetrics:
        status = self.status[i]
        finished = status == DONE
        late = finished and self.max_dur[i] is not None and self.finish_t[i] > self.max_dur[i] + 1e-9
        return TruckMetrics(
            truck=self.instance.trucks[i].id,
            status="truncated" if status < DONE else STATUS_NAMES[status],
            success=finished and not late,
            deliveries=self.done_count[i],
            charging_sessions=self.sessions[i],
            routing_time_h=self.routing_h[i], charging_time_h=self.charging_h[i],
            waiting_time_h=self.waiting_h[i], unloading_time_h=self.unloading_h[i],
            finish_time_h=self.finish_t[i], soc_at_finish=self.energy[i] / self.cap[i],
            fail_reason=self.fail_reason[i] or ("exceeded max_duration_h" if late else ""),
        )

    def metrics(self, exec_time_s: float = 0.0) -> EpisodeMetrics:
        return EpisodeMetrics.of([self.truck_metrics(i) for i in range(self.n_trucks)], self.total_reward,
                                 self.steps, self.truncated, exec_time_s)
