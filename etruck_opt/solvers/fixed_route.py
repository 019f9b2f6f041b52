"""Fixed-route charging with cvxpy: given a truck's route (its node sequence, charger stops
included), choose how much to charge at each charger stop.

Model (the MILP's, for a fixed route): nominal energies n_k (trips take their matrix energy,
charging times are measured on them) and conservative levels a_k (trips cost α·e; every
arrival keeps a_k ≥ b_min + ε, plus the reachable-charger requirement at deliveries); at a
charger stop j the truck charges from its nominal arrival n_j to a target y_j ≥ n_j and both
chains restart at y_j. Charging time Σ_j T_j(y_j) − T_j(n_j), with T_j the station's PWL from
`core/pwl.py` (exact for piecewise-linear and linear curves).

T_j(y) is convex in the target where the curve is concave (charging slows down), which makes
"how much to charge at one stop" a convex problem. With several stops the arrival level of a
stop depends on the previous target, and −T_j(n_j) is concave in it, so the problem is a
difference of convex functions. It is solved exactly by enumerating, per stop, the *concave
run* of T_j that holds n_j and the *convex run* that holds y_j (T restricted to such runs makes
every sub-problem a linear program, solved by cvxpy with parameters so it is compiled once);
for a concave piecewise-linear curve (E-VRP-NL) that is one combination per segment of the
arrival level. When the combinations exceed `max_combos` it falls back to the convex–concave
procedure (linearise the concave parts at the current point, solve, repeat), which never
worsens its start and stops at a stationary point — then `exact` is False.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SolverError
from .core.pwl import PWL
from .milp.actions import fleet_replay
from .milp.context import Ctx
from .milp.specs import mask_requirement
from .milp.types import EPS_KWH, Settings, Stop, TruckSpec


@dataclass(frozen=True)
class FixedRouteResult:
    """The charging of one fixed route: status, charging hours, per charger stop its target and arrival
    levels, the route's total hours; `exact` False when the convex–concave fallback gave it."""

    status: str  # optimal | infeasible | local
    charge_h: float  # total charging time (model, PWL)
    targets: tuple[float, ...]  # per charger stop: level to charge to (kWh)
    arrivals: tuple[float, ...]  # per charger stop: nominal arrival level
    total_h: float  # drive + unload + charge from the route's start
    exact: bool = True
    combos: int = 0  # (concave run, convex run) combinations over the charger stops


def _runs_pieces(pw: PWL, kind: str) -> list[tuple[float, float, list[tuple[float, float]]]]:
    """Per run: (b_lo, b_hi, [(slope, intercept), …]) of T on that run."""
    s = pw.slopes
    out = []
    for run in pw.runs(kind):
        pieces = [(s[k], pw.t[k] - s[k] * pw.b[k]) for k in run]
        out.append((pw.b[run[0]], pw.b[run[-1] + 1], pieces))
    return out


