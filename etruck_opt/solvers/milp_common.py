"""The routing–charging MILP shared by the sequential and the flexible planner (Pyomo + HiGHS).

Model (per truck; stops = start, deliveries, end or a virtual sink):
  * Arcs p → q between stops: every consecutive pair (sequential order) or every pair (flexible).
    An arc is driven by one *option*: direct, or through 1..K chargers (K = max_chargers_per_leg).
    Options are screened without loss for identical curves: a single charger c is dropped when
    another one with the same curve has no larger detour time, no larger energy to reach it and
    no larger energy from it to q (arrive fuller, charge a sub-interval, arrive as full); a pair
    is dropped when a single charger or another pair dominates it the same way. Trucks that meet
    a full station in the port-capacity loop also get the 3 fastest dominated detours.
  * Two energy chains: nominal N (trips take their matrix energy; the plan follower charges to a
    target level, so charging times are measured from the nominal arrival level) and conservative
    B (every trip costs α·e, a gain e < 0 counts e/α; every arrival keeps B ≥ b_min + ε so the
    simulator's check α·e < b − b_min holds, and a delivery that is not the last keeps enough to
    reach a charger when the instance has `require_reachable_charger`). Both chains restart at
    each charge's target level y ≥ N_arrival. With α ≥ the energy-noise clip (1.2) the plan
    cannot run out of energy under any realisation; with α = 1 the two chains coincide.
  * Charging: time T(y) − T(N_in) with T(b), the hours from empty, a PWL from `pwl.py` (exact for
    piecewise-linear and linear curves; CCCV within 0.25 % of capacity, energy-equivalent, well
    below the 0.5 % allowed). T(N_in) must be exact from below (the objective wants it large) and
    T(y) from above (it wants it small): with the incremental formulation a binary is needed only
    between concave runs (arrival) / convex runs (target) — for piecewise-linear concave curves
    (E-VRP-NL) none for the target and segments − 1 for the arrival; plus the valid cut
    T(y) − T(N_in) ≥ (fastest rate)·(y − N_in).
  * Times: drive + wait + charge + unload; objective Σ trucks' finish times (= the simulator's
    total_time_h; the finish is also stated as the sum of all durations, which makes the LP
    strong); `max_duration_h` and the horizon `max_time_h` bound each finish.
  * Two formulations of the option choice: aggregated (slot variables shared by the options,
    big-M arrivals, MTZ-style time propagation) and per-option (every option has its own copies
    of departure energies and time, arrivals are sums over options: the convex hull of each
    disjunction, subtours excluded by the arrival-time flow). Sequential trucks use the
    aggregated one; flexible trucks the per-option one first and, if it has not proven
    optimality within 30 % of the time, the aggregated one warm-started from the best route —
    each has instances where the other is slow (E-VRP-NL measurements in the benchmark note).
  * Flexible: in/out degree 1, DFJ subtour cuts over all subsets of ≤ 8 deliveries (else sizes
    2 and 3, plus the violated ones separated exactly on the LP relaxation before the MIP —
    `milp_cuts.dfj_rounds`, ≤ 15 % of the time), at least k_min charger stops (the stop-by-stop
    energy bound and, for > 8 deliveries, the minimum-α-energy tour bound of
    `milp_cuts.min_charges_tour`; with k_min ≥ 1 also ⌈k_min / K⌉ legs with a charger, else the
    LP takes half of a two-stop detour), and an incumbent from a visiting order: for > 8
    deliveries that must charge the OR-Tools planner's (`milp_flexible.order_hints`, ≤ 4 s),
    else nearest neighbour + 2-opt/or-opt. Measured on California 1T20S seed 0 (30 s, 1 thread,
    mip_gap 1 %): before, incumbent 71.49 / bound 26.88 (gap 62 %); root LP 26.2 → 32.7 with the
    separated rows, → 35.8 with k_min = 1, → 37.3 with the legs cut; after 30 s incumbent 51.63 /
    bound 37.53 (gap 27 %): the chargers lie far from the deliveries and every delivery keeps a
    110–180 kWh reserve, but the LP spreads the detours thin over fractional charger options.
  * Flexible trucks that start away from a charger are therefore also solved by charge classes
    in the *segment* formulation (`milp_segments`, `milp_classes`: the route cut at its charges,
    one knapsack per segment; one model per number of charges, the incumbent as cutoff): alone
    when they must charge (k_min ≥ 1) and have more than 8 deliveries, else in a two-step
    portfolio with this arc model (`_solve_single`). California 1T20S: 6 of 10 within 1 % in
    30 s (before 4), median gap 0.99 % (3.36 %), median 22.6 s; E-VRP-NL flexible routes:
    127/127 optimal, median 0.69 s (1.16 s), max 20.3 s (26.6 s).
  * Discrete durations (flag): each charge is one of decision.charge_durations_h; the battery
    reaches Φ(T(N_in) + h) at most and the charging time counts min(h, T(cap) − T(N_in)), like
    the simulator (which stops at 100 %).
  * Fleet port capacity: trucks are first solved independently (a valid lower bound); then, while
    some station has more overlapping charging intervals than ports: if the trucks involved are
    at most `max_exact` (6) they are merged into one component and, for every pair of their
    charging slots that may use that station, an ordering binary (FCFS: the first to arrive
    charges first) and, for P ≥ 2 ports, "still charging when the other starts" binaries with
    at most P − 1 per start are added, waits being variables; larger conflicts are repaired: the
    truck that starts charging last is re-planned around every other truck's visits (no queue,
    else waiting behind the trucks already there). With more than 2·max_exact trucks in the first
    round's conflicts the whole fleet is re-planned that way in the order of the first charges
    (`milp_ports._prioritised`); one-truck repairs of a station that repeat more than REPAIR_CAP times (they
    can cycle) trigger that once more, then the station is given up. A charger passed without
    charging still takes a port for an instant (the simulator queues the truck): other trucks'
    such visits block PORT_SEP = 1e-4 h, and a re-planned visit before a blocked interval ends
    PORT_SEP before it (a tie at one instant used to leave stations over capacity: California
    100T3S seed 0 then cycled in one-truck repairs to the 120 s limit with one station over
    capacity; now queue-free after one round in 56 s, 3.8 % above the decoupled bound). The loop
    ends when no station is over capacity: the plan is queue-free in its own timing (nominal; its
    waits are planned FCFS waits), so executing it with noise off reproduces it exactly. Time left
    (up to 97 % of the limit) goes to `milp_ports._improve`: every repaired truck, largest excess over its own
    bound first, is re-planned around all the others and keeps the new plan if it finishes
    earlier (100T3S seed 0: 3.84 % → 3.65 % in 100 s). The port helpers live in `milp_ports`.
"""
from __future__ import annotations

import logging
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..instance import Instance
from .pwl import DEFAULT_TOL_FRAC, PWL, curve_pwl

FULL_DFJ = 8  # flexible trucks with at most this many deliveries get every subtour cut
PORT_SEP = 1e-4  # h: a re-planned visit before a blocked interval ends this much before it starts
DFJ_SHARE = 0.15  # at most this share of a solve separates subtour rows on the LP (larger trucks)
EPS_KWH = 1e-5  # arrival energies stay this much above b_min (the simulator's check is strict)
INF = math.inf


def _stderr_logger() -> logging.Logger:
    log = logging.getLogger("etruck_opt.highs")
    if not log.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(h)
        log.propagate = False
    log.setLevel(logging.INFO)
    return log


# ====================================================================== data

@dataclass(frozen=True)
class Option:
    chargers: tuple[int, ...]  # charger indices, in visiting order
    e: tuple[float, ...]  # α-scaled energies of the m + 1 hops
    t: tuple[float, ...]  # travel times of the hops
    null: bool = False  # arc into the virtual sink (no trip)
    en: tuple[float, ...] = ()  # nominal energies of the hops (e when empty)

    @property
    def e_nom(self) -> tuple[float, ...]:
        return self.en or self.e

    @property
    def m(self) -> int:
        return len(self.chargers)


@dataclass
class Stop:
    node: int  # network index (-1: virtual sink)
    kind: str  # start | delivery | end | sink
    unload: float = 0.0
    mask_lb: float = 0.0  # extra energy on arrival (reachable-charger rule), any order
    mask_lb_last: float | None = None  # flexible: the (smaller) requirement when it is the last delivery


@dataclass
class TruckSpec:
    index: int  # truck index in the instance
    stops: list[Stop]
    arcs: dict[int, list[tuple[int, list[Option]]]]
    terminal: int  # stop whose completion is the truck's finish
    flexible: bool
    cap: float
    bmin: float
    b0: float
    t0: float = 0.0
    max_finish: float | None = None
    horizon: float = 200.0
    start_charger: int = -1  # re-planning: the truck holds a port at its start and may charge first
    blocked: dict[int, list[tuple[float, float]]] = field(default_factory=dict)  # charger → no free port
    wait_ok: bool = False  # with `blocked`: may wait for a port (else charge only in free windows)
    empty: bool = False  # nothing to do
    k_min_tour: int | None = None  # cache of milp_cuts.min_charges_tour (flexible, > FULL_DFJ deliveries)


@dataclass
class Settings:
    K: int = 2
    discrete: bool = False
    port_capacity: bool = True
    time_limit: float = 60.0
    mip_gap: float = 1e-4
    threads: int = 1
    seed: int = 0
    verbose: bool = False
    tol_frac: float = DEFAULT_TOL_FRAC
    respect_mask: bool = True
    max_exact: int = 6  # port conflicts among at most this many trucks are solved exactly (else repaired)
    disagg_max_options: int = 1500  # trucks with at most this many arc options get the per-option model
    formulation: str = "auto"  # auto (flexible: segments / per-option model, then aggregated) | agg | disagg | segments


