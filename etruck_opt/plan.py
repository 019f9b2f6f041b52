"""Plans (what a planner decided, with its predictions) and the PlanFollower policy.

A `Plan` holds, per truck, an ordered list of `Step`s:
  - ``drive``  to `node`: `hours` travel time, `energy_after_kwh` on arrival, `time_h` arrival time;
  - ``charge`` at `node`: `wait_h` predicted queue wait before it, `hours` charging time,
    `energy_after_kwh` level reached, `time_h` end of charging; the command is either a target
    level `target_kwh` (continuous plans: charge until the battery holds it) or a fixed duration
    `command_h` (plans restricted to the instance's discrete durations);
  - ``unload`` at `node`: `hours` unloading time, `time_h` its end.
Predictions are nominal (noise off): what the simulator does when every trip takes its matrix
time and energy. `predicted_totals()` sums them under the simulator's metric names.

JSON (``etruck-opt/plan`` version 1): ``Plan.to_json() / from_json() / save() / load()``. A plan
records the `instance_fingerprint` (content hash) of the instance it was made for, so that following
it on another instance can be refused (`policies.planned`); plans written before it have "".

PlanFollower (policy ``plan``) executes a plan. `act` returns an action index when the step maps
to an offered action, else ``("charge", hours)`` (a continuous duration) or ``("drive", node)`` (a
node the detour screening does not offer, or a delivery the reachable-charger rule hides); the
run loop sends those to ``Simulator.step_charge`` / ``step_drive``. Charge steps with a target
charge `time_to(b, max(target, need))` where `need` is the energy the next planned trip
requires (α-check), so realised consumption above the nominal is made up on the spot.

Recovery, when the realised state makes the next planned trip infeasible (α·e(n, v) ≥ b − b_min):
  R1  at a charger holding a port and allowed to charge: charge the shortest time after which the
      trip is allowed (continuous), or the shortest listed duration that does it (else the longest);
  R2  otherwise drive to the charger c (≠ here, reachable now) minimising τ(n, c) + τ(c, v) among
      those from which v is reachable with a full battery, else the nearest reachable charger;
      there R1 applies, then the plan resumes with the same trip;
  R3  if nothing is reachable: the first feasible action (the truck will probably be stranded).
Each recovery action counts one deviation (`self.deviations`, reported as `plan_deviations`);
so does an action taken after the plan ran out of steps. A port taken on arrival is not a
recovery: the truck queues (FCFS) and the realised waiting shows in `waiting_time_h`.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InstanceError
from .util import atomic_write_text, read_json

FORMAT = "etruck-opt/plan"
# partial: some trucks have routes, the others are listed in `Plan.unplanned` with their reasons
STATUSES = ("optimal", "feasible", "partial", "infeasible", "time_limit")
KINDS = ("drive", "charge", "unload")
_EPS_H = 1e-9
_MARGIN_KWH = 1e-6


@dataclass(frozen=True)
class Step:
    kind: str  # drive | charge | unload
    node: str
    hours: float  # travel / charging / unloading time
    energy_after_kwh: float
    time_h: float  # predicted arrival (drive) or finish (charge, unload) time
    wait_h: float = 0.0  # charge: predicted queue wait before charging
    target_kwh: float | None = None  # charge (continuous): level to charge to
    command_h: float | None = None  # charge (discrete): duration to command

    def to_json(self) -> dict:
        d: dict[str, Any] = {"kind": self.kind, "node": self.node, "hours": self.hours,
                             "energy_after_kwh": self.energy_after_kwh, "time_h": self.time_h}
        if self.wait_h:
            d["wait_h"] = self.wait_h
        if self.target_kwh is not None:
            d["target_kwh"] = self.target_kwh
        if self.command_h is not None:
            d["command_h"] = self.command_h
        return d


@dataclass(frozen=True)
class TruckRoute:
    truck: str
    steps: tuple[Step, ...] = ()

    @property
    def finish_h(self) -> float:
        return self.steps[-1].time_h if self.steps else 0.0


@dataclass(frozen=True)
class Plan:
    method: str
    status: str  # optimal | feasible | partial | infeasible | time_limit
    objective: float | None = None  # the model's objective (total hours, conservative under α)
    bound: float | None = None
    gap: float | None = None
    runtime_s: float = 0.0
    reason: str = ""
    routes: tuple[TruckRoute, ...] = ()
    instance: str = ""
    info: tuple[tuple[str, Any], ...] = field(default=())  # solver statistics (iterations, conflicts…)
    instance_fingerprint: str = ""  # `instance_fingerprint()` of the instance planned ("" when unknown)
    unplanned: tuple[tuple[str, str], ...] = ()  # (truck id, reason) of each truck left out of the plan

    @property
    def has_routes(self) -> bool:
        return bool(self.routes)

    def route(self, truck_id: str) -> TruckRoute | None:
        for r in self.routes:
            if r.truck == truck_id:
                return r
        return None

    def predicted_totals(self) -> dict:
        """Fleet totals of the plan's predictions under the simulator's metric names."""
        tot = {"routing_time_h": 0.0, "charging_time_h": 0.0, "waiting_time_h": 0.0,
               "unloading_time_h": 0.0, "total_time_h": 0.0, "charging_sessions": 0}
        for r in self.routes:
            for s in r.steps:
                if s.kind == "drive":
                    tot["routing_time_h"] += s.hours
                elif s.kind == "charge":
                    tot["charging_time_h"] += s.hours
                    tot["waiting_time_h"] += s.wait_h
                    tot["charging_sessions"] += 1 if s.hours > _EPS_H else 0
                else:
                    tot["unloading_time_h"] += s.hours
        tot["total_time_h"] = (tot["routing_time_h"] + tot["charging_time_h"] + tot["waiting_time_h"]
                               + tot["unloading_time_h"])
        return tot

    def summary(self) -> dict:
        """One flat object: status, objective, bound, gap, runtime, reason and predicted totals
        (non-finite numbers as None, so that it is valid JSON)."""
        out = {"method": self.method, "status": self.status, "objective": self.objective, "bound": self.bound,
               "gap": self.gap, "runtime_s": self.runtime_s, "reason": self.reason}
        if self.unplanned:
            out["unplanned"] = [{"truck": t, "reason": why} for t, why in self.unplanned]
        if self.routes:
            out.update(self.predicted_totals())
        return json_safe(out)

    def routes_text(self, initial_kwh: dict[str, float] | None = None) -> str:
        """The routes in human form: per truck its stops with arrival times, charges with kWh
        added, waiting and charging minutes, unloading; `initial_kwh` (truck → kWh at the start)
        gives the kWh of a first charge."""
        lines = []
        for r in self.routes:
            energy = (initial_kwh or {}).get(r.truck)
            start = f", starts with {energy:.1f} kWh" if energy is not None else ""
            lines.append(f"{r.truck}: {len(r.steps)} steps{start}, finishes at {r.finish_h:.2f} h")
            for s in r.steps:
                if s.kind == "drive":
                    lines.append(f"  drive to {s.node:<12} {_minutes(s.hours):>8}   arrive {s.time_h:7.2f} h"
                                 f"   {s.energy_after_kwh:8.1f} kWh on arrival")
                elif s.kind == "charge":
                    added = f"+{s.energy_after_kwh - energy:.1f} kWh" if energy is not None else "charge"
                    wait = f", after waiting {_minutes(s.wait_h)}" if s.wait_h > _EPS_H else ""
                    lines.append(f"  charge at {s.node:<12} {_minutes(s.hours):>8}   until  {s.time_h:7.2f} h"
                                 f"   {added} to {s.energy_after_kwh:.1f} kWh{wait}")
                else:
                    lines.append(f"  unload at {s.node:<12} {_minutes(s.hours):>8}   until  {s.time_h:7.2f} h")
                energy = s.energy_after_kwh
        return "\n".join(lines)

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict:
        return {
            "format": FORMAT, "version": 1, "instance": self.instance, "method": self.method,
            "instance_fingerprint": self.instance_fingerprint,
            "status": self.status, "objective": _num_out(self.objective), "bound": _num_out(self.bound),
            "gap": _num_out(self.gap), "runtime_s": self.runtime_s, "reason": self.reason,
            "info": json_safe({k: v for k, v in self.info}),
            "routes": json_safe([{"truck": r.truck, "steps": [s.to_json() for s in r.steps]} for r in self.routes]),
            "unplanned": [{"truck": t, "reason": why} for t, why in self.unplanned],
        }

    @staticmethod
    def from_json(data: Any, source: str | os.PathLike = "<plan>") -> "Plan":
        return _plan_from_json(data, str(source))

    def save(self, path: str | os.PathLike) -> None:
        atomic_write_text(Path(path), json.dumps(self.to_json(), indent=1) + "\n")

    @staticmethod
    def load(path: str | os.PathLike) -> "Plan":
        return _plan_from_json(read_json(path), str(path))


def _num_out(x: float | None) -> float | None:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return None
    return float(x)


def _minutes(hours: float) -> str:
    return f"{hours * 60:.0f} min" if hours < 2 else f"{hours:.2f} h"


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float (NaN, ±inf) replaced by None, numpy scalars made plain,
    tuples made lists: what `json.dumps(..., allow_nan=False)` accepts."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and not isinstance(value, (str, bytes)):
        try:
            value = value.item()  # numpy scalars
        except (TypeError, ValueError):
            return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def network_fingerprint(net: Any) -> str:
    """'sha256:…' of a network's content: node names, matrices, coordinates, stations."""
    import numpy as np

    h = hashlib.sha256()
    h.update(json.dumps(list(net.nodes)).encode())
    for a in (net.time_h, net.energy_kwh, net.distance_km, net.coordinates):
        h.update(b"-" if a is None else np.ascontiguousarray(a, dtype="<f8").tobytes())
    h.update(json.dumps([list(s) for s in net.stations]).encode())
    return "sha256:" + h.hexdigest()