class _LP:
    """The per-combination LP, compiled once (cvxpy parameters)."""

    def __init__(self, data: dict, L_in: int, L_out: int):
        import cvxpy as cp

        self.cp = cp
        K, m = data["n_nodes"], data["m"]
        cap, bmin = data["cap"], data["bmin"]
        nom = cp.Variable(K)
        alp = cp.Variable(K)
        y = cp.Variable(m)
        tin = cp.Variable(m)
        tout = cp.Variable(m)
        self.lo_in, self.hi_in = cp.Parameter(m), cp.Parameter(m)
        self.lo_out, self.hi_out = cp.Parameter(m), cp.Parameter(m)
        self.s_in, self.c_in = cp.Parameter((m, L_in)), cp.Parameter((m, L_in))
        self.s_out, self.c_out = cp.Parameter((m, L_out)), cp.Parameter((m, L_out))
        cons = [nom[0] == data["b0"], alp[0] == data["b0"], nom <= cap, alp <= cap]
        stop_at = data["stop_at"]  # node position → stop index
        for k in range(K - 1):
            j = stop_at.get(k)
            dn = y[j] if j is not None else nom[k]
            da = y[j] if j is not None else alp[k]
            cons += [nom[k + 1] <= dn - data["e"][k], alp[k + 1] <= da - data["ehat"][k],
                     alp[k + 1] >= bmin + EPS_KWH + data["lb"][k + 1]]
        for j, k in enumerate(data["stops"]):
            cons += [y[j] >= nom[k], y[j] <= cap, nom[k] >= self.lo_in[j], nom[k] <= self.hi_in[j],
                     y[j] >= self.lo_out[j], y[j] <= self.hi_out[j]]
            for r in range(L_in):
                cons.append(tin[j] <= cp.multiply(self.s_in[j, r], nom[k]) + self.c_in[j, r])
            for r in range(L_out):
                cons.append(tout[j] >= cp.multiply(self.s_out[j, r], y[j]) + self.c_out[j, r])
        charge = cp.sum(tout - tin)
        if data["max_charge_h"] is not None:
            cons.append(charge <= data["max_charge_h"])
        self.prob = cp.Problem(cp.Minimize(charge), cons)
        self.nom, self.y, self.stops = nom, y, data["stops"]

    def solve(self, runs_in: list, runs_out: list, L_in: int,
              L_out: int) -> tuple[float, np.ndarray, np.ndarray] | None:
        m = len(runs_in)
        lo_in, hi_in, lo_out, hi_out = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
        s_in, c_in = np.zeros((m, L_in)), np.zeros((m, L_in))
        s_out, c_out = np.zeros((m, L_out)), np.zeros((m, L_out))
        for j, ((a, b, pin), (c, d, pout)) in enumerate(zip(runs_in, runs_out)):
            lo_in[j], hi_in[j], lo_out[j], hi_out[j] = a, b, c, d
            for r in range(L_in):
                s_in[j, r], c_in[j, r] = pin[min(r, len(pin) - 1)]
            for r in range(L_out):
                s_out[j, r], c_out[j, r] = pout[min(r, len(pout) - 1)]
        self.lo_in.value, self.hi_in.value, self.lo_out.value, self.hi_out.value = lo_in, hi_in, lo_out, hi_out
        self.s_in.value, self.c_in.value, self.s_out.value, self.c_out.value = s_in, c_in, s_out, c_out
        try:
            self.prob.solve(solver="HIGHS")
        except Exception:  # noqa: BLE001 - a solver hiccup on one combination
            try:
                self.prob.solve(solver="CLARABEL")
            except Exception:  # noqa: BLE001
                return None
        if self.prob.status not in ("optimal", "optimal_inaccurate"):
            return None
        nom = np.asarray(self.nom.value)
        return float(self.prob.value), np.array([nom[k] for k in self.stops]), np.asarray(self.y.value)


