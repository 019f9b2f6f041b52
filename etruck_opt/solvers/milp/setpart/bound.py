"""The set-partitioning lower bound of one flexible truck: pool, master LP, then chains.

Over the pool left after reduced-cost fixing, the chains (`chains`) give the relaxation's exact
optimum; every chain below the target (incumbent × (1 − gap)), least bound first, is solved
exactly over its segments' Pareto orderings (`labels`) with the charge levels coupled again, and
its best route is re-solved in the arc model through `structure` (a new incumbent when better).
Applies to flexible trucks that start away from a charger, end at a node and have at most
MAX_DELIVERIES deliveries; others get None.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..context import Ctx
from ..types import TruckSpec
from . import chains
from .labels import allowed_arcs, segment_labels
from .master import Master
from .pool import MAX_STATES, STATES_PER_S, Curves, applicable, segment_pool

ROOM0 = 0.03  # the chains' first room over the LP, as a share of the incumbent


MAX_EVAL = 30  # chains solved exactly (or tried as routes) per bound


@dataclass
class Result:
    """What `setpart_bound` proved and found, with the stages' facts in `info`."""

    bound: float | None  # a lower bound on the truck's objective (None: nothing proven)
    value: float | None = None  # the objective of the best route `structure` returned, if better than the incumbent
    info: dict = field(default_factory=dict)


def setpart_bound(ctx: Ctx, spec: TruckSpec, ub: float | None, time_cap: float, gap: float = 0.01,
                  structure=None) -> Result:
    """A lower bound on the best route of `spec`, never above the incumbent `ub` (the last, if improved:
    `Result.value`). With `ub` the pool is fixed by reduced costs and its chains are searched, until the
    bound is within `gap` of `ub`."""
    # `structure(allowed)` solves the arc model held to some arc options (stop p → {(stop q, chargers)}:
    # a chain's, or one route's) and returns (its bound, its objective if better than the incumbent);
    # without it no route is re-solved and the incumbent stays
    t0 = time.perf_counter()
    t_end = t0 + time_cap
    info: dict = {}
    if not applicable(spec, ctx):
        return Result(None, info={"skipped": "not applicable"})
    pool = segment_pool(ctx, spec, t_end, max(MAX_STATES, int(STATES_PER_S * time_cap)))
    info["pool_s"] = time.perf_counter() - t0
    if pool is None:
        return Result(None, info={"skipped": "pool too large", **info})
    info["segments"], info["states"] = len(pool), pool.states
    M = Master(pool)
    const = pool.const
    lb = -math.inf
    rounds = 0
    red = None

    def done() -> bool:
        return ub is not None and lb >= ub * (1 - gap) - 1e-9

    last_lp = None
    while time.perf_counter() < t_end and not done():
        lp, red_lp = M.solve_lp(t_end)
        if lp is None:  # out of time: the last fully priced LP stands
            break
        red = red_lp
        lb, last_lp = max(lb, lp + const), lp + const
        rounds += 1
        if ub is not None:
            red = M.fix(red, ub - (lp + const))
        if done():
            break
        cuts = M.sep_conn()
        if not cuts:
            cuts = M.sep_subset_rows()
        if not cuts:
            break
        M.add_cuts(cuts)
    info.update(lp_rounds=rounds, cuts=len(M.cuts), lp_bound=lb, lp_s=time.perf_counter() - t0)
    bound = lb if np.isfinite(lb) else None
    res = Result(bound, info=info)
    if done() or red is None or ub is None or time.perf_counter() >= t_end:
        return _cap(res, ub)

    # the fixed pool's chains (`chains`): the relaxation's optimum within a room over the LP
    # that doubles up to the incumbent's, then every chain below the target with its coupled bound;
    # the chains that undercut the target, least bound first, are solved exactly (`structure`: the
    # arc model held to the chain, when a segment is too long to order exactly)
    red = M.fix(red, ub - last_lp)
    info["pool_fixed"] = len(M.pool)
    curves = Curves(ctx, spec)
    exact: dict[tuple[int, ...], float] = {}  # chains solved: their bounds
    labels: dict[tuple[int, int, int], tuple | None] = {}  # segments' Pareto orderings
    room = min(ub - last_lp, ROOM0 * abs(ub))
    while not done() and time.perf_counter() < t_end:
        full_room = ub - last_lp
        room = min(room, full_room)
        ch = chains.build(M.pool, red, room, t_end)
        if ch is None:
            info["chains"] = f"too many states within {room:.3g} h, or out of time"
            break
        info.update(chain_room=room, chain_states=len(ch.keys))
        reach = last_lp + room  # every chain of relaxed cost up to here is in ch
        if ch.best + const > reach + 1e-9:  # no chain within the room: the room is a bound
            lb = max(lb, min(reach, ub))
            room *= 2
            continue
        lb = max(lb, ch.best + const)
        info["relaxed_opt"] = ch.best + const
        while not done() and time.perf_counter() < t_end:
            target = min(ub * (1 - gap), reach)
            cs = chains.below(M.pool, red, room, ch, target - const, t_end)
            if cs is None:
                info["chains"] = "too many below the target"
                break
            lbs = [max(c + const, chains.coupled(M.pool, ks, curves, spec.b0) + const,
                       exact.get(tuple(ks), -math.inf)) for c, ks in cs]
            info.update(chains_below=len(cs))
            todo = [i for i in np.argsort(lbs) if lbs[i] < target and tuple(cs[i][1]) not in exact]
            if not todo or len(exact) >= MAX_EVAL:
                lb = max(lb, min([target] + lbs))
                break
            ks = cs[todo[0]][1]
            segs = [(int(M.pool.src[k]), int(M.pool.snk[k]), int(M.pool.S[k])) for k in ks]
            labs = [labels.setdefault(sg, segment_labels(ctx, spec, M.pool, sg)) for sg in segs]
            b, val = None, None
            if all(lab is not None for lab in labs):  # the chain solved exactly over its orderings
                if any(not len(lab[1]) for lab in labs):
                    b = ub
                else:
                    r = chains.exact([lab[0] for lab in labs], [sg[1] - 1 for sg in segs[:-1]], curves,
                                          spec.b0, ub - const, t_end)
                    if r is None:
                        break
                    b = r[0] + const
                    orders = None if r[1] is None else [lab[1][i] for lab, i in zip(labs, r[1])]
                    if orders is not None and structure is not None:  # its route, chargers and all
                        val = structure(allowed_arcs(spec, M.pool, segs, orders))[1]
            elif structure is not None:
                b, val = structure(allowed_arcs(spec, M.pool, segs))
            exact[tuple(ks)] = b if b is not None else -math.inf
            if val is not None and val < ub - 1e-9:
                ub = val
                res.value = val
        if info.get("chains") or len(exact) >= MAX_EVAL or reach >= ub * (1 - gap) - 1e-9:
            break
        room *= 2  # chains beyond the room may still undercut the target
    info.update(evaluated=len(exact), chains_s=time.perf_counter() - t0)
    res.bound = lb
    return _cap(res, ub)


def _cap(res: Result, ub: float | None) -> Result:
    if res.bound is not None and ub is not None:
        res.bound = min(res.bound, ub)
    return res