def instance_fingerprint(inst: Any) -> str:
    """'sha256:…' of an instance's content (its JSON with the network's content in place of a
    network reference): equal for the same instance, whatever its file is called or where it lies."""
    from .instance import instance_to_json

    d = instance_to_json(inst)
    d["network"] = {"content": network_fingerprint(inst.network)}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"), default=str)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def _plan_from_json(d: Any, src: str) -> Plan:
    if not isinstance(d, dict):
        raise InstanceError(src, "(top level)", "must be a JSON object")
    if d.get("format") != FORMAT:
        raise InstanceError(src, "format", f"must be {FORMAT!r}")
    if d.get("version") != 1:
        raise InstanceError(src, "version", "must be 1")
    status = d.get("status")
    if status not in STATUSES:
        raise InstanceError(src, "status", f"must be one of {', '.join(STATUSES)}")

    def num(v: Any, fld: str, optional: bool = False) -> float | None:
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InstanceError(src, fld, "must be a finite number" + (" or null" if optional else ""))
        return float(v)

    routes_in = d.get("routes", [])
    if not isinstance(routes_in, list):
        raise InstanceError(src, "routes", "must be a list")
    routes = []
    seen: set[str] = set()
    for k, r in enumerate(routes_in):
        f = f"routes[{k}]"
        if not isinstance(r, dict) or not isinstance(r.get("truck"), str):
            raise InstanceError(src, f"{f}.truck", "must be a truck id (string)")
        if r["truck"] in seen:
            raise InstanceError(src, f"{f}.truck", f"truck {r['truck']!r} appears twice")
        seen.add(r["truck"])
        steps_in = r.get("steps", [])
        if not isinstance(steps_in, list):
            raise InstanceError(src, f"{f}.steps", "must be a list")
        steps = []
        for j, s in enumerate(steps_in):
            g = f"{f}.steps[{j}]"
            if not isinstance(s, dict):
                raise InstanceError(src, g, "must be an object")
            if s.get("kind") not in KINDS:
                raise InstanceError(src, f"{g}.kind", f"must be one of {', '.join(KINDS)}")
            if not isinstance(s.get("node"), str):
                raise InstanceError(src, f"{g}.node", "must be a node name (string)")
            hours = num(s.get("hours"), f"{g}.hours")
            if hours < 0:
                raise InstanceError(src, f"{g}.hours", "must be ≥ 0")
            steps.append(Step(
                kind=s["kind"], node=s["node"], hours=hours,
                energy_after_kwh=num(s.get("energy_after_kwh"), f"{g}.energy_after_kwh"),
                time_h=num(s.get("time_h"), f"{g}.time_h"),
                wait_h=num(s.get("wait_h", 0.0), f"{g}.wait_h"),
                target_kwh=num(s.get("target_kwh"), f"{g}.target_kwh", optional=True),
                command_h=num(s.get("command_h"), f"{g}.command_h", optional=True),
            ))
        routes.append(TruckRoute(r["truck"], tuple(steps)))
    info = d.get("info", {})
    if not isinstance(info, dict):
        raise InstanceError(src, "info", "must be an object")
    rt = d.get("runtime_s", 0.0)
    left = d.get("unplanned", [])
    if not isinstance(left, list) or not all(isinstance(x, dict) and isinstance(x.get("truck"), str)
                                             and isinstance(x.get("reason", ""), str) for x in left):
        raise InstanceError(src, "unplanned", "must be a list of {truck, reason} objects")
    if seen & {x["truck"] for x in left}:
        raise InstanceError(src, "unplanned", "a truck is both planned and unplanned")
    return Plan(
        method=str(d.get("method", "")), status=status,
        objective=num(d.get("objective"), "objective", True), bound=num(d.get("bound"), "bound", True),
        gap=num(d.get("gap"), "gap", True), runtime_s=num(rt, "runtime_s"), reason=str(d.get("reason", "")),
        routes=tuple(routes), instance=str(d.get("instance", "")), info=tuple(sorted(info.items())),
        instance_fingerprint=_fingerprint_in(d.get("instance_fingerprint", ""), src),
        unplanned=tuple((x["truck"], x.get("reason", "")) for x in left),
    )