class Ctx:
    """Instance-level matrices for the model: α-scaled energies, times, chargers, curve PWLs."""

    def __init__(self, inst: Instance, settings: Settings):
        self.inst = inst
        self.settings = settings
        net = inst.network
        self.alpha = a = float(inst.decision.alpha)
        e = np.where(np.isnan(net.energy_kwh), np.inf, net.energy_kwh)
        self.e = e
        with np.errstate(invalid="ignore"):
            self.ehat = np.where(e >= 0, a * e, e / a)
        self.tau = np.where(np.isnan(net.time_h), np.inf, net.time_h)
        idx = net.index
        self.cn = np.array([idx[c.node] for c in inst.chargers], dtype=int)
        self.charger_at = {int(v): k for k, v in enumerate(self.cn)}
        self.ports = [c.ports for c in inst.chargers]
        self.curves = [c.curve for c in inst.chargers]
        curve_ids: dict[Any, int] = {}
        self.group = [curve_ids.setdefault(c, len(curve_ids)) for c in self.curves]
        self.group_curve = list(curve_ids)
        if len(self.cn):
            ec = e[:, self.cn].copy()
            ec[self.cn, np.arange(len(self.cn))] = np.inf
            self.mce = ec.min(axis=1)
        else:
            self.mce = np.full(net.n, np.inf)
        u_by = dict(inst.unloading_h_by_node)
        self.unload = [u_by.get(nm, inst.unloading_h) for nm in net.nodes]
        self._pwl: dict[tuple[int, float, float], PWL] = {}

    def pwl(self, g: int, cap: float, bmin: float) -> PWL:
        key = (g, cap, bmin)
        p = self._pwl.get(key)
        if p is None:
            p = self._pwl[key] = curve_pwl(self.group_curve[g], cap, bmin, self.settings.tol_frac)
        return p

    # ------------------------------------------------------------------ options
    def options(self, u: int, v: int, cap: float, bmin: float, K: int, alt: int = 0) -> list[Option]:
        """Non-dominated ways to drive u → v with at most K (≤ 2) charger stops, plus the `alt`
        fastest dominated single-charger detours (useful only when ports are contended)."""
        E, T, cn = self.ehat, self.tau, self.cn
        R = cap - bmin - EPS_KWH
        out: list[Option] = []
        if E[u, v] <= R and np.isfinite(T[u, v]):
            out.append(Option((), (float(E[u, v]),), (float(T[u, v]),), en=(float(self.e[u, v]),)))
        if K < 1 or not len(cn):
            return out
        grp = np.array(self.group)
        ok_node = (cn != u) & (cn != v)
        e1, e2 = E[u, cn], E[cn, v]
        ts = T[u, cn] + T[cn, v]
        ok1 = ok_node & (e1 <= R) & (e2 <= R) & np.isfinite(ts)
        singles = np.flatnonzero(ok1)
        keep1 = []
        for k in singles:
            same = singles[(grp[singles] == grp[k])]
            dom = ((ts[same] <= ts[k]) & (e1[same] <= e1[k]) & (e2[same] <= e2[k])
                   & ((ts[same] < ts[k]) | (e1[same] < e1[k]) | (e2[same] < e2[k])))
            # among exact ties keep the lowest index
            tie = (ts[same] == ts[k]) & (e1[same] == e1[k]) & (e2[same] == e2[k]) & (same < k)
            if not dom.any() and not tie.any():
                keep1.append(int(k))
        extra = [int(k) for k in singles[np.argsort(ts[singles], kind="stable")] if int(k) not in keep1][:alt]
        for k in keep1 + extra:
            c = int(cn[k])
            out.append(Option((k,), (float(e1[k]), float(e2[k])), (float(T[u, c]), float(T[c, v])),
                              en=(float(self.e[u, c]), float(self.e[c, v]))))
        if K < 2:
            return out
        cand = np.flatnonzero(ok_node & (e1 <= R))
        last = np.flatnonzero(ok_node & (e2 <= R))
        if not len(cand) or not len(last):
            return out
        E12 = E[np.ix_(cn[cand], cn[last])]
        T12 = T[np.ix_(cn[cand], cn[last])]
        P1, P2 = np.meshgrid(cand, last, indexing="ij")
        ok2 = (E12 <= R) & (P1 != P2) & np.isfinite(T12)
        if not ok2.any():
            return out
        p1, p2 = P1[ok2], P2[ok2]
        pe1, pe12, pe2 = e1[p1], E12[ok2], e2[p2]
        pt = T[u, cn[p1]] + T12[ok2] + T[cn[p2], v]
        alive = np.ones(len(p1), dtype=bool)
        # dominated by a single charger of the same curve (valid when the middle hop costs ≥ 0)
        if keep1:
            s = np.array(keep1)
            same_g = (grp[p1] == grp[p2])
            for k in s:
                d = (same_g & (grp[p1] == grp[k]) & (pe12 >= 0) & (ts[k] <= pt) & (e1[k] <= pe1) & (e2[k] <= pe2))
                alive &= ~d
        idx = np.flatnonzero(alive)
        keep2 = []
        for j in idx:
            same = idx[(grp[p1[idx]] == grp[p1[j]]) & (grp[p2[idx]] == grp[p2[j]])]
            le = (pt[same] <= pt[j]) & (pe1[same] <= pe1[j]) & (pe12[same] <= pe12[j]) & (pe2[same] <= pe2[j])
            lt = (pt[same] < pt[j]) | (pe1[same] < pe1[j]) | (pe12[same] < pe12[j]) | (pe2[same] < pe2[j])
            if (le & lt).any() or (le & ~lt & (same < j)).any():
                continue
            keep2.append(int(j))
        for j in keep2:
            k1, k2 = int(p1[j]), int(p2[j])
            c1, c2 = int(cn[k1]), int(cn[k2])
            out.append(Option((k1, k2), (float(pe1[j]), float(pe12[j]), float(pe2[j])),
                              (float(T[u, c1]), float(T[c1, c2]), float(T[c2, v])),
                              en=(float(self.e[u, c1]), float(self.e[c1, c2]), float(self.e[c2, v]))))
        return out


# ====================================================================== model

class _Slot:
    __slots__ = ("p", "s", "A", "S", "E", "W", "usec", "groups", "bo", "bi", "ct", "h", "real")

    def __init__(self, p: int, s: int):
        self.p, self.s = p, s
        self.usec: dict[int, Any] = {}
        self.groups: dict[int, tuple] = {}
        self.W = None
        self.h = None


class _TruckVars:
    def __init__(self, spec: TruckSpec):
        self.spec = spec
        self.x: dict[int, list[tuple[int, int, Option, Any]]] = {}
        self.B: dict[int, Any] = {}
        self.A: dict[int, Any] = {}
        self.slots: dict[tuple[int, int], _Slot] = {}
        self.finish: Any = 0.0
        self.start_b: Any = None
        self.start_ct: Any = 0.0


def heuristic_order_arcs(ctx: Ctx, spec: TruckSpec) -> list[tuple[int, int]]:
    """Arcs of a good visiting order for a flexible truck: nearest neighbour by travel time, then
    2-opt and or-opt moves on the (asymmetric) drive time; charging is left to the model."""
    dels = [p for p, s in enumerate(spec.stops) if s.kind == "delivery"]
    term = spec.terminal
    node = [s.node for s in spec.stops]
    T = ctx.tau

    def t(p: int, q: int) -> float:
        if spec.stops[q].kind == "sink":
            return 0.0
        return float(T[node[p], node[q]])

    def length(seq: list[int]) -> float:
        full = [0] + seq + [term]
        return sum(t(a, b) for a, b in zip(full, full[1:]))

    seq, left, cur = [], set(dels), 0
    while left:
        nxt = min(left, key=lambda q: (t(cur, q), q))
        seq.append(nxt)
        left.discard(nxt)
        cur = nxt
    best = length(seq)
    improved = True
    while improved:
        improved = False
        for i in range(len(seq)):
            for j in range(i + 1, len(seq)):
                cand = seq[:i] + seq[i:j + 1][::-1] + seq[j + 1:]
                L = length(cand)
                if L < best - 1e-12:
                    seq, best, improved = cand, L, True
            for j in range(len(seq)):
                if j == i:
                    continue
                cand = seq[:i] + seq[i + 1:]
                cand.insert(j, seq[i])
                L = length(cand)
                if L < best - 1e-12:
                    seq, best, improved = cand, L, True
    full = [0] + seq + [term]
    return list(zip(full, full[1:]))


def _min_charges(spec: TruckSpec) -> int:
    """A lower bound on the number of charger stops of any route of the truck."""
    into: dict[int, float] = {}
    for arcs in spec.arcs.values():
        for q, opts in arcs:
            for o in opts:
                into[q] = min(into.get(q, INF), sum(o.e_nom))
    if spec.flexible:
        need = sum(into.values())
    else:
        need = sum(into.values())
    usable = spec.b0 - spec.bmin
    if spec.start_charger >= 0:
        usable = spec.cap - spec.bmin
    per = spec.cap - spec.bmin
    if need <= usable or per <= 0:
        return 0
    return int(math.ceil((need - usable) / per - 1e-9))


def _n_deliveries(spec: TruckSpec) -> int:
    return sum(1 for s in spec.stops if s.kind == "delivery")


def _tour_k_min(spec: TruckSpec) -> int:
    if spec.k_min_tour is None:
        from .milp_cuts import min_charges_tour

        spec.k_min_tour = min_charges_tour(spec)
    return spec.k_min_tour


def _n_options(spec: TruckSpec) -> int:
    return sum(len(o) for arcs in spec.arcs.values() for _, o in arcs)


