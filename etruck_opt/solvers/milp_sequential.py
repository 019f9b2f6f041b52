"""Sequential MILP: each truck serves its deliveries in the listed order (the paper's eTFRP).

The legs are fixed (start → d1 → … → dS [→ end]); the model decides, per leg, whether to drive
direct or through up to K chargers (which ones, from the screened non-dominated options) and how
much to charge there. See `milp_common` for the formulation, the PWL charging model (exact for
piecewise-linear and linear curves; CCCV within 0.25 % of capacity, energy-equivalent, by
default) and the fleet port-capacity coupling.
"""
from __future__ import annotations

from .milp_common import Ctx, Stop, TruckSpec


def mask_requirement(ctx: Ctx, v: int, end: int | None) -> float:
    """Extra energy on arrival at delivery v so that the simulator still offers it: a charger must
    stay reachable (α·e to the nearest charger), or, when it is the last one, the end."""
    a = ctx.alpha
    lb = a * float(ctx.mce[v])
    if end is not None:
        lb = min(lb, 0.0 if end == v else a * float(ctx.e[v, end]))
    return max(0.0, lb) if lb < float("inf") else float("inf")


def truck_state(ctx: Ctx, i: int, node: int | None, b0: float | None, remaining: list[int] | None) -> tuple:
    """Truck i's planning state: (truck, start node, deliveries left, end node or None, capacity,
    b_min, initial energy, whether the simulator's reachable-charger rule applies) — from the
    instance, or from a realised state (node, b0, remaining) when re-planning."""
    truck = ctx.inst.trucks[i]
    idx = ctx.inst.network.index
    s = idx[truck.start] if node is None else node
    dels = [idx[d] for d in truck.deliveries] if remaining is None else list(remaining)
    end = idx[truck.end] if truck.end is not None else None
    b0 = truck.initial_energy_kwh if b0 is None else b0
    require = ctx.settings.respect_mask and ctx.inst.decision.require_reachable_charger
    return truck, s, dels, end, truck.battery_kwh, truck.min_energy_kwh, b0, require


def sequential_spec(ctx: Ctx, i: int, *, node: int | None = None, b0: float | None = None, t0: float = 0.0,
                    remaining: list[int] | None = None, start_charger: int = -1,
                    alternatives: int = 0) -> tuple[TruckSpec | None, str]:
    """The model data of truck i in sequential order (optionally from a realised state)."""
    inst, st = ctx.inst, ctx.settings
    truck, s, dels, end, cap, bmin, b0, require = truck_state(ctx, i, node, b0, remaining)
    stops = [Stop(s, "start")]
    for j, d in enumerate(dels):
        last = j == len(dels) - 1
        lb = 0.0
        if require and (not last or end is not None):
            lb = mask_requirement(ctx, d, end if last else None) if last else max(0.0, ctx.alpha * float(ctx.mce[d]))
        stops.append(Stop(d, "delivery", ctx.unload[d], lb if lb < float("inf") else 0.0))
    if end is not None and end != stops[-1].node:
        stops.append(Stop(end, "end"))
    spec = TruckSpec(index=i, stops=stops, arcs={}, terminal=len(stops) - 1, flexible=False, cap=cap, bmin=bmin,
                     b0=b0, t0=t0, max_finish=truck.max_duration_h, horizon=inst.decision.max_time_h,
                     start_charger=start_charger)
    if len(stops) == 1:
        spec.empty = True
        return spec, ""
    names = inst.network.nodes
    for p in range(len(stops) - 1):
        u, v = stops[p].node, stops[p + 1].node
        opts = ctx.options(u, v, cap, bmin, st.K, alternatives)
        if not opts:
            return None, (f"truck {truck.id}: leg {names[u]} → {names[v]} cannot be driven with at most "
                          f"{st.K} charger stop(s) (α = {ctx.alpha:g}, battery {cap:g} kWh, min {bmin:g} kWh)")
        spec.arcs[p] = [(p + 1, opts)]
    return spec, ""