def optimize_route_charging(inst: Any, truck: int, route: list, *, b0: float | None = None, t0: float = 0.0,
                            max_combos: int = 512, tol_frac: float | None = None,
                            ctx: Ctx | None = None) -> FixedRouteResult:
    """Optimal charge targets for truck `truck` (index) along `route` (node names or indices, from
    its position to its end; every charger node in it is a charging opportunity)."""
    if ctx is None:
        st = Settings() if tol_frac is None else Settings(tol_frac=tol_frac)
        ctx = Ctx(inst, st)
    tr = inst.trucks[truck]
    idx = inst.network.index
    nodes = [idx[r] if isinstance(r, str) else int(r) for r in route]
    if len(nodes) < 2:
        raise SolverError("needs at least two nodes", "route", "fixed-route charging")
    cap, bmin = tr.battery_kwh, tr.min_energy_kwh
    b0 = tr.initial_energy_kwh if b0 is None else b0
    e, ehat = [], []
    drive = 0.0
    for u, v in zip(nodes, nodes[1:]):
        if not np.isfinite(ctx.time[u, v]):
            raise SolverError(f"no edge {inst.network.nodes[u]} → {inst.network.nodes[v]}", "route",
                              "fixed-route charging")
        e.append(float(ctx.energy[u, v]))
        ehat.append(float(ctx.energy_alpha[u, v]))
        drive += float(ctx.time[u, v])
    dels = set(idx[d] for d in tr.deliveries)
    end = idx[tr.end] if tr.end is not None else None
    unload = sum(ctx.unload[v] for v in nodes[1:] if v in dels)
    stops = [k for k in range(1, len(nodes) - 1) if nodes[k] in ctx.charger_at]
    # the reachable-charger requirement at deliveries, the order being known
    lb = [0.0] * len(nodes)
    if ctx.settings.respect_mask and inst.decision.require_reachable_charger:
        del_pos = [k for k in range(1, len(nodes)) if nodes[k] in dels]
        for n_k, k in enumerate(del_pos):
            last = n_k == len(del_pos) - 1
            if last and end is None:
                continue
            req = mask_requirement(ctx, nodes[k], end) if last else ctx.alpha * float(ctx.to_charger_kwh[nodes[k]])
            lb[k] = max(0.0, req) if math.isfinite(req) else 0.0
    max_charge = None
    if tr.max_duration_h is not None:
        max_charge = tr.max_duration_h - t0 - drive - unload
    if not stops:
        ok = _check_no_charge(b0, e, ehat, lb, cap, bmin)
        status = "optimal" if ok and (max_charge is None or max_charge >= -1e-9) else "infeasible"
        return FixedRouteResult(status, 0.0, (), (), t0 + drive + unload)
    pws = [ctx.pwl(ctx.curve_group[ctx.charger_at[nodes[k]]], cap, bmin) for k in stops]
    runs_in = [_runs_pieces(p, "concave") for p in pws]
    runs_out = [_runs_pieces(p, "convex") for p in pws]
    L_in = max(len(r[2]) for rs in runs_in for r in rs)
    L_out = max(len(r[2]) for rs in runs_out for r in rs)
    data = {"n_nodes": len(nodes), "m": len(stops), "cap": cap, "bmin": bmin, "b0": b0, "e": e, "ehat": ehat,
            "lb": lb, "stops": stops, "stop_at": {k: j for j, k in enumerate(stops)}, "max_charge_h": max_charge}
    lp = _LP(data, L_in, L_out)
    per_stop = [list(itertools.product(ri, ro)) for ri, ro in zip(runs_in, runs_out)]
    n_combos = int(np.prod([len(c) for c in per_stop]))
    best = None
    if n_combos <= max_combos:
        for combo in itertools.product(*per_stop):
            r = lp.solve([c[0] for c in combo], [c[1] for c in combo], L_in, L_out)
            if r is not None and (best is None or r[0] < best[0] - 1e-12):
                best = r
        exact = True
    else:
        best = _ccp(lp, pws, runs_in, runs_out, L_in, L_out)
        exact = False
    if best is None:
        return FixedRouteResult("infeasible", math.nan, (), (), math.nan, exact, n_combos)
    val, arr, tg = best
    return FixedRouteResult("optimal" if exact else "local", val, tuple(float(x) for x in tg),
                            tuple(float(x) for x in arr), t0 + drive + unload + val, exact, n_combos)


def _check_no_charge(b0: float, e: list, ehat: list, lb: list, cap: float, bmin: float) -> bool:
    a = b0
    for k, x in enumerate(ehat):
        a = min(cap, a - x)
        if a < bmin + EPS_KWH + lb[k + 1] - 1e-12:
            return False
    return True


def _ccp(lp: _LP, pws: list, runs_in: list, runs_out: list, L_in: int, L_out: int, iters: int = 50):
    """Convex–concave procedure over whole-range pieces: start with each stop's arrival in its
    lowest concave run and target in each convex run in turn, then move each stop to the runs
    holding the current solution until nothing changes."""
    best = None
    for start_out in range(max(len(r) for r in runs_out)):
        cur_in = [0] * len(pws)
        cur_out = [min(start_out, len(r) - 1) for r in runs_out]
        seen = set()
        for _ in range(iters):
            key = (tuple(cur_in), tuple(cur_out))
            if key in seen:
                break
            seen.add(key)
            r = lp.solve([runs_in[j][cur_in[j]] for j in range(len(pws))],
                         [runs_out[j][cur_out[j]] for j in range(len(pws))], L_in, L_out)
            if r is None:
                break
            if best is None or r[0] < best[0] - 1e-12:
                best = r
            _, arr, tg = r
            cur_in = [_run_of(runs_in[j], arr[j]) for j in range(len(pws))]
            cur_out = [_run_of(runs_out[j], tg[j]) for j in range(len(pws))]
    return best