def _val(x: Any) -> float:
    import pyomo.environ as pe

    if isinstance(x, (int, float)):
        return float(x)
    v = pe.value(x, exception=False)
    return float(v) if v is not None else 0.0


class _Builder:
    """Pyomo model-building helpers and the HiGHS run, shared by `Model` and the segment model
    (`milp_segments`): needs `self.m` (v: VarList, y: binary VarList, c: ConstraintList) and
    `self.settings`."""

    def var(self, lb: float | None = 0.0, ub: float | None = None):
        v = self.m.v.add()
        v.setlb(lb)
        v.setub(ub)
        return v

    def binary(self):
        return self.m.y.add()

    def add(self, expr) -> None:
        if isinstance(expr, (bool, np.bool_)):  # a constraint between constants
            if not expr:
                self.m.c.add(self.var(1.0, 1.0) <= 0.0)
            return
        self.m.c.add(expr)

    def _pwl(self, b, use, pwl: PWL, kind: str):
        """T(b) as a linear expression; kind 'upper' (exact from below where the objective wants
        it large: b_in) or 'lower' (from above, objective wants it small: b_out). b = β0·use + Σδ."""
        w = pwl.widths
        s = pwl.slopes
        deltas = [self.var(0.0, wk) for wk in w]
        self.add(b == pwl.b[0] * use + sum(deltas))
        runs = pwl.runs("concave" if kind == "upper" else "convex")
        prev_y = None
        for r, run in enumerate(runs):
            if r == 0:
                for k in run:
                    self.add(deltas[k] <= w[k] * use)
                continue
            y = self.binary()
            self.add(y <= (use if prev_y is None else prev_y))
            full_prev = sum(w[k] for k in runs[r - 1])
            self.add(sum(deltas[k] for k in runs[r - 1]) >= full_prev * y)
            for k in run:
                self.add(deltas[k] <= w[k] * y)
            prev_y = y
        return pwl.t[0] * use + sum(sk * d for sk, d in zip(s, deltas))

    def _charge(self, use, pw: PWL, cap: float, lo: float) -> tuple[Any, Any, Any, Any]:
        """One charge at a curve group chosen with weight `use`: arrival level n ∈ [lo, cap] and
        target y ≥ n (both 0 when unused), T(n) exact from below and T(y) from above, and the
        valid row T(y) − T(n) ≥ (fastest rate)·(y − n) that keeps the LP from booking negative
        time. Returns (n, y, T(n), T(y))."""
        n_in, y = self.var(0.0, cap), self.var(0.0, cap)
        self.add(n_in <= cap * use)
        self.add(n_in >= lo * use)
        self.add(y >= n_in)
        self.add(y <= cap * use)
        t_in = self._pwl(n_in, use, pw, "upper")
        t_out = self._pwl(y, use, pw, "lower")
        self.add(t_out - t_in >= min(pw.slopes) * (y - n_in))
        return n_in, y, t_in, t_out

    def _epi_lower(self, y, use, pwl: PWL):
        """τ ≥ T(y) for a convex T (one convex run): the perspective of its pieces, no binaries."""
        tau = self.var(0.0, None)
        for sk, bk, tk in zip(pwl.slopes, pwl.b, pwl.t):
            self.add(tau >= sk * y + (tk - sk * bk) * use)
        return tau

    def _run(self, time_limit: float, warm: bool, fix_to_values: bool = False, cutoff: float | None = None) -> dict:
        """One HiGHS run; `cutoff`: only solutions below it are of interest (HiGHS prunes on it;
        'infeasible' then means none below it)."""
        from pyomo.contrib.appsi.solvers import Highs

        st = self.settings
        solver = getattr(self, "_solver", None)
        if solver is None:
            solver = self._solver = Highs()
            solver.config.mip_gap = st.mip_gap
            solver.config.load_solution = False
            solver.config.stream_solver = False
            if st.verbose:
                solver.config.solver_output_logger = _stderr_logger()
                solver.config.log_level = logging.INFO
            solver.highs_options = {"threads": int(st.threads), "random_seed": int(st.seed),
                                    "mip_feasibility_tolerance": 1e-8, "primal_feasibility_tolerance": 1e-8}
        solver.config.time_limit = max(0.05, float(time_limit))
        solver.config.warmstart = bool(warm)
        solver.highs_options["objective_bound"] = float(cutoff) if cutoff is not None else math.inf
        t0 = time.perf_counter()
        res = solver.solve(self.m)
        runtime = time.perf_counter() - t0
        tc = str(res.termination_condition).rsplit(".", 1)[-1]
        obj = res.best_feasible_objective
        bound = res.best_objective_bound
        has = obj is not None and math.isfinite(obj)
        if has:
            res.solution_loader.load_vars()
        if tc == "optimal":
            status = "optimal"
        elif tc in ("infeasible", "infeasibleOrUnbounded"):
            status = "infeasible"
        elif has:
            status = "feasible"
        else:
            status = "time_limit"
        if bound is None or not math.isfinite(bound):
            bound = obj if status == "optimal" else None
        return {"status": status, "objective": obj if has else None, "bound": bound, "runtime": runtime,
                "termination": tc}


