"""The arc model of the routing–charging MILP (Pyomo): one model over some trucks and port pairs.

Arcs p → q between stops (every consecutive pair in sequential order, every pair in flexible
order), each driven by one charger option. Two energy chains: nominal N (trips take their matrix
energy; charging times are measured from the nominal arrival level) and conservative B (every
trip costs α·e; every arrival keeps B ≥ b_min + ε, and a delivery that is not the last keeps
enough to reach a charger when the instance requires it). Objective: Σ trucks' finish times.
Two formulations of the option choice: aggregated (shared slot variables, big-M arrivals) and
per-option (own copies per option: the convex hull of each disjunction). Flexible trucks add
in/out degree 1 and DFJ subtour rows; port pairs add FCFS ordering binaries per station.
"""
from __future__ import annotations

import math
import time
from typing import Any

from ..core.result import SolveResult
from .budget import DFJ_SHARE
from .builder import Builder, value
from .context import Ctx
from .cuts import dfj_rounds
from .specs import min_charges, n_deliveries, n_options, tour_k_min
from .types import (
    EPS_KWH,
    FULL_DFJ,
    PORT_SEP,
    ChargeVisit,
    Leg,
    Option,
    PortVisit,
    Settings,
    TruckSolution,
    TruckSpec,
)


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
    T = ctx.time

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