def _run_of(runs: list, x: float) -> int:
    for k, (a, b, _) in enumerate(runs):
        if a - 1e-9 <= x <= b + 1e-9:
            return k
    return len(runs) - 1


def route_of(plan_route: Any, inst: Any, truck: int) -> list[str]:
    """The node sequence of a plan's truck route (its start, then every drive step's node)."""
    return [inst.trucks[truck].start] + [s.node for s in plan_route.steps if s.kind == "drive"]


def polish_plan(inst: Any, plan: Any) -> Any:
    """Re-optimise the charge amounts of every route of `plan` (any method's) on its fixed route; predictions
    recomputed by the nominal fleet replay. Routes stay as they are."""
    from dataclasses import replace

    from ..plan import TruckRoute

    ctx = Ctx(inst, Settings())
    specs, acts_by = [], {}
    total = 0.0
    for i, tr in enumerate(inst.trucks):
        r = plan.route(tr.id)
        if r is None:
            continue
        route = route_of(r, inst, i)
        res = optimize_route_charging(inst, i, route, ctx=ctx)
        if res.status == "infeasible":
            return replace(plan, reason=(plan.reason + "; " if plan.reason else "")
                           + f"polish: truck {tr.id} infeasible")
        total += res.total_h
        idx = inst.network.index
        nodes = [idx[x] for x in route]
        dels = set(idx[d] for d in tr.deliveries)
        acts, j = [], 0
        for k in range(1, len(nodes)):
            u, v = nodes[k - 1], nodes[k]
            acts.append(["drive", v, float(ctx.time[u, v]), float(ctx.energy[u, v]), float(ctx.energy_alpha[u, v]),
                         None, 0.0])
            if v in dels:
                acts.append(["unload", v, ctx.unload[v]])
            elif v in ctx.charger_at and k < len(nodes) - 1:
                acts.append(["charge", ctx.charger_at[v], res.targets[j], None])
                j += 1
        specs.append(TruckSpec(index=i, stops=[Stop(nodes[0], "start")], arcs={}, terminal=0, flexible=False,
                               cap=tr.battery_kwh, bmin=tr.min_energy_kwh, b0=tr.initial_energy_kwh))
        acts_by[i] = acts
    steps = fleet_replay(ctx, specs, acts_by)
    routes = tuple(TruckRoute(inst.trucks[s.index].id, tuple(steps[s.index])) for s in specs)
    return replace(plan, routes=routes, method=plan.method + "+cvx", objective=total)


POLISH_NEEDS = ("needs continuous charge targets on an instance without a delivery pool "
                "(methods that can: milp, nn2opt, nn2opt+, ortools, construct, without --discrete)")


def polish_charging(inst: Any, plan: Any) -> Any:
    """`plan` with every route's charge amounts re-optimised (`polish_plan`), kept only when its
    predicted total time is no worse; the status stays the plan's, the gap is recomputed."""
    from dataclasses import replace

    if not plan.routes or plan.status not in ("optimal", "feasible"):
        return plan
    if dict(plan.info).get("discrete") or inst.deliveries_pool:
        raise SolverError(POLISH_NEEDS, "plan", "--polish")
    before = plan.predicted_totals()["total_time_h"]
    polished = polish_plan(inst, plan)
    after = polished.predicted_totals()["total_time_h"]
    info = dict(plan.info)
    if polished.method == plan.method:  # a route had no feasible charging: nothing changed
        info["polish"] = polished.reason.rpartition("polish: ")[2] or "not applied"
        return replace(plan, info=tuple(sorted(info.items())))
    if after > before + 1e-9:
        info["polish"] = "no gain"
        return replace(plan, info=tuple(sorted(info.items())))
    info["polish"] = f"{before - after:.6g} h saved"
    gap = None if plan.bound is None else max(0.0, (after - plan.bound) / max(1e-9, abs(after)))
    return replace(polished, objective=after, gap=gap, info=tuple(sorted(info.items())))