class Model(_Builder):
    """One Pyomo model over a set of trucks plus port-coupling pairs."""

    def __init__(self, ctx: Ctx, specs: list[TruckSpec], pairs: list[tuple], settings: Settings,
                 relax_duration: bool = False):
        import pyomo.environ as pe

        self.pe = pe
        self.ctx, self.specs, self.settings = ctx, specs, settings
        m = self.m = pe.ConcreteModel()
        m.v = pe.VarList()
        m.y = pe.VarList(domain=pe.Binary)
        m.c = pe.ConstraintList()
        self.relax_duration = relax_duration
        self.coupled_slots = {(u[0], u[1], u[2]) for pr in pairs for u in (pr[1], pr[2])}
        self.y_ofs: list[tuple[TruckSpec, dict]] = []  # flexible trucks' arc variables (DFJ rows)
        self.dfj_done, self.dfj = False, None
        self.tv: list[_TruckVars] = [self._build_truck(s) for s in specs]
        self._pairs(pairs)
        m.obj = pe.Objective(expr=sum(t.finish for t in self.tv), sense=pe.minimize)

    def _use_disagg(self, spec: TruckSpec) -> bool:
        f = self.settings.formulation
        if f in ("agg", "disagg"):
            return f == "disagg"
        return spec.flexible and _n_options(spec) <= self.settings.disagg_max_options

    def _build_truck(self, spec: TruckSpec) -> _TruckVars:
        """One truck's variables and rows, in the per-option or the aggregated formulation."""
        tv = _TruckVars(spec)
        if spec.empty:
            tv.finish = spec.t0
            return tv
        build = self._truck_disagg if self._use_disagg(spec) else self._truck
        return build(spec, tv, *self._stop_vars(spec, tv))

    def _stop_vars(self, spec: TruckSpec, tv: _TruckVars) -> tuple[bool, float, float, dict, Any]:
        """The per-stop variables both formulations share: arrival times A and conservative
        levels B on tv, nominal levels N (the same as B when α = 1), the start's own charge when
        the truck stands at a charger. Returns (dual, energy margin, time big-M, N, the fixed
        durations: start charge + unloading)."""
        ctx, st = self.ctx, self.settings
        cap, bmin = spec.cap, spec.bmin
        dual = ctx.alpha != 1.0
        margin = EPS_KWH
        if st.discrete:
            margin += max((ctx.pwl(g, cap, bmin).error_kwh for g in range(len(ctx.group_curve))), default=0.0)
        maxdrive = max((sum(o.t) for arcs in spec.arcs.values() for _, opts in arcs for o in opts), default=0.0)
        Mt = spec.horizon + maxdrive + 1.0
        N: dict[int, Any] = {}
        for p, stop in enumerate(spec.stops):
            if p == 0:
                tv.A[0] = spec.t0
                if spec.start_charger >= 0 and spec.b0 < cap - 1e-9:
                    g = ctx.group[spec.start_charger]
                    pw = ctx.pwl(g, cap, bmin)
                    bs = self.var(spec.b0, cap)
                    tv.start_b = bs
                    tv.start_ct = self._pwl(bs, 1.0, pw, "lower") - pw(max(spec.b0, pw.b[0]))
                    tv.B[0] = N[0] = bs
                else:
                    tv.B[0] = N[0] = spec.b0
            else:
                lb = bmin + margin + (stop.mask_lb if stop.mask_lb_last is None else stop.mask_lb_last)
                tv.B[p] = self.var(min(lb, cap), cap)
                N[p] = self.var(bmin + margin, cap) if dual else tv.B[p]
                tv.A[p] = self.var(spec.t0, Mt)
        dur = tv.start_ct + sum(stp.unload for stp in spec.stops[1:] if stp.kind == "delivery")
        return dual, margin, Mt, N, dur

    # ------------------------------------------------------------------ one truck
    def _truck(self, spec: TruckSpec, tv: _TruckVars, dual: bool, margin: float, Mt: float, N: dict,
               dur: Any) -> _TruckVars:
        """Two energy chains: nominal N (what the truck holds when trips take their matrix energy;
        charging times are measured on it, as the plan follower charges to a target level) and
        conservative B (α-scaled trips; safety). Both restart at each charge's target level."""
        ctx, st = self.ctx, self.settings
        K = st.K
        cap, bmin = spec.cap, spec.bmin
        # arcs and slots
        used_e, charged = 0.0, 0.0
        in_y: dict[int, list] = {}
        y_of: dict[tuple[int, int], Any] = {}
        for p, arcs in spec.arcs.items():
            xs = []
            n_opts = sum(len(o) for _, o in arcs)
            for q, opts in arcs:
                for oi, o in enumerate(opts):
                    x = 1.0 if n_opts == 1 else self.binary()
                    xs.append((q, oi, o, x))
            tv.x[p] = xs
            dur = dur + sum(sum(o.t) * x for _, _, o, x in xs)
            used_e = used_e + sum(sum(o.e_nom) * x for _, _, o, x in xs)
            if n_opts > 1:
                self.add(sum(x for *_, x in xs) == 1)
            dep_t = tv.A[p] + spec.stops[p].unload + (tv.start_ct if p == 0 else 0.0)
            prev_n, prev_a, prev_t = N[p], tv.B[p], dep_t
            for s in range(1, K + 1):
                hop_n, hop_a, hop_t, virt = 0.0, 0.0, 0.0, 0.0
                use_g: dict[int, Any] = {}
                usec: dict[int, Any] = {}
                any_real = False
                for q, oi, o, x in xs:
                    j = s - (K - o.m)
                    if j < 1:
                        virt = virt + x
                        continue
                    any_real = True
                    hop_n = hop_n + o.e_nom[j - 1] * x
                    hop_a = hop_a + o.e[j - 1] * x
                    hop_t = hop_t + o.t[j - 1] * x
                    c = o.chargers[j - 1]
                    g = ctx.group[c]
                    use_g[g] = use_g.get(g, 0.0) + x
                    usec[c] = usec.get(c, 0.0) + x
                if not any_real:
                    continue
                sl = _Slot(p, s)
                sl.usec = usec
                has_virt = not isinstance(virt, float) or virt != 0.0
                nv = self.var(0.0, cap if has_virt else 0.0)
                if has_virt:
                    self.add(nv <= cap * virt)
                av = nv
                if dual:
                    av = self.var(0.0, cap if has_virt else 0.0)
                    if has_virt:
                        self.add(av <= cap * virt)
                        self.add(av <= prev_a)
                n_in_tot, y_tot, ct = nv, 0.0, 0.0
                tin_all, tfull_all = 0.0, 0.0
                for g, use in use_g.items():
                    pw = ctx.pwl(g, cap, bmin)
                    n_in, y, t_in, t_out = self._charge(use, pw, cap, bmin + margin)
                    sl.groups[g] = (n_in, y)
                    n_in_tot, y_tot = n_in_tot + n_in, y_tot + y
                    ct = ct + (t_out - t_in)
                    tin_all = tin_all + t_in
                    tfull_all = tfull_all + pw.t[-1] * use
                self.add(n_in_tot <= prev_n - hop_n)
                if dual:  # the conservative level before the hop must cover it
                    self.add(prev_a - hop_a >= (bmin + margin) * sum(use_g.values()))
                if st.discrete:
                    real = sum(use_g.values())
                    durs = self.ctx.inst.decision.charge_durations_h
                    hmax = max(durs)
                    zs = [self.binary() for _ in durs]
                    self.add(sum(zs) <= real)
                    h = sum(d * z for d, z in zip(durs, zs))
                    self.add(ct <= h)  # T(y) − T(n_in) ≤ h: y ≤ Φ(T(n_in) + h)
                    full = self.binary()
                    self.add(full <= real)
                    ctv = self.var(0.0, hmax)
                    self.add(ctv >= h - hmax * full)
                    self.add(ctv >= tfull_all - tin_all - (hmax + 50.0) * (1 - full))
                    self.add(tfull_all - tin_all <= h + (hmax + 50.0) * (1 - full))
                    sl.h = (zs, durs)
                    ct = ctv
                sl.A = prev_t + hop_t
                if st.port_capacity and (spec.index, p, s) in self.coupled_slots or (spec.blocked and spec.wait_ok):
                    sl.W = self.var(0.0, Mt)
                    sl.S = sl.A + sl.W
                else:
                    sl.S = sl.A
                sl.E = sl.S + ct
                n_out = nv + y_tot
                sl.ct, sl.bi, sl.bo = ct, n_in_tot, n_out
                dur = dur + ct + (sl.W if sl.W is not None else 0.0)
                charged = charged + (y_tot - (n_in_tot - nv))
                tv.slots[(p, s)] = sl
                prev_n, prev_a, prev_t = n_out, (av + y_tot) if dual else n_out, sl.E
                if spec.blocked:
                    self._blocked(spec, sl, Mt)
            # arrivals at the successors
            by_q: dict[int, list] = {}
            for q, oi, o, x in xs:
                by_q.setdefault(q, []).append((o, x))
            single = len(by_q) == 1
            for q, ox in by_q.items():
                fn = sum(o.e_nom[o.m] * x for o, x in ox)
                fa = sum(o.e[o.m] * x for o, x in ox)
                ft = sum(o.t[o.m] * x for o, x in ox)
                y = sum(x for _, x in ox)
                if spec.flexible and len(ox) > 1:
                    yv = self.var(0.0, 1.0)
                    self.add(yv == y)
                    y = yv
                y_of[(p, q)] = y
                in_y.setdefault(q, []).append(y)
                if single:
                    self.add(tv.B[q] <= prev_a - fa)
                    if dual:
                        self.add(N[q] <= prev_n - fn)
                    self.add(tv.A[q] == prev_t + ft)
                else:
                    self.add(tv.B[q] <= prev_a - fa + cap * (1 - y))
                    if dual:
                        self.add(N[q] <= prev_n - fn + cap * (1 - y))
                    self.add(tv.A[q] >= prev_t + ft - Mt * (1 - y))
        self._close(spec, tv, N, in_y, y_of, dur, charged, used_e, margin)
        return tv

    def _truck_disagg(self, spec: TruckSpec, tv: _TruckVars, dual: bool, margin: float, Mt: float, N: dict,
                      dur: Any) -> _TruckVars:
        """Per-option formulation: every arc option has its own copies of the departure energies and
        time and its own charging variables (each ≤ bound × its binary), and a stop's arrival is
        the sum over the options that lead there. This is the convex hull of each option
        disjunction (no big-M): the LP cannot blend a direct trip with a charging detour, and the
        arrival-time flow eliminates subtours without MTZ big-Ms. Same variables at slot level
        (sums over options) for the port coupling and the extraction."""
        ctx, st = self.ctx, self.settings
        K = st.K
        cap, bmin = spec.cap, spec.bmin
        used_e, charged = 0.0, 0.0
        arr_n: dict[int, list] = {}
        arr_a: dict[int, list] = {}
        arr_t: dict[int, list] = {}
        y_of: dict[tuple[int, int], Any] = {}
        in_y: dict[int, list] = {}
        durs = ctx.inst.decision.charge_durations_h
        for p, arcs in spec.arcs.items():
            xs = []
            n_opts = sum(len(o) for _, o in arcs)
            for q, opts in arcs:
                for oi, o in enumerate(opts):
                    xs.append((q, oi, o, 1.0 if n_opts == 1 else self.binary()))
            tv.x[p] = xs
            if n_opts > 1:
                self.add(sum(x for *_, x in xs) == 1)
            dep_t = tv.A[p] + spec.stops[p].unload + (tv.start_ct if p == 0 else 0.0)
            slot_parts: dict[int, dict] = {}
            dn_all, da_all, dt_all = [], [], []
            for q, oi, o, x in xs:
                dur = dur + sum(o.t) * x
                used_e = used_e + sum(o.e_nom) * x
                if n_opts == 1:
                    dn, da, dt = N[p], tv.B[p], dep_t
                else:
                    dn = self.var(0.0, cap)
                    self.add(dn <= cap * x)
                    dn_all.append(dn)
                    if dual:
                        da = self.var(0.0, cap)
                        self.add(da <= cap * x)
                        da_all.append(da)
                    else:
                        da = dn
                    dt = self.var(0.0, Mt)
                    self.add(dt <= Mt * x)
                    dt_all.append(dt)
                prev_n, prev_a, prev_t = dn, da, dt
                for j, c in enumerate(o.chargers):
                    s_ = K - o.m + j + 1
                    g = ctx.group[c]
                    pw = ctx.pwl(g, cap, bmin)
                    n_in = self.var(0.0, cap)
                    yv = self.var(0.0, cap)
                    self.add(n_in <= prev_n - o.e_nom[j] * x)
                    if dual:
                        self.add(prev_a - o.e[j] * x >= (bmin + margin) * x)
                    self.add(n_in >= (bmin + margin) * x)
                    self.add(yv >= n_in)
                    self.add(yv <= cap * x)
                    t_in = self._pwl(n_in, x, pw, "upper")
                    t_out = self._epi_lower(yv, x, pw) if len(pw.runs("convex")) == 1 else self._pwl(yv, x, pw, "lower")
                    self.add(t_out - t_in >= min(pw.slopes) * (yv - n_in))
                    ct = t_out - t_in
                    zs = None
                    if st.discrete:
                        hmax = max(durs)
                        zs = [self.binary() for _ in durs]
                        self.add(sum(zs) <= x)
                        h = sum(d * z for d, z in zip(durs, zs))
                        self.add(ct <= h)
                        full = self.binary()
                        self.add(full <= x)
                        ctv = self.var(0.0, hmax)
                        self.add(ctv >= h - hmax * full)
                        self.add(ctv >= pw.t[-1] * x - t_in - (hmax + 50.0) * (1 - full))
                        self.add(pw.t[-1] * x - t_in <= h + (hmax + 50.0) * (1 - full))
                        ct = ctv
                    A_ = prev_t + o.t[j] * x
                    W = None
                    if st.port_capacity and (spec.index, p, s_) in self.coupled_slots or (spec.blocked and spec.wait_ok):
                        W = self.var(0.0, Mt)
                        self.add(W <= Mt * x)
                    S_ = A_ + (W if W is not None else 0.0)
                    E_ = S_ + ct
                    dur = dur + ct + (W if W is not None else 0.0)
                    charged = charged + (yv - n_in)
                    part = slot_parts.setdefault(s_, {"A": [], "S": [], "E": [], "W": [], "bo": [], "bi": [],
                                                      "usec": {}, "zs": [], "ct": []})
                    part["A"].append(A_)
                    part["S"].append(S_)
                    part["E"].append(E_)
                    part["bo"].append(yv)
                    part["bi"].append(n_in)
                    part["ct"].append(ct)
                    if W is not None:
                        part["W"].append(W)
                    part["usec"][c] = part["usec"].get(c, 0.0) + x
                    if zs is not None:
                        part["zs"].append(zs)
                    prev_n, prev_a, prev_t = yv, yv, E_
                arr_n.setdefault(q, []).append(prev_n - o.e_nom[o.m] * x)
                arr_a.setdefault(q, []).append(prev_a - o.e[o.m] * x)
                arr_t.setdefault(q, []).append(prev_t + o.t[o.m] * x)
            if n_opts > 1:
                self.add(sum(dn_all) == N[p])
                if dual:
                    self.add(sum(da_all) == tv.B[p])
                self.add(sum(dt_all) == dep_t)
            for s_, part in slot_parts.items():
                sl = _Slot(p, s_)
                sl.usec = part["usec"]
                sl.A, sl.S, sl.E = sum(part["A"]), sum(part["S"]), sum(part["E"])
                sl.W = sum(part["W"]) if part["W"] else None
                sl.bo, sl.bi, sl.ct = sum(part["bo"]), sum(part["bi"]), sum(part["ct"])
                if part["zs"]:
                    sl.h = ([sum(z[d] for z in part["zs"]) for d in range(len(durs))], durs)
                tv.slots[(p, s_)] = sl
                if spec.blocked:
                    self._blocked(spec, sl, Mt)
            for q in {q for q, *_ in xs}:
                y = sum(x for qq, _, _, x in xs if qq == q)
                if spec.flexible and not isinstance(y, float) and sum(1 for qq, *_ in xs if qq == q) > 1:
                    yv_ = self.var(0.0, 1.0)
                    self.add(yv_ == y)
                    y = yv_
                y_of[(p, q)] = y
                in_y.setdefault(q, []).append(y)
        for q in arr_t:
            self.add(N[q] <= sum(arr_n[q]))
            if dual:
                self.add(tv.B[q] <= sum(arr_a[q]))
            self.add(tv.A[q] == sum(arr_t[q]))
        self._close(spec, tv, N, in_y, y_of, dur, charged, used_e, margin)
        return tv

    def _close(self, spec: TruckSpec, tv: _TruckVars, N: dict, in_y: dict, y_of: dict, dur: Any, charged: Any,
               used_e: Any, margin: float) -> None:
        """What both formulations end with: flexible degree and subtour rows, the last delivery's
        smaller reachable-charger reserve, the charger-stop counts, the finish as the sum of all
        durations (valid, and it makes the LP strong), the nominal energy balance and the limits."""
        bmin = spec.bmin
        if spec.flexible:
            for q, ys in in_y.items():
                if len(ys) > 1 or not isinstance(ys[0], float):
                    self.add(sum(ys) == 1)
            self._subtours(spec, y_of)
            # the reachable-charger rule: the last delivery may need less
            for p, stop in enumerate(spec.stops):
                if p and stop.mask_lb_last is not None and stop.mask_lb > stop.mask_lb_last:
                    y_last = sum(y for (pp, q), y in y_of.items() if pp == p and spec.stops[q].kind in ("end", "sink"))
                    self.add(tv.B[p] >= bmin + margin + stop.mask_lb - (stop.mask_lb - stop.mask_lb_last) * y_last)
        # at least k_min charger stops: the nominal energy of any route (each stop entered once by
        # its cheapest option) minus what the battery holds, over what one charge can add
        k_min = self._k_min(spec)
        if k_min > 0:
            self.add(sum(o.m * x for xs in tv.x.values() for _, _, o, x in xs) >= k_min)
            # and at least ⌈k_min / K⌉ legs with a charger (else the LP takes half a 2-stop detour)
            self.add(sum(x for xs in tv.x.values() for _, _, o, x in xs if o.m) >= math.ceil(k_min / max(1, self.settings.K)))
        term = spec.terminal
        tv.finish = tv.A[term] + spec.stops[term].unload
        self.add(tv.finish == spec.t0 + dur)
        self.add(N[0] + charged - used_e >= bmin + margin)
        limit = spec.max_finish if (spec.max_finish is not None and not self.relax_duration) else None
        limit = min(limit, spec.horizon) if limit is not None else spec.horizon
        self.add(tv.finish <= limit)

    def _k_min(self, spec: TruckSpec) -> int:
        """At least this many charger stops: the stop-by-stop bound of `_min_charges`, and for
        large flexible trucks the minimum-energy tour bound of `milp_cuts.min_charges_tour`."""
        k = _min_charges(spec)
        if spec.flexible and _n_deliveries(spec) > FULL_DFJ:
            k = max(k, _tour_k_min(spec))
        return k

    def _subtours(self, spec: TruckSpec, y_of: dict) -> None:
        """DFJ subtour cuts Σ_{p,q∈S} y_pq ≤ |S| − 1 over sets S of deliveries: all of them for up
        to FULL_DFJ deliveries (the LP is then the Held–Karp-like bound), else those with |S| ≤ 3."""
        from itertools import combinations

        dels = [p for p, s in enumerate(spec.stops) if s.kind == "delivery"]
        n = len(dels)
        kmax = n if n <= FULL_DFJ else 3
        self.y_ofs.append((spec, y_of))
        for k in range(2, kmax + 1):
            for S in combinations(dels, k):
                terms = [y_of[(p, q)] for p in S for q in S if p != q and (p, q) in y_of]
                if len(terms) > k - 1:
                    self.add(sum(terms) <= k - 1)

    def _blocked(self, spec: TruckSpec, sl: _Slot, M: float) -> None:
        for c, use in sl.usec.items():
            for a, b in spec.blocked.get(c, ()):
                beta = self.binary()
                # before the block, strictly (PORT_SEP): a zero-length visit (passing a charger
                # without charging still takes a port) must not coincide with its start
                self.add(sl.E <= a - PORT_SEP + M * (1 - beta) + M * (1 - use))
                self.add(sl.S >= b - M * beta - M * (1 - use))
                if spec.wait_ok:  # wait only behind trucks already there (FCFS)
                    self.add(sl.A >= a - M * beta - M * (1 - use))

    # ------------------------------------------------------------------ coupling
    def _pairs(self, pairs: list[tuple]) -> None:
        if not pairs:
            return
        pos = {s.index: k for k, s in enumerate(self.specs)}
        count: dict[tuple, list] = {}
        for c, u, v in pairs:
            su = self.tv[pos[u[0]]].slots.get((u[1], u[2]))
            sv = self.tv[pos[v[0]]].slots.get((v[1], v[2]))
            if su is None or sv is None or c not in su.usec or c not in sv.usec:
                continue
            M = max(self.specs[pos[u[0]]].horizon, self.specs[pos[v[0]]].horizon) + 50.0
            slack = 2 - su.usec[c] - sv.usec[c]
            f = self.binary()
            P = self.ctx.ports[c]
            if P == 1:
                self.add(su.E <= sv.S + M * (1 - f) + M * slack)
                self.add(sv.E <= su.S + M * f + M * slack)
            else:
                zu, zv = self.binary(), self.binary()
                self.add(su.E <= sv.S + M * (1 - f) + M * slack + M * zu)
                self.add(sv.E <= su.S + M * f + M * slack + M * zv)
                self.add(su.S <= sv.S + M * (1 - f) + M * slack)
                self.add(sv.S <= su.S + M * f + M * slack)
                count.setdefault((c, v), []).append(zu)
                count.setdefault((c, u), []).append(zv)
            self.add(su.A <= sv.A + M * (1 - f) + M * slack)
            self.add(sv.A <= su.A + M * f + M * slack)
        for (c, _), zs in count.items():
            self.add(sum(zs) <= self.ctx.ports[c] - 1)

    # ------------------------------------------------------------------ solve
    def solve(self, time_limit: float, hints: dict[int, list] | None = None) -> dict:
        """Solve; flexible trucks first get an incumbent from a visiting order (`hints`: truck →
        arcs, else a heuristic order) with the other arcs switched off, which then warm-starts
        the full model."""
        t_end = time.perf_counter() + time_limit
        warm = None
        big = [(sp, y) for sp, y in self.y_ofs if _n_deliveries(sp) > FULL_DFJ]
        if big and not self.dfj_done:  # subtour rows the static ones miss, from the LP relaxation
            from .milp_cuts import dfj_rounds

            self.dfj_done = True
            self.dfj = dfj_rounds(self, big, DFJ_SHARE * time_limit)
        if any(tv.spec.flexible and len(tv.x) > 2 for tv in self.tv):
            r0 = self.solve_order(hints, max(0.05, min(time_limit * 0.2, t_end - time.perf_counter())))
            if r0["status"] in ("optimal", "feasible"):
                warm = r0
        r = self._run(max(0.05, t_end - time.perf_counter()), warm=warm is not None)
        if warm is not None and (r["objective"] is None or r["objective"] > warm["objective"] + 1e-9):
            # the warm start was not accepted and nothing better was found in time: keep it
            r0v = {"status": "feasible", "objective": warm["objective"], "bound": r["bound"],
                   "runtime": r["runtime"] + warm["runtime"], "termination": r["termination"]}
            if r["objective"] is None:
                self._run(max(0.05, t_end - time.perf_counter()), warm=True, fix_to_values=True)
            return r0v
        if warm is not None:
            r["runtime"] += warm["runtime"]
        return r

    def solve_order(self, hints: dict[int, list] | None, time_limit: float) -> dict:
        """The model with each flexible truck held to one visiting order (`hints`: truck → arcs,
        else the nearest-neighbour order): its other arcs are switched off for this solve only.
        The result is a feasible route of the full model (the bound is only the restricted one's)."""
        keep = {}
        for tv in self.tv:
            if tv.spec.flexible:
                hint = (hints or {}).get(tv.spec.index)
                keep[tv.spec.index] = set(hint) if hint else set(heuristic_order_arcs(self.ctx, tv.spec))
        return self.solve_restricted(lambda i, p, q, o: i not in keep or (p, q) in keep[i], time_limit)

    def solve_restricted(self, allow, time_limit: float, cutoff: float | None = None) -> dict:
        """The model with only the arc options `allow(truck index, p, q, option)` of its flexible
        trucks, for this solve only (an arc that is a truck's only option stays): a feasible route
        of the full model when one is found, and the bound of the restricted model."""
        off = []
        for tv in self.tv:
            if not tv.spec.flexible:
                continue
            for p, xs in tv.x.items():
                for q, _, o, x in xs:
                    if not allow(tv.spec.index, p, q, o) and not isinstance(x, float) and x.ub != 0:
                        off.append(x)
                        x.setub(0)
        try:
            return self._run(time_limit, warm=False, cutoff=cutoff)
        finally:
            for x in off:
                x.setub(1)

    # ------------------------------------------------------------------ solution
    def extract(self) -> list[dict]:
        """Per truck: the chosen route as a list of legs, and the slot schedule (model times)."""
        out = []
        for tv in self.tv:
            spec = tv.spec
            legs, visits = [], []
            start_target = _val(tv.start_b) if tv.start_b is not None else None
            p = 0
            seen = set()
            while p in spec.arcs and p not in seen:
                seen.add(p)
                xs = tv.x[p]
                q, oi, o, _ = max(xs, key=lambda r: _val(r[3]))
                charges = []
                for j, c in enumerate(o.chargers):
                    s = self.settings.K - o.m + j + 1
                    sl = tv.slots[(p, s)]
                    bo = _val(sl.bo)
                    cmd = None
                    if sl.h is not None:
                        zs, durs = sl.h
                        cmd = next((d for d, z in zip(durs, zs) if _val(z) > 0.5), 0.0)
                    W = _val(sl.W) if sl.W is not None else 0.0
                    charges.append({"charger": c, "target": bo, "command_h": cmd, "wait": W,
                                    "A": _val(sl.A), "S": _val(sl.S), "E": _val(sl.E), "slot": (spec.index, p, sl.s)})
                    visits.append((c, _val(sl.S), _val(sl.E), (spec.index, p, sl.s)))
                legs.append({"p": p, "q": q, "option": o, "charges": charges})
                p = q
            out.append({"truck": spec.index, "legs": legs, "visits": visits, "finish": _val(tv.finish),
                        "start_target": start_target})
        return out


