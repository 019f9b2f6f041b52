"""Fleet port capacity: make the trucks' independent plans share the stations' ports.

Trucks are first solved alone (a valid lower bound). While some station has more overlapping
charging intervals than ports: conflicts among at most `max_exact` trucks are merged into one
model with FCFS ordering binaries per pair of charging slots (and "still charging when the other
starts" binaries for P ≥ 2 ports); larger ones are repaired: the truck that starts charging last
is re-planned around every other truck's visits (no queue, else waiting behind them). With more
than 2·max_exact trucks in the first round's conflicts the whole fleet is re-planned in the
order of the first charges; when that leaves stations over capacity, a share of the time is kept
for the trucks the replay will find late (`late`). One-truck repairs of a station that repeat more
than REPAIR_CAP times (they can cycle) trigger that once more, then the station is given up. A
charger passed without charging still takes a port for an instant (PORT_SEP). Time left goes to
re-planning each repaired truck around all the others, kept when it finishes earlier.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..core.windows import start_times
from .actions import fleet_replay, late_in, route_actions
from .arc_model import Model
from .budget import EXACT_MIN_S, EXACT_SHARE, IMPROVE_RESERVE, LATE_SHARE, MIN_SOLVE_S, REPLAN_EXTRA_S, REPLAN_SHARE
from .context import Ctx
from .incumbent import Incumbents
from .specs import flexible_spec, sequential_spec
from .types import PORT_SEP, Settings, TruckSolution, TruckSpec


def station_conflicts(ctx: Ctx, sols: dict[int, TruckSolution], tol: float = 1e-6) -> list[tuple[int, set[int]]]:
    """(charger, trucks involved) for every station where, at the start of some visit, more
    trucks hold a port than it has. A visit [S, E) holds a port from S to E; one of length ≤ tol
    (no charge) still needs a free port at S (the simulator would queue it)."""
    by_c: dict[int, list] = {}
    for s in sols.values():
        for c, S, E, slot in s.visits:
            by_c.setdefault(c, []).append((S, E, slot[0]))
    out = []
    for c, ivs in by_c.items():
        P = ctx.ports[c]
        if len({t for *_, t in ivs}) <= P:
            continue
        bad: set[int] = set()
        for Sv, Ev, tv in ivs:
            holders = {tv} | {tu for Su, Eu, tu in ivs if tu != tv and Su - tol <= Sv < Eu - tol}
            if len(holders) > P:
                bad |= holders
        if bad:
            out.append((c, bad))
    return out


def slot_chargers(ctx: Ctx, spec: TruckSpec, K: int) -> dict[tuple[int, int, int], set[int]]:
    """For every charging slot of a truck, the chargers its options may use there."""
    out: dict[tuple[int, int, int], set[int]] = {}
    for p, arcs in spec.arcs.items():
        for _, opts in arcs:
            for o in opts:
                for j, c in enumerate(o.chargers):
                    s = K - o.m + j + 1
                    out.setdefault((spec.index, p, s), set()).add(c)
    return out


def blocked_intervals(ctx: Ctx, sols: dict[int, TruckSolution], truck: int, tol: float = 1e-9) -> dict[int, list]:
    """Per charger, the (open, close, last arrival) hours in which the other trucks' planned visits
    hold every port (a visit without charge counts as PORT_SEP long); last arrival: the latest
    arrival at the charger of the trucks that start charging inside (FCFS: who may wait behind)."""
    by_c: dict[int, list] = {}
    for t, s in sols.items():
        if t == truck:
            continue
        arrived = {ch.slot: ch.A for leg in s.legs for ch in leg.charges}
        for c, S, E, slot in s.visits:  # passing without charging holds a port for an instant
            by_c.setdefault(c, []).append((S, max(E, S + PORT_SEP), min(arrived.get(slot, S), S)))
    return full_windows(ctx, by_c, tol)


def replay_holds(ctx: Ctx, steps: dict[int, list]) -> dict[int, list]:
    """Per charger, the (start, end, arrival) hours in which each truck of a nominal replay
    (`actions.fleet_replay`'s steps) holds a port: from the end of its queue wait until it drives
    on (or its route ends); a pass without charging holds one for PORT_SEP."""
    index, by_c = ctx.inst.network.index, {}
    for st in steps.values():
        k, A, S, last = -1, 0.0, 0.0, 0.0
        for step in st:
            if step.kind == "drive":
                if k >= 0:
                    by_c.setdefault(k, []).append((S, max(last, S + PORT_SEP), A))
                k = ctx.charger_at.get(index[step.node], -1)
                A = S = step.time_h
            elif step.kind == "charge" and k >= 0:
                S = step.time_h - step.hours
            last = step.time_h
        if k >= 0:
            by_c.setdefault(k, []).append((S, max(last, S + PORT_SEP), A))
    return by_c


def replay_late(ctx: Ctx, by_index: dict[int, TruckSpec], sols: dict[int, TruckSolution]) -> bool:
    """Whether the nominal replay of these solutions (continuous charges) finds a truck past its limit."""
    specs = [by_index[t] for t in sols]
    acts = {s.index: route_actions(ctx, s, sols[s.index], False)[0] for s in specs}
    return bool(late_in(ctx, fleet_replay(ctx, specs, acts), specs))


def full_windows(ctx: Ctx, by_c: dict[int, list], tol: float = 1e-9) -> dict[int, list]:
    """The windows (open, close, last arrival) in which the holds `by_c` (charger → (start, end,
    arrival)) take every port of a charger; last arrival: the latest arrival of the holds that
    start inside (FCFS: who may wait behind them)."""
    out: dict[int, list] = {}
    for c, ivs in by_c.items():
        P = ctx.ports[c]
        if len(ivs) < P:
            continue
        ev = sorted([(S, 1) for S, _, _ in ivs] + [(E, -1) for _, E, _ in ivs], key=lambda r: (r[0], r[1]))
        cnt, start, blocks = 0, None, []
        for tm, d in ev:
            cnt += d
            if cnt >= P and start is None:
                start = tm
            elif cnt < P and start is not None:
                if tm > start + tol:
                    blocks.append((start, tm))
                start = None
        if blocks:
            starts = sorted((S, A) for S, _, A in ivs)
            out[c] = [(a, b, max(A for S, A in starts if a - tol <= S < b)) for a, b in blocks]
    return out


def fits(sol: TruckSolution, blocked: dict, tol: float = 1e-6) -> bool:
    """Each planned charge starts where the window rule puts it, from its arrival (on arrival, or
    when the window it arrived in closes), within `tol` hours (a MILP's times carry the solver's
    tolerances): no re-plan needed. A planned wait that the windows no longer explain does not fit
    (the simulator would start that charge on arrival)."""
    return all(abs(float(start_times(np.array(ch.A), np.array(ch.E - ch.S), blocked.get(ch.charger, []), True))
                   - ch.S) <= tol for leg in sol.legs for ch in leg.charges)  # NaN: no start allowed, never fits


def dp_around(dp: Incumbents | None, spec: TruckSpec, sol: TruckSolution, blocked: dict) -> TruckSolution | None:
    """The label DP's re-plan of one truck (its order kept, ALTERNATIVES dominated detours per leg
    too, then all of them) around `blocked`: the earlier finish of charging in free time only and of
    also waiting behind trucks already there; None if neither exists (the caller checks `fits`)."""
    if dp is None or not blocked:
        return None
    best = None
    for alternatives in sorted({ALTERNATIVES, len(dp.ctx.charger_nodes)}):  # then every single-charger detour
        for wait_ok in (False, True):
            new = dp.around(spec, sol, blocked, wait_ok, alternatives)
            if new is not None and (best is None or new.finish < best.finish - 1e-9):
                best = new
        if best is not None:
            return best
    return None


def milp_around(ctx: Ctx, by_index: dict, t: int, blocked: dict, settings: Settings, deadline: float,
                share: bool = True, wider: bool = True) -> TruckSolution | None:
    """The MILP's re-plan of truck t around `blocked`: queue-free, else waiting behind trucks already
    there; None if neither is found in time. `wider`: dominated detours offered first; `share`:
    each solve capped at REPLAN_SHARE of the limit (+ REPLAN_EXTRA_S), else all the time left."""
    if wider:
        by_index[t] = widen(ctx, by_index[t], None) or by_index[t]
    spec = by_index[t]
    for wait_ok in (False, True):
        seconds = deadline - time.perf_counter()
        if share:
            seconds = min(seconds, REPLAN_SHARE * settings.time_limit + REPLAN_EXTRA_S)
        if seconds < MIN_SOLVE_S:
            return None
        model = Model(ctx, [with_blocked(spec, blocked, wait_ok)], [], settings)
        r = model.solve(seconds)
        if r.has_solution:
            return model.extract()[0]
    return None


def replan_in_order(ctx: Ctx, by_index: dict, sols: dict, settings: Settings, deadline: float,
                    repaired: set, dp: Incumbents | None = None) -> int:
    """Re-plan every charging truck in the order of its first planned charge, around the visits of
    the trucks already re-planned, by the label DP (milliseconds a truck); then those the DP could
    not place, around every other truck, by the DP again and else the MILP while time allows.
    Returns the number of trucks re-planned."""
    order = sorted((min(S for _, S, _, _ in s.visits), t) for t, s in sols.items() if s.visits)
    fixed: dict[int, TruckSolution] = {t: s for t, s in sols.items() if not s.visits}
    n, stuck = 0, []
    for _, t in order:
        if deadline - time.perf_counter() < MIN_SOLVE_S:
            fixed[t] = sols[t]
            continue
        blocked = blocked_intervals(ctx, fixed, t)
        new = None
        if blocked and not fits(sols[t], blocked):
            new = dp_around(dp, by_index[t], sols[t], blocked)
            if new is None:
                if dp is None:
                    new = milp_around(ctx, by_index, t, blocked, settings, deadline)
                else:
                    stuck.append(t)
        if new is not None:
            sols[t] = new
            repaired.add(t)
            n += 1
        fixed[t] = sols[t]
    for t in stuck:  # the trucks after them avoid their old visits: re-plan them around all the others
        if deadline - time.perf_counter() < MIN_SOLVE_S:
            break
        blocked = blocked_intervals(ctx, sols, t)
        if not blocked or fits(sols[t], blocked):
            continue  # the others moved: its plan fits now
        new = dp_around(dp, by_index[t], sols[t], blocked) or milp_around(ctx, by_index, t, blocked, settings,
                                                                          deadline)
        if new is not None:
            sols[t] = new
            repaired.add(t)
            n += 1
    return n


def improve_repaired(ctx: Ctx, by_index: dict, sols: dict, comp_res: dict, repaired: set, settings: Settings,
             deadline: float) -> int:
    """With time left after a queue-free repair: re-plan each repaired truck (largest excess over
    its own independent bound first) around every other truck's visits (FCFS waits allowed) and
    keep the new plan when it finishes earlier; the fleet stays queue-free (each plan respects
    all the others). Returns the number of trucks improved."""
    def excess(t: int) -> float:
        b = getattr(comp_res.get(t), "bound", None)
        return sols[t].finish - (b if b is not None else sols[t].finish)

    n = 0
    for t in sorted(repaired, key=lambda t_: -excess(t_)):
        left = deadline - time.perf_counter()
        if left < MIN_SOLVE_S:
            break
        if excess(t) <= 1e-6:
            continue
        spec = with_blocked(by_index[t], blocked_intervals(ctx, sols, t), True)
        model = Model(ctx, [spec], [], settings)
        r = model.solve(min(left, REPLAN_SHARE * settings.time_limit + REPLAN_EXTRA_S))
        if r.has_solution:
            new = model.extract()[0]
            if new.finish < sols[t].finish - 1e-6:
                old, sols[t] = sols[t], new
                if station_conflicts(ctx, sols):  # not expected: keep the old plan
                    sols[t] = old
                else:
                    n += 1
    return n


REPAIR_CAP = 8  # one-truck repairs of one station before the fleet is re-planned in order (then given up)
ALTERNATIVES = 3  # dominated single-charger detours offered to trucks that meet a full station


def widen(ctx: Ctx, spec: TruckSpec, mode: str | None) -> TruckSpec | None:
    """The truck's model data with ALTERNATIVES dominated detours per arc (None when it re-plans from a state)."""
    if spec.start_charger >= 0 or spec.t0 > 0:
        return None
    order = "flexible" if spec.flexible else "sequential"
    build = flexible_spec if order == "flexible" else sequential_spec
    sp2, _ = build(ctx, spec.index, alternatives=ALTERNATIVES)
    return sp2