class Model(Builder):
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
        return spec.flexible and n_options(spec) <= self.settings.disagg_max_options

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
            margin += max((ctx.pwl(g, cap, bmin).error_kwh for g in range(len(ctx.group_curves))), default=0.0)
        maxdrive = max((sum(o.t) for arcs in spec.arcs.values() for _, opts in arcs for o in opts), default=0.0)
        Mt = spec.horizon + maxdrive + 1.0
        N: dict[int, Any] = {}
        for p, stop in enumerate(spec.stops):
            if p == 0:
                tv.A[0] = spec.t0
                if spec.start_charger >= 0 and spec.b0 < cap - 1e-9:
                    g = ctx.curve_group[spec.start_charger]
                    pw = ctx.pwl(g, cap, bmin)
                    bs = self.var(spec.b0, cap)
                    tv.start_b = bs
                    tv.start_ct = self.pwl_time(bs, 1.0, pw, "lower") - pw(max(spec.b0, pw.b[0]))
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
                    g = ctx.curve_group[c]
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
                    n_in, y, t_in, t_out = self.charge_slot(use, pw, cap, bmin + margin)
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
                    g = ctx.curve_group[c]
                    pw = ctx.pwl(g, cap, bmin)
                    n_in = self.var(0.0, cap)
                    yv = self.var(0.0, cap)
                    self.add(n_in <= prev_n - o.e_nom[j] * x)
                    if dual:
                        self.add(prev_a - o.e[j] * x >= (bmin + margin) * x)
                    self.add(n_in >= (bmin + margin) * x)
                    self.add(yv >= n_in)
                    self.add(yv <= cap * x)
                    t_in = self.pwl_time(n_in, x, pw, "upper")
                    convex = len(pw.runs("convex")) == 1
                    t_out = self.epigraph(yv, x, pw) if convex else self.pwl_time(yv, x, pw, "lower")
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
                    coupled = st.port_capacity and (spec.index, p, s_) in self.coupled_slots
                    if coupled or (spec.blocked and spec.wait_ok):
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
            legs = math.ceil(k_min / max(1, self.settings.K))
            self.add(sum(x for xs in tv.x.values() for _, _, o, x in xs if o.m) >= legs)
        term = spec.terminal
        tv.finish = tv.A[term] + spec.stops[term].unload
        self.add(tv.finish == spec.t0 + dur)
        self.add(N[0] + charged - used_e >= bmin + margin)
        limit = spec.max_finish if (spec.max_finish is not None and not self.relax_duration) else None
        limit = min(limit, spec.horizon) if limit is not None else spec.horizon
        self.add(tv.finish <= limit)

    def _k_min(self, spec: TruckSpec) -> int:
        """At least this many charger stops: the stop-by-stop bound of `min_charges`, and for
        large flexible trucks the minimum-energy tour bound of `cuts.min_charges_tour`."""
        k = min_charges(spec)
        if spec.flexible and n_deliveries(spec) > FULL_DFJ:
            k = max(k, tour_k_min(spec))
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
            for a, b, last in spec.blocked.get(c, ()):
                beta = self.binary()
                # before the block, strictly (PORT_SEP): a zero-length visit (passing a charger
                # without charging still takes a port) must not coincide with its start
                self.add(sl.E <= a - PORT_SEP + M * (1 - beta) + M * (1 - use))
                self.add(sl.S >= b - M * beta - M * (1 - use))
                if spec.wait_ok:  # wait only behind trucks already there (FCFS)
                    self.add(sl.A >= last - M * beta - M * (1 - use))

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
    def solve(self, time_limit: float, hints: dict[int, list] | None = None) -> SolveResult:
        """Solve; flexible trucks first get an incumbent from a visiting order (`hints`: truck →
        arcs, else a heuristic order) with the other arcs switched off, which then warm-starts
        the full model."""
        t_end = time.perf_counter() + time_limit
        warm = None
        big = [(sp, y) for sp, y in self.y_ofs if n_deliveries(sp) > FULL_DFJ]
        if big and not self.dfj_done:  # subtour rows the static ones miss, from the LP relaxation
            self.dfj_done = True
            self.dfj = dfj_rounds(self, big, DFJ_SHARE * time_limit)
        if any(tv.spec.flexible and len(tv.x) > 2 for tv in self.tv):
            r0 = self.solve_order(hints, max(0.05, min(time_limit * 0.2, t_end - time.perf_counter())))
            if r0.has_solution:
                warm = r0
        r = self.run(max(0.05, t_end - time.perf_counter()), warm=warm is not None)
        if warm is not None and (r.objective is None or r.objective > warm.objective + 1e-9):
            # the warm start was not accepted and nothing better was found in time: keep it
            r0v = SolveResult("feasible", warm.objective, r.bound, r.runtime + warm.runtime, r.termination)
            if r.objective is None:
                self.run(max(0.05, t_end - time.perf_counter()), warm=True, fix_to_values=True)
            return r0v
        if warm is not None:
            r = r.with_(runtime=r.runtime + warm.runtime)
        return r

    def solve_order(self, hints: dict[int, list] | None, time_limit: float) -> SolveResult:
        """The model with each flexible truck held to one visiting order (`hints`: truck → arcs,
        else the nearest-neighbour order): its other arcs are switched off for this solve only.
        The result is a feasible route of the full model (the bound is only the restricted one's)."""
        keep = {}
        for tv in self.tv:
            if tv.spec.flexible:
                hint = (hints or {}).get(tv.spec.index)
                keep[tv.spec.index] = set(hint) if hint else set(heuristic_order_arcs(self.ctx, tv.spec))
        return self.solve_restricted(lambda i, p, q, o: i not in keep or (p, q) in keep[i], time_limit)

    def solve_restricted(self, allow, time_limit: float, cutoff: float | None = None) -> SolveResult:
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
            return self.run(time_limit, warm=False, cutoff=cutoff)
        finally:
            for x in off:
                x.setub(1)

    # ------------------------------------------------------------------ solution
    def extract(self) -> list[TruckSolution]:
        """Per truck: the chosen route as a list of legs, and the slot schedule (model times)."""
        out = []
        for tv in self.tv:
            spec = tv.spec
            legs, visits = [], []
            start_target = value(tv.start_b) if tv.start_b is not None else None
            p = 0
            seen = set()
            while p in spec.arcs and p not in seen:
                seen.add(p)
                xs = tv.x[p]
                q, oi, o, _ = max(xs, key=lambda r: value(r[3]))
                charges = []
                for j, c in enumerate(o.chargers):
                    s = self.settings.K - o.m + j + 1
                    sl = tv.slots[(p, s)]
                    bo = value(sl.bo)
                    cmd = None
                    if sl.h is not None:
                        zs, durs = sl.h
                        cmd = next((d for d, z in zip(durs, zs) if value(z) > 0.5), 0.0)
                    W = value(sl.W) if sl.W is not None else 0.0
                    charges.append(ChargeVisit(c, bo, cmd, W, value(sl.A), value(sl.S), value(sl.E),
                                               (spec.index, p, sl.s)))
                    visits.append(PortVisit(c, value(sl.S), value(sl.E), (spec.index, p, sl.s)))
                legs.append(Leg(p, q, o, tuple(charges)))
                p = q
            out.append(TruckSolution(spec.index, tuple(legs), tuple(visits), value(tv.finish), start_target))
        return out