# ====================================================================== plan building

def _actions(ctx: Ctx, spec: TruckSpec, sol: dict) -> list[tuple]:
    """The chosen route as actions: ('drive', node, τ, e, ê, stop_kind_or_None, mask_lb),
    ('charge', charger, target, command_h), ('unload', node, hours)."""
    acts: list[tuple] = []
    here = spec.stops[0].node
    if sol.get("start_target") is not None and spec.start_charger >= 0 and sol["start_target"] > spec.b0 + 1e-7:
        acts.append(["charge", spec.start_charger, sol["start_target"], None])
    for leg in sol["legs"]:
        o: Option = leg["option"]
        if o.null:
            continue
        for j, c in enumerate(o.chargers):
            v = int(ctx.cn[c])
            acts.append(["drive", v, o.t[j], float(ctx.e[here, v]), o.e[j], None, 0.0])
            ch = leg["charges"][j]
            acts.append(["charge", c, ch["target"], ch["command_h"]])
            here = v
        q = spec.stops[leg["q"]]
        acts.append(["drive", q.node, o.t[o.m], float(ctx.e[here, q.node]), o.e[o.m], q.kind, 0.0])
        here = q.node
        if q.kind == "delivery":
            acts.append(["unload", q.node, q.unload])
    # the reachable-charger requirement of each delivery, now that the order is known
    dels = [k for k, a in enumerate(acts) if a[0] == "drive" and a[5] == "delivery"]
    by_node = {s.node: s for s in spec.stops if s.kind == "delivery"}
    for n_k, k in enumerate(dels):
        s = by_node[acts[k][1]]
        last = n_k == len(dels) - 1
        acts[k][6] = s.mask_lb_last if (last and s.mask_lb_last is not None) else s.mask_lb
    return acts