def with_blocked(spec: TruckSpec, blocked: dict, wait_ok: bool) -> TruckSpec:
    """A copy of `spec` whose chargers have no free port in the `blocked` windows (waiting allowed or not)."""
    return replace(spec, blocked=blocked, wait_ok=wait_ok)


class PortCoupling:
    """The port-capacity loop over a fleet's solutions `sols` (truck index → TruckSolution).

    `comp_res` holds the SolveResult of each exact component (truck index of its root → result);
    `run` returns an infeasibility reason, or "" when it ended (queue-free, or `reason` says why not).
    """

    def __init__(self, ctx: Ctx, settings: Settings, by_index: dict[int, TruckSpec], sols: dict[int, TruckSolution],
                 comp_res: dict, mode: str | None, deadline: float):
        self.ctx, self.settings, self.by_index, self.sols, self.comp_res = ctx, settings, by_index, sols, comp_res
        self.mode, self.deadline = mode, deadline
        self.comp_of = {t: t for t in by_index}
        self.pairs_of: dict[int, set] = {}
        self.reason = ""
        self.rounds = self.n_repairs = self.n_improved = self.n_solves = 0
        self.repaired: set[int] = set()
        self.given_up: set[int] = set()
        self.widened: set[int] = set()
        self.repairs_at: dict[int, int] = {}
        self.reprioritised = False
        self._slotc: dict[int, tuple[TruckSpec, dict]] = {}  # truck → (the spec they are of, slot chargers)
        self.dp = None if settings.discrete else Incumbents(ctx, mode, settings.seed)  # DP: continuous charges
        self.heavy = False  # heavy contention: repairs by the DP first (a MILP each would not fit the time)

    @property
    def n_pairs(self) -> int:
        """Ordering pairs added to the exact components."""
        return sum(len(p) for p in self.pairs_of.values())

    def slot_chargers(self, t: int) -> dict[tuple[int, int, int], set[int]]:
        """Truck t's slot chargers (`slot_chargers`) of its current spec: a re-plan may have widened
        it (`milp_around`), so they are recomputed whenever the spec changed."""
        spec = self.by_index[t]
        hit = self._slotc.get(t)
        if hit is None or hit[0] is not spec:
            hit = self._slotc[t] = (spec, slot_chargers(self.ctx, spec, self.settings.K))
        return hit[1]

    def members_of(self, comp: int) -> list[int]:
        """The trucks of exact component `comp`."""
        return [t for t, cc in sorted(self.comp_of.items()) if cc == comp]

    def run(self) -> str:
        """Rounds until no station is over capacity or time is up; "" or an infeasibility reason."""
        ctx, settings = self.ctx, self.settings
        while True:
            conflicts = [(c, ts) for c, ts in station_conflicts(ctx, self.sols) if c not in self.given_up]
            if not conflicts:
                break
            if time.perf_counter() >= self.deadline:
                n_over = len(station_conflicts(ctx, self.sols))  # the given-up stations count too
                self.reason = f"time limit: {n_over} station(s) still over capacity (the simulator will queue)"
                break
            self.rounds += 1
            involved = set().union(*(ts for _, ts in conflicts))
            if self.rounds == 1 and len(involved) > 2 * settings.max_exact:
                # heavy contention: trucks in order of their first charge, each around the fixed ones
                self.heavy = True
                keep = LATE_SHARE * settings.time_limit if self.dp is not None else 0.0
                self.n_repairs += replan_in_order(ctx, self.by_index, self.sols, settings, self.deadline - keep,
                                                 self.repaired, self.dp)
                self.n_solves += len(involved)
                if keep and station_conflicts(ctx, self.sols) and replay_late(ctx, self.by_index, self.sols):
                    # its queues would make trucks late: time is kept for them (`late`)
                    self.deadline = max(time.perf_counter(), self.deadline - keep)
                continue
            self._widen(conflicts)
            exact, to_repair = self._merge(conflicts)
            why = self._solve_exact(exact)
            if why:
                return why
            self._repair(to_repair)
        if self.repaired and not self.reason and not self.given_up:
            self.n_improved = improve_repaired(ctx, self.by_index, self.sols, self.comp_res, self.repaired, settings,
                                               self.deadline - max(1.0, IMPROVE_RESERVE * settings.time_limit))
        if self.given_up:
            names = ", ".join(ctx.inst.chargers[c].node for c in sorted(self.given_up))
            self.reason = (self.reason + "; " if self.reason else "") + f"could not make station(s) {names} queue-free"
        return ""

    def _widen(self, conflicts: list[tuple[int, set[int]]]) -> None:
        """Contended trucks may also use dominated stations."""
        for _, trucks in conflicts:
            for t_ in trucks:
                if time.perf_counter() >= self.deadline:
                    return
                if t_ not in self.widened:
                    self.widened.add(t_)
                    sp2 = widen(self.ctx, self.by_index[t_], self.mode)
                    if sp2 is not None:
                        self.by_index[t_] = sp2

    def _merge(self, conflicts: list[tuple[int, set[int]]]) -> tuple[set[int], list[tuple[int, set[int]]]]:
        """Small conflicts merge their trucks into exact components (with ordering pairs); the
        others are left for repair."""
        exact: set[int] = set()
        to_repair: list[tuple[int, set[int]]] = []
        comp_of, pairs_of, slotc = self.comp_of, self.pairs_of, self.slot_chargers
        for c, trucks in conflicts:
            comps = {comp_of[t] for t in trucks}
            size = sum(len(self.members_of(cc)) for cc in comps)
            if size <= self.settings.max_exact and not (
                    set().union(*(self.members_of(cc) for cc in comps)) & self.repaired):
                ts = sorted(trucks)
                root = comp_of[ts[0]]
                for t_ in ts[1:]:
                    cj = comp_of[t_]
                    if cj != root:
                        for u_ in self.members_of(cj):
                            comp_of[u_] = root
                        pairs_of.setdefault(root, set()).update(pairs_of.pop(cj, set()))
                        exact.discard(cj)
                        self.comp_res.pop(cj, None)
                for x_ in range(len(ts)):
                    for y_ in range(x_ + 1, len(ts)):
                        for su, cs in slotc(ts[x_]).items():
                            if c in cs:
                                for sv, cs2 in slotc(ts[y_]).items():
                                    if c in cs2:
                                        pairs_of.setdefault(root, set()).add((c, su, sv))
                exact.add(root)
            else:
                to_repair.append((c, trucks))
        return exact, to_repair

    def _solve_exact(self, exact: set[int]) -> str:
        """Solve each exact component with its pairs; an infeasibility reason, or ""."""
        ctx, settings = self.ctx, self.settings
        for comp in sorted(exact):
            mem = [self.by_index[t] for t in self.members_of(comp)]
            model = Model(ctx, mem, sorted(self.pairs_of.get(comp, ())), settings)
            cap_s = max(EXACT_MIN_S, EXACT_SHARE * settings.time_limit)  # an exact component may not eat the budget
            seconds = min(self.deadline - time.perf_counter(), cap_s)
            if seconds < MIN_SOLVE_S:
                self.repaired.update(x.index for x in mem)  # no time: these trucks keep their routes
                continue
            r = model.solve(seconds)
            self.n_solves += 1
            if r.status == "infeasible":
                ids = ", ".join(ctx.inst.trucks[x.index].id for x in mem)
                return f"trucks {ids}: the station port capacities cannot be met within the horizon / max durations"
            if r.status == "time_limit":
                self.repaired.update(x.index for x in mem)  # too hard: these trucks will be repaired instead
                continue
            for x, ex in zip(mem, model.extract()):
                self.sols[x.index] = ex
                self.comp_res.pop(x.index, None)
            self.comp_res[comp] = r
        return ""

    def _repair(self, to_repair: list[tuple[int, set[int]]]) -> None:
        """Re-plan the truck that starts charging last at each station, around everybody else."""
        ctx, settings, sols = self.ctx, self.settings, self.sols
        for c, _trucks in to_repair:
            cur = dict(station_conflicts(ctx, sols))
            if c not in cur:
                continue
            self.repairs_at[c] = self.repairs_at.get(c, 0) + 1
            if self.repairs_at[c] > REPAIR_CAP:  # one-by-one repairs cycle: re-plan all in order, once
                if not self.reprioritised:
                    self.reprioritised = True
                    self.n_repairs += replan_in_order(ctx, self.by_index, sols, settings, self.deadline, self.repaired,
                                                     self.dp)
                else:
                    self.given_up.add(c)
                break
            starts = {t: max(S for cc, S, E, _ in sols[t].visits if cc == c) for t in cur[c]}
            if not self._repair_one(starts):
                self.given_up.add(c)

    def _repair_one(self, starts: dict[int, float]) -> bool:
        """The latest starter first, re-planned around the others by the MILP (queue-free, else
        waiting) and the label DP, the DP first under heavy contention; True if one was fixed."""
        for t in sorted(starts, key=lambda t_: -starts[t_]):
            if time.perf_counter() >= self.deadline:
                break
            blocked = blocked_intervals(self.ctx, self.sols, t)
            new = dp_around(self.dp, self.by_index[t], self.sols[t], blocked) if self.heavy else None
            if new is None and self.deadline - time.perf_counter() >= MIN_SOLVE_S:
                # as before the DP: all the time left, the truck's own options (widened by _widen)
                new = milp_around(self.ctx, self.by_index, t, blocked, self.settings, self.deadline,
                                  share=False, wider=False)
                self.n_solves += 1
            if new is None and not self.heavy:
                new = dp_around(self.dp, self.by_index[t], self.sols[t], blocked)
            if new is not None:
                self.sols[t] = new
                self.repaired.add(t)
                self.n_repairs += 1
                return True
        return False