def _fingerprint_in(v: Any, src: str) -> str:
    if not isinstance(v, str) or (v and not v.startswith("sha256:")):
        raise InstanceError(src, "instance_fingerprint", "must be 'sha256:…' (or absent)")
    return v


# ====================================================================== plan follower

class PlanFollower:
    """Executes a Plan in the simulator (see the module docstring for the recovery rules)."""

    name = "plan"

    def __init__(self, plan: Plan):
        self.plan = plan
        self.deviations = 0
        self._steps: list[list[Step]] = []
        self._ptr: list[int] = []
        self._sim: Any = None

    @property
    def last_stats(self) -> dict:
        """The plan's own figures for evaluation rows: status, objective, bound, gap, solve time and
        the predicted waiting / total hours (to set beside the realised ones)."""
        p = self.plan
        out = {"plan_status": p.status, "plan_objective": p.objective, "plan_bound": p.bound, "plan_gap": p.gap,
               "plan_runtime_s": p.runtime_s}
        if p.routes:
            tot = p.predicted_totals()
            out["planned_waiting_time_h"] = tot["waiting_time_h"]
            out["planned_total_time_h"] = tot["total_time_h"]
        return out

    # ------------------------------------------------------------------ episode
    def reset(self, sim: Any, seed: int) -> None:
        inst = sim.instance
        idx = inst.network.index
        self._sim = sim
        self.deviations = 0
        self._steps = []
        for t in inst.trucks:
            r = self.plan.route(t.id)
            if r is None:
                if self.plan.routes:
                    raise InstanceError("--policy", "plan", f"the plan has no route for truck {t.id!r}")
                self._steps.append([])
                continue
            for s in r.steps:
                if s.node not in idx:
                    raise InstanceError("--policy", "plan", f"node {s.node!r} of truck {t.id!r} is not in the network")
            self._steps.append(list(r.steps))
        self._node_ix = [[idx[s.node] for s in steps] for steps in self._steps]
        self._ptr = [0] * len(inst.trucks)

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _reachable(sim: Any, i: int, n: int, v: int, b: float | None = None) -> bool:
        e = sim.en[n][v]
        if e is None or (isinstance(e, float) and math.isnan(e)):
            return False
        b = sim.energy[i] if b is None else b
        return sim.alpha * e < b - sim.bmin[i]

    @staticmethod
    def _need(sim: Any, i: int, n: int, v: int) -> float:
        """Energy at n after which the trip n → v is allowed (α·e < b − b_min), with a margin."""
        e = sim.en[n][v]
        return sim.bmin[i] + max(0.0, sim.alpha * e) + _MARGIN_KWH

    def _drive(self, sim: Any, i: int, v: int, acts: list[int]) -> Any:
        from .sim.actions import drive_action  # plan.py stays importable without the simulator

        return drive_action(sim, i, v, acts)

    def _charge(self, sim: Any, i: int, hours: float, acts: list[int], discrete_only: bool) -> Any:
        sp = sim.space
        durs = sp.durations
        for h_idx, h in enumerate(durs):
            if abs(h - hours) <= 1e-12 and sp.charge0 + h_idx in acts:
                return sp.charge0 + h_idx
        return ("charge", hours)

    def _can_charge(self, sim: Any, i: int) -> bool:
        k = sim.port[i]
        return k >= 0 and sim.charger_node[k] == sim.node[i] and not sim.just_charged[i] and sim.energy[i] < sim.cap[i]

    def _shortest_charge(self, sim: Any, i: int, need: float, acts: list[int], discrete: bool) -> Any:
        table = sim.tables[i][sim.port[i]]
        target = min(need, sim.cap[i])
        hours = table.time_to(sim.energy[i], target)
        if discrete:
            sp = sim.space
            charges = [a for a in acts if a >= sp.charge0]
            for a in charges:
                if sp.durations[a - sp.charge0] >= hours - 1e-12:
                    return a
            if charges:
                return charges[-1]
        return ("charge", max(hours, _EPS_H))

    def _recover(self, sim: Any, i: int, v: int, acts: list[int], discrete: bool) -> Any:
        self.deviations += 1
        n = sim.node[i]
        if self._can_charge(sim, i):
            return self._shortest_charge(sim, i, self._need(sim, i, n, v), acts, discrete)
        best, best_key = -1, None
        for k, c in enumerate(sim.charger_node):
            if c == n or not self._reachable(sim, i, n, c):
                continue
            onward = self._reachable(sim, i, c, v, sim.cap[i]) or c == v
            key = (0 if onward else 1, sim.tau[n][c] + (sim.tau[c][v] if onward else 0.0))
            if best_key is None or key < best_key:
                best, best_key = c, key
        if best >= 0:
            return self._drive(sim, i, best, acts)
        return acts[0] if acts else ("drive", v)

    # ------------------------------------------------------------------ act
    def act(self, decision: Any) -> Any:
        sim = decision.sim
        if sim is not self._sim:
            self.reset(sim, 0)
        i = decision.truck
        acts = decision.actions
        steps, nodes = self._steps[i], self._node_ix[i]
        n = sim.node[i]
        p = self._ptr[i]
        while p < len(steps):
            s, v = steps[p], nodes[p]
            if s.kind == "unload":
                p += 1
                continue
            if s.kind == "charge":
                nxt = next((nodes[q] for q in range(p + 1, len(steps)) if steps[q].kind == "drive"), -1)
                if v != n or not self._can_charge(sim, i):
                    p += 1  # not at that charger (or may not charge): go on with the next trip
                    continue
                if s.command_h is not None:
                    self._ptr[i] = p + 1
                    return self._charge(sim, i, s.command_h, acts, True)
                target = s.target_kwh if s.target_kwh is not None else s.energy_after_kwh
                need = self._need(sim, i, n, nxt) if nxt >= 0 else -math.inf
                if need > target + 1e-9 and need > sim.energy[i]:
                    self.deviations += 1  # the realised energy calls for more than planned
                target = min(max(target, need), sim.cap[i])
                table = sim.tables[i][sim.port[i]]
                hours = table.time_to(sim.energy[i], target)
                p += 1
                if hours <= _EPS_H:
                    continue
                self._ptr[i] = p
                return self._charge(sim, i, hours, acts, False)
            # drive
            if v == n:
                p += 1
                continue
            self._ptr[i] = p
            if self._reachable(sim, i, n, v):
                self._ptr[i] = p + 1
                return self._drive(sim, i, v, acts)
            discrete = any(st.command_h is not None for st in steps)
            return self._recover(sim, i, v, acts, discrete)
        self._ptr[i] = p
        # plan exhausted but the truck still decides: head for what is left
        self.deviations += 1
        rem = sim.remaining[i]
        goal = (min(rem, key=sim.tau[n].__getitem__) if sim.flexible[i] else rem[0]) if rem else sim.end_node[i]
        if goal >= 0 and goal != n:
            if self._reachable(sim, i, n, goal):
                return self._drive(sim, i, goal, acts)
            self.deviations -= 1
            return self._recover(sim, i, goal, acts, False)
        return acts[0] if acts else ("drive", n)


def step_decision(sim: Any, action: Any) -> float:
    """Apply an action returned by PlanFollower-like policies: an int, or ("charge", h) /
    ("drive", node_index) for Simulator.step_charge / step_drive."""
    if isinstance(action, tuple):
        kind, arg = action
        if kind == "charge":
            return sim.step_charge(float(arg))
        if kind == "drive":
            return sim.step_drive(int(arg))
        raise ValueError(f"unknown action {action!r}")
    return sim.step(int(action))