def _repair(ctx: Ctx, spec: TruckSpec, acts: list, discrete: bool, margin: float = 1e-6) -> str:
    """Make the conservative (α) trajectory strictly safe despite solver tolerances: continuous
    targets are raised to what the following trips need; discrete durations are bumped."""
    cap, bmin = spec.cap, spec.bmin
    if not discrete:
        req = -INF  # requirement at the current point, walking backwards
        for a in reversed(acts):
            if a[0] == "drive":
                r_arr = max(req, bmin + margin + a[6])
                req = r_arr + a[4]
                if r_arr > cap + 1e-9:
                    return f"a trip to {ctx.inst.network.nodes[a[1]]} needs {r_arr:.6g} kWh > capacity"
            elif a[0] == "charge":
                a[2] = min(cap, max(a[2], req))
                req = bmin + margin
        if req > spec.b0 + 1e-9 and not (acts and acts[0][0] == "charge"):
            return f"the first trip needs {req:.6g} kWh, the truck has {spec.b0:.6g}"
        return ""
    durs = ctx.inst.decision.charge_durations_h
    for _ in range(64):
        b = spec.b0
        violated = False
        last_charge = None
        for k, a in enumerate(acts):
            if a[0] == "drive":
                if b - a[4] < bmin + margin + a[6]:
                    violated = True
                    break
                b = min(cap, b - a[4])
            elif a[0] == "charge":
                if a[3]:
                    b = max(b, ctx.curves[a[1]].table(cap).energy_after(b, a[3]))
                last_charge = k
        if not violated:
            return ""
        if last_charge is None:
            return "the plan runs out of energy before its first charge"
        a = acts[last_charge]
        bigger = [d for d in durs if d > (a[3] or 0.0) + 1e-12]
        if not bigger:
            return "the listed charge durations cannot cover a trip"
        a[3] = bigger[0]
    return "could not repair the discrete durations"


def fleet_replay(ctx: Ctx, specs: list[TruckSpec], acts_by_truck: dict[int, list]) -> dict[int, list]:
    """Nominal execution of the plans with the simulator's rules (trip = matrix time and energy,
    charge by the station's table, FCFS ports held from arrival at a charger until the charge
    ends or the truck leaves): per truck the predicted Steps, waits included."""
    import heapq

    from ..plan import Step

    names = ctx.inst.network.nodes
    ports = list(ctx.ports)
    in_use = [0] * len(ports)
    queue: list[list[int]] = [[] for _ in ports]
    st: dict[int, dict] = {}
    heap: list = []
    seq = 0
    READY, ARRIVE, CHARGED = 0, 1, 2

    def push(t: float, kind: int, i: int) -> None:
        nonlocal seq
        heapq.heappush(heap, (t, seq, kind, i))
        seq += 1

    for spec in specs:
        i = spec.index
        st[i] = {"b": spec.b0, "k": 0, "port": -1, "wait_since": 0.0, "wait": 0.0, "steps": [], "node": -1}
        if spec.start_charger >= 0:
            st[i]["port"] = spec.start_charger
            in_use[spec.start_charger] += 1
        push(spec.t0, READY, i)
    spec_of = {s.index: s for s in specs}

    def release(k: int, t: float) -> None:
        if queue[k]:
            j = queue[k].pop(0)
            st[j]["port"] = k
            st[j]["wait"] = t - st[j]["wait_since"]
            push(t, READY, j)
        else:
            in_use[k] -= 1

    while heap:
        t, _, kind, i = heapq.heappop(heap)
        s = st[i]
        if kind == CHARGED:
            if s["port"] >= 0:
                release(s["port"], t)
                s["port"] = -1
            push(t, READY, i)
            continue
        if kind == ARRIVE:
            k = ctx.charger_at.get(s["node"], -1)
            if k >= 0:
                if in_use[k] < ports[k] and not queue[k]:
                    in_use[k] += 1
                    s["port"] = k
                else:
                    queue[k].append(i)
                    s["wait_since"] = t
                    continue  # resumes when a port frees
            push(t, READY, i)
            continue
        acts = acts_by_truck.get(i, [])
        if s["k"] >= len(acts):
            if s["port"] >= 0:
                release(s["port"], t)
                s["port"] = -1
            continue
        a = acts[s["k"]]
        s["k"] += 1
        cap = spec_of[i].cap
        if a[0] == "drive":
            if s["port"] >= 0:
                release(s["port"], t)
                s["port"] = -1
            v, tau, e = a[1], a[2], a[3]
            b = min(cap, s["b"] - e)
            s["b"], s["node"] = b, v
            s["steps"].append(Step("drive", names[v], tau, b, t + tau))
            push(t + tau, ARRIVE, i)
        elif a[0] == "unload":
            u = a[2]
            s["steps"].append(Step("unload", names[a[1]], u, s["b"], t + u))
            push(t + u, READY, i)
        else:  # charge
            k = a[1]
            table = ctx.curves[k].table(cap)
            b = s["b"]
            wait, s["wait"] = s["wait"], 0.0
            if a[3] is not None:
                hours = a[3]
            else:
                hours = table.time_to(b, a[2]) if a[2] > b else 0.0
            tgt = a[2] if a[3] is None else None
            if hours <= 1e-9 or b >= cap:
                # kept (0 h) when it has a target: under noise the truck may arrive lower and top up
                if wait > 0 or tgt is not None:
                    s["steps"].append(Step("charge", names[int(ctx.cn[k])], 0.0, b, t, wait_h=wait,
                                           target_kwh=tgt, command_h=a[3]))
                push(t, READY, i)
                continue
            t0c = table.time_from_empty(b)
            if t0c + hours >= table.full_h:
                dur, b1 = table.full_h - t0c, cap
            else:
                dur, b1 = hours, table.energy_from_time(t0c + hours)
            b1 = max(b, b1)
            s["b"] = b1
            s["steps"].append(Step("charge", names[int(ctx.cn[k])], dur, b1, t + dur, wait_h=wait,
                                   target_kwh=tgt, command_h=a[3]))
            push(t + dur, CHARGED, i)
    return {i: s["steps"] for i, s in st.items()}


def _drop_idle_visits(ctx: Ctx, spec: TruckSpec, acts: list) -> bool:
    """Remove a charger visit whose conservative charge is zero when driving past it directly is
    no slower and no costlier (so the truck never queues for nothing). Returns True if changed."""
    cap = spec.cap
    b = spec.b0
    prev = spec.stops[0].node
    for k, a in enumerate(acts):
        if a[0] == "drive":
            nxt = acts[k + 1] if k + 1 < len(acts) else None
            if nxt is not None and nxt[0] == "charge" and k + 2 < len(acts) and acts[k + 2][0] == "drive":
                b_arr = min(cap, b - a[4])
                if nxt[3] is None and nxt[2] <= b_arr + 1e-9:
                    d2 = acts[k + 2]
                    v = d2[1]
                    ed = float(ctx.ehat[prev, v])
                    td = float(ctx.tau[prev, v])
                    if np.isfinite(td) and td <= a[2] + d2[2] + 1e-12 and ed <= a[4] + d2[4] + 1e-12:
                        acts[k:k + 3] = [["drive", v, td, float(ctx.e[prev, v]), ed, d2[5], d2[6]]]
                        return True
            b = min(cap, b - a[4])
            prev = a[1]
        elif a[0] == "charge":
            b = max(b, a[2]) if a[3] is None else ctx.curves[a[1]].table(cap).energy_after(b, a[3])
    return False


# ====================================================================== driver

PORTFOLIO_FIRST = 0.3  # share of the time the per-option model gets before the aggregated one


SEG_FIRST = 0.25  # k_min ≥ 1, ≤ FULL_DFJ deliveries: the segment model's share before the arc model
ARC_FIRST = 0.4  # k_min = 0: the arc model's share before the segment model


def _solve_single(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float,
                  hints: dict[int, list] | None = None):
    """One truck alone. Flexible trucks ('auto') that start away from a charger and must charge
    (k_min ≥ 1): with more than FULL_DFJ deliveries the segment model alone
    (`milp_classes.solve_segments`: one model per number of charges), with fewer the segment
    model for SEG_FIRST of the time, then the arc model (complete subtour rows) from its best
    route. When a charge-free route may be optimal (k_min = 0) the arc model first, for
    ARC_FIRST of the time, then the segment model. Of the two results the better route and the
    larger bound are reported. Each has instances where the other is slow: E-VRP-NL tc1c20s4cf3
    route 2 (arc 6 s, segments > 40 s); California 1T20S scenarios whose optimum does not charge
    (arc 6–25 s; segments first lost the proof on 10 of 66); the far-charger instances of
    tests/test_milp_segments.py (arc 1.5–60 s and twice 4–13 % above the optimum at 60 s,
    segments 0.4–5.3 s). Otherwise the arc portfolio (`_solve_arc`)."""
    from dataclasses import replace

    from .milp_classes import solve_segments
    from .milp_segments import eligible

    if settings.formulation not in ("auto", "segments") or not eligible(spec, ctx):
        return _solve_arc(ctx, spec, settings, time_left, hints)
    t_end = time.perf_counter() + time_left
    k_min = max(_min_charges(spec), _tour_k_min(spec))

    def segments(seconds: float, hints_):
        model = Model(ctx, [spec], [], replace(settings, formulation="auto"))
        return model, solve_segments(ctx, spec, settings, seconds, hints_, k_min, model)

    def arc(seconds: float, hints_):
        return _solve_arc(ctx, spec, settings, seconds, hints_)

    if settings.formulation == "segments" or (k_min > 0 and _n_deliveries(spec) > FULL_DFJ):
        return segments(time_left, hints)
    first, second = (segments, arc) if k_min > 0 else (arc, segments)
    m1, r1 = first(time_left * (SEG_FIRST if k_min > 0 else ARC_FIRST), hints)
    if r1["status"] in ("optimal", "infeasible") or time.perf_counter() >= t_end - 0.5:
        return m1, r1
    if r1["objective"] is not None:
        hints = {spec.index: [(leg["p"], leg["q"]) for leg in m1.extract()[0]["legs"]]}
    m2, r2 = second(max(0.5, t_end - time.perf_counter()), hints)
    bounds = [b for b in (r1["bound"], r2["bound"]) if b is not None]
    pick_m, pick = (m2, dict(r2)) if r2["objective"] is not None and (
        r1["objective"] is None or r2["objective"] <= r1["objective"] + 1e-9) else (m1, dict(r1))
    if pick["objective"] is not None and bounds:
        pick["bound"] = min(pick["objective"], max(bounds))
        if pick["objective"] - pick["bound"] <= settings.mip_gap * max(1e-9, abs(pick["objective"])) + 1e-9:
            pick["status"] = "optimal"
    elif r2["status"] == "infeasible":
        return m2, r2
    return pick_m, pick



def _solve_arc(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float,
               hints: dict[int, list] | None = None):
    """The arc model alone. Flexible trucks ('auto'): the per-option model first; if it has not
    proven optimality within its share of the time, the aggregated model (each formulation has
    instances where the other is slow), warm-started from the best route so far; the better
    result wins and the larger of the two bounds (both valid) is reported."""
    from dataclasses import replace

    if not (settings.formulation in ("auto", "segments") and spec.flexible
            and _n_options(spec) <= settings.disagg_max_options):
        model = Model(ctx, [spec], [], settings)
        return model, model.solve(time_left, hints=hints)
    t_end = time.perf_counter() + time_left
    m1 = Model(ctx, [spec], [], replace(settings, formulation="disagg"))
    r1 = m1.solve(time_left * PORTFOLIO_FIRST, hints=hints)
    if r1["status"] in ("optimal", "infeasible") or time.perf_counter() >= t_end - 0.05:
        return m1, r1
    hints = None
    if r1["objective"] is not None:
        ex = m1.extract()[0]
        hints = {spec.index: [(leg["p"], leg["q"]) for leg in ex["legs"]]}
    m2 = Model(ctx, [spec], [], replace(settings, formulation="agg"))
    r2 = m2.solve(max(0.05, t_end - time.perf_counter()), hints=hints)
    bounds = [b for b in (r1["bound"], r2["bound"]) if b is not None]
    best_bound = max(bounds) if bounds else None
    if r2["status"] == "infeasible":
        return m2, r2
    pick_m, pick = (m2, r2) if (r2["objective"] is not None and
                                (r1["objective"] is None or r2["objective"] <= r1["objective"] + 1e-9)) else (m1, r1)
    out = dict(pick)
    out["bound"] = best_bound
    out["runtime"] = r1["runtime"] + r2["runtime"]
    if out["objective"] is not None and best_bound is not None and \
            out["objective"] - best_bound <= settings.mip_gap * max(1e-9, abs(out["objective"])):
        out["status"] = "optimal"
    return pick_m, out


def _diagnose(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float) -> str:
    truck = ctx.inst.trucks[spec.index]
    if spec.max_finish is not None:
        m = Model(ctx, [spec], [], settings, relax_duration=True)
        r = m.solve(max(1.0, time_left))
        if r["status"] in ("optimal", "feasible"):
            return (f"truck {truck.id}: max_duration_h = {spec.max_finish:g} cannot be met "
                    f"(the conservative plan needs {r['objective']:.4g} h)")
    return (f"truck {truck.id}: no plan keeps the battery above min_energy_kwh = {spec.bmin:g} under α = "
            f"{ctx.alpha:g} with at most {settings.K} charger stop(s) per leg within {spec.horizon:g} h")


def solve_milp(inst: Instance, settings: Settings, mode: str | None = None, method: str = "milp",
               specs: list[TruckSpec] | None = None):
    """Solve the fleet (each truck sequential or flexible per `mode` or its own order); a Plan."""
    from ..plan import Plan, TruckRoute
    from .milp_flexible import flexible_spec
    from .milp_ports import (IMPROVE_RESERVE, REPAIR_CAP, _improve, _prioritised, _widen, _with_blocked,
                             blocked_intervals, slot_chargers, station_conflicts)
    from .milp_sequential import sequential_spec

    t_start = time.perf_counter()
    deadline = t_start + settings.time_limit
    ctx = Ctx(inst, settings)
    base_info = (("alpha", ctx.alpha), ("discrete", settings.discrete), ("port_capacity", settings.port_capacity),
                 ("max_chargers_per_leg", settings.K))

    def done(status: str, reason: str = "", obj=None, bound=None, routes=(), info=()) -> Plan:
        gap = None
        if obj is not None and bound is not None:
            gap = max(0.0, (obj - bound) / max(1e-9, abs(obj)))
        return Plan(method=method, status=status, objective=obj, bound=bound, gap=gap,
                    runtime_s=time.perf_counter() - t_start, reason=reason, routes=tuple(routes),
                    instance=inst.name, info=tuple(sorted(dict(base_info + tuple(info)).items())))

    if specs is None:
        specs = []
        for i, truck in enumerate(inst.trucks):
            order = mode or truck.order
            build = flexible_spec if order == "flexible" else sequential_spec
            spec, why = build(ctx, i)
            if spec is None:
                return done("infeasible", why)
            specs.append(spec)
    by_index = {s.index: s for s in specs}
    hints = None
    # an OR-Tools visiting order as MIP start for large flexible trucks that must charge (the
    # others are solved fast from the nearest-neighbour order; 1T20S: k_min = 0 ⇒ optimal in < 3 s)
    if any(s.flexible and not s.empty and _n_deliveries(s) > FULL_DFJ and _tour_k_min(s) > 0 for s in specs):
        from .milp_flexible import HINT_MAX_S, HINT_SHARE, order_hints

        hints = order_hints(ctx, specs, min(HINT_MAX_S, HINT_SHARE * settings.time_limit))
    sols: dict[int, dict] = {}
    comp_of = {s.index: s.index for s in specs}
    comp_res: dict[int, dict] = {}
    n_solves = 0
    for spec in specs:
        if spec.empty:  # nothing to do: finishes where it starts
            sols[spec.index] = {"truck": spec.index, "legs": [], "visits": [], "finish": spec.t0, "start_target": None}
            comp_res[spec.index] = {"status": "optimal", "objective": spec.t0, "bound": spec.t0, "runtime": 0.0}
            continue
        left = deadline - time.perf_counter()
        model, r = _solve_single(ctx, spec, settings, left, hints)
        n_solves += 1
        if r["status"] == "infeasible":
            return done("infeasible", _diagnose(ctx, spec, settings, deadline - time.perf_counter()))
        if r["status"] == "time_limit":
            return done("time_limit", f"no plan for truck {inst.trucks[spec.index].id} within the time limit")
        sols[spec.index] = model.extract()[0]
        comp_res[spec.index] = r
    dbs = [r["bound"] for r in comp_res.values()]
    decoupled_bound = sum(dbs) if all(b is not None for b in dbs) else None  # valid for the fleet
    # ---- fleet port capacity: exact lazy disjunctions for small conflict sets, repair otherwise
    pairs_of: dict[int, set] = {}
    reason = ""
    rounds = n_repairs = 0
    repaired: set[int] = set()
    given_up: set[int] = set()
    widened: set[int] = set()
    repairs_at: dict[int, int] = {}
    n_improved = 0
    reprioritised = False
    if settings.port_capacity and len(specs) > 1:
        slotc = {s.index: slot_chargers(ctx, s, settings.K) for s in specs}

        def members_of(comp: int) -> list[int]:
            return [t for t, cc in sorted(comp_of.items()) if cc == comp]

        while True:
            conflicts = [(c, ts) for c, ts in station_conflicts(ctx, sols) if c not in given_up]
            if not conflicts:
                break
            if time.perf_counter() >= deadline:
                reason = f"time limit: {len(conflicts)} station(s) still over capacity (the simulator will queue)"
                break
            rounds += 1
            involved = set().union(*(ts for _, ts in conflicts))
            if rounds == 1 and len(involved) > 2 * settings.max_exact:
                # heavy contention: prioritised planning — trucks in order of their first charge,
                # each re-planned around the visits of the trucks already fixed (queue-free)
                n_repairs += _prioritised(ctx, by_index, sols, settings, deadline, repaired)
                n_solves += len(involved)
                continue
            for _, trucks in conflicts:  # contended trucks may also use dominated stations
                for t_ in trucks:
                    if t_ not in widened:
                        widened.add(t_)
                        sp2 = _widen(ctx, by_index[t_], mode)
                        if sp2 is not None:
                            by_index[t_] = sp2
                            slotc[t_] = slot_chargers(ctx, sp2, settings.K)
            exact: set[int] = set()
            to_repair: list[tuple[int, set[int]]] = []
            for c, trucks in conflicts:
                comps = {comp_of[t] for t in trucks}
                size = sum(len(members_of(cc)) for cc in comps)
                if size <= settings.max_exact and not (set().union(*(members_of(cc) for cc in comps)) & repaired):
                    ts = sorted(trucks)
                    root = comp_of[ts[0]]
                    for t_ in ts[1:]:
                        cj = comp_of[t_]
                        if cj != root:
                            for u_ in members_of(cj):
                                comp_of[u_] = root
                            pairs_of.setdefault(root, set()).update(pairs_of.pop(cj, set()))
                            exact.discard(cj)
                            comp_res.pop(cj, None)
                    for x_ in range(len(ts)):
                        for y_ in range(x_ + 1, len(ts)):
                            for su, cs in slotc[ts[x_]].items():
                                if c in cs:
                                    for sv, cs2 in slotc[ts[y_]].items():
                                        if c in cs2:
                                            pairs_of.setdefault(root, set()).add((c, su, sv))
                    exact.add(root)
                else:
                    to_repair.append((c, trucks))
            for comp in sorted(exact):
                mem = [by_index[t] for t in members_of(comp)]
                model = Model(ctx, mem, sorted(pairs_of.get(comp, ())), settings)
                cap_s = max(5.0, 0.25 * settings.time_limit)  # an exact component may not eat the budget
                r = model.solve(max(min(deadline - time.perf_counter(), cap_s), 0.5))
                n_solves += 1
                if r["status"] == "infeasible":
                    ids = ", ".join(inst.trucks[x.index].id for x in mem)
                    return done("infeasible", f"trucks {ids}: the station port capacities cannot be met within "
                                              f"the horizon / max durations")
                if r["status"] == "time_limit":
                    for x in mem:  # too hard: these trucks will be repaired instead
                        repaired.add(x.index)
                    continue
                for x, ex in zip(mem, model.extract()):
                    sols[x.index] = ex
                    comp_res.pop(x.index, None)
                comp_res[comp] = r
            for c, trucks in to_repair:
                cur = {c2: ts2 for c2, ts2 in station_conflicts(ctx, sols)}
                if c not in cur:
                    continue
                repairs_at[c] = repairs_at.get(c, 0) + 1
                if repairs_at[c] > REPAIR_CAP:  # one-by-one repairs cycle: re-plan all in order, once
                    if not reprioritised:
                        reprioritised = True
                        n_repairs += _prioritised(ctx, by_index, sols, settings, deadline, repaired)
                    else:
                        given_up.add(c)
                    break
                # re-plan the truck that starts charging there last, around everybody else's visits
                starts = {t: max(S for cc, S, E, _ in sols[t]["visits"] if cc == c) for t in cur[c]}
                fixed = False
                for t in sorted(starts, key=lambda t_: -starts[t_]):
                    if time.perf_counter() >= deadline:
                        break
                    for wait_ok in (False, True):
                        spec = by_index[t]
                        spec_r = _with_blocked(spec, blocked_intervals(ctx, sols, t), wait_ok)
                        model = Model(ctx, [spec_r], [], settings)
                        r = model.solve(max(deadline - time.perf_counter(), 0.5))
                        n_solves += 1
                        if r["status"] in ("optimal", "feasible"):
                            sols[t] = model.extract()[0]
                            repaired.add(t)
                            n_repairs += 1
                            fixed = True
                            break
                    if fixed:
                        break
                if not fixed:
                    given_up.add(c)
        if repaired and not reason and not given_up:
            n_improved = _improve(ctx, by_index, sols, comp_res, repaired, settings,
                                  deadline - max(1.0, IMPROVE_RESERVE * settings.time_limit))
        if given_up:
            names = ", ".join(inst.chargers[c].node for c in sorted(given_up))
            reason = (reason + "; " if reason else "") + f"could not make station(s) {names} queue-free"
    n_pairs = sum(len(p) for p in pairs_of.values())
    # ---- totals
    obj = sum(sols[s.index]["finish"] for s in specs)
    bounds = [r["bound"] for r in comp_res.values()]
    bound = sum(bounds) if all(b is not None for b in bounds) else None
    if bound is not None or decoupled_bound is not None:
        bound = min(obj, max(b for b in (bound, decoupled_bound) if b is not None))
    exact_all = all(r["status"] == "optimal" for r in comp_res.values()) and not repaired and not reason
    gap_ok = bound is not None and obj - bound <= settings.mip_gap * max(1e-9, abs(obj)) + 1e-9
    status = "optimal" if (exact_all or gap_ok) and not reason else "feasible"
    # ---- plan: actions, repair, nominal replay
    acts_by: dict[int, list] = {}
    specs = [by_index[s.index] for s in specs]
    for spec in specs:
        if spec.empty:
            acts_by[spec.index] = []
            continue
        acts = _actions(ctx, spec, sols[spec.index])
        why = _repair(ctx, spec, acts, settings.discrete)
        if why:
            return done("infeasible", f"truck {inst.trucks[spec.index].id}: {why}")
        while _drop_idle_visits(ctx, spec, acts):
            pass
        acts_by[spec.index] = acts
    steps = fleet_replay(ctx, specs, acts_by)
    routes = [TruckRoute(inst.trucks[s.index].id, tuple(steps[s.index])) for s in specs]
    pwl_err = max((ctx.pwl(g, t.battery_kwh, t.min_energy_kwh).error_kwh
                   for t in inst.trucks for g in range(len(ctx.group_curve))), default=0.0)
    info = (("solves", n_solves), ("port_rounds", rounds), ("port_pairs", n_pairs), ("port_repairs", n_repairs),
            ("port_improved", n_improved),
            ("pwl_error_kwh", pwl_err))
    return done(status, reason, obj, bound, routes, info)
