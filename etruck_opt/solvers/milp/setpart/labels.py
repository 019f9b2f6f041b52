"""Exact orderings of one segment: its Pareto-optimal labels (time, α-energy, nominal energy,
requirement), and the arcs a chain of segments allows in the arc model."""
from __future__ import annotations

import math

import numpy as np

from ..context import Ctx
from ..types import TruckSpec
from .pool import Pool

MAX_LABEL_DELIVERIES = 12  # segments ordered exactly (Pareto labels) up to this many deliveries


def segment_labels(ctx: Ctx, spec: TruckSpec, pool: Pool, seg: tuple[int, int, int]
                   ) -> tuple[np.ndarray, list[tuple[int, ...]]] | None:
    """The Pareto-optimal orderings of segment (src, snk, S): rows (driving hours, nominal energy, α-requirement
    on leaving the source, as in `segment_pool` but of one ordering each) and the orderings (delivery stop
    indices). None beyond MAX_LABEL_DELIVERIES deliveries."""
    a, b, S = seg
    stops, nc = spec.stops, pool.nc
    members = [pool.dels[i] for i in range(len(pool.dels)) if (S >> i) & 1]
    if len(members) > MAX_LABEL_DELIVERIES:
        return None
    u = stops[0].node if a == 0 else int(ctx.charger_nodes[a - 1])
    to_end = b == nc + 1
    v = stops[spec.terminal].node if to_end else int(ctx.charger_nodes[b - 1])
    budget = (spec.b0 if a == 0 else spec.cap) - spec.bmin
    need = stops[spec.terminal].mask_lb if to_end else 0.0
    Eh, En, Tt = ctx.energy_alpha, ctx.energy, ctx.time
    if not members:
        return np.array([[Tt[u, v], En[u, v], Eh[u, v] + need]]), [()]
    dn = [stops[p].node for p in members]
    mask = [stops[p].mask_lb for p in members]
    mend = [stops[p].mask_lb if stops[p].mask_lb_last is None else stops[p].mask_lb_last for p in members]
    m, full = len(members), (1 << len(members)) - 1
    level: dict[tuple[int, int], list] = {}
    for k, d in enumerate(dn):  # label: (time, α-energy, nominal energy, requirement so far, order)
        if Eh[u, d] <= budget and np.isfinite(Tt[u, d]):
            level[(1 << k, k)] = [(float(Tt[u, d]), float(Eh[u, d]), float(En[u, d]), -math.inf, (k,))]
    final = []
    while level:
        nxt: dict[tuple[int, int], list] = {}
        for (Sm, last), labs in level.items():
            for t, cE, cN, rq, order in labs:
                if Sm == full:
                    E = cE + Eh[dn[last], v]
                    req = max(rq, cE + (mend if to_end else mask)[last], E + need)
                    if req <= budget and np.isfinite(E) and np.isfinite(Tt[dn[last], v]):
                        final.append((t + float(Tt[dn[last], v]), cN + float(En[dn[last], v]), req, order))
                    continue
                rq2 = max(rq, cE + mask[last])
                if rq2 > budget:
                    continue
                for j in range(m):
                    e2 = cE + Eh[dn[last], dn[j]]
                    if (Sm >> j) & 1 or e2 > budget:
                        continue
                    nxt.setdefault((Sm | 1 << j, j), []).append(
                        (t + float(Tt[dn[last], dn[j]]), float(e2), cN + float(En[dn[last], dn[j]]), rq2, order + (j,)))
        level = {key: _pareto(labs, 4) for key, labs in nxt.items()}
    final = _pareto(final, 3)
    if not final:
        return np.zeros((0, 3)), []
    return np.array([f[:3] for f in final]), [tuple(members[k] for k in f[3]) for f in final]


def _pareto(labs: list, dims: int) -> list:
    """The labels not dominated in their first `dims` entries (all ≤, one <; ties keep the first)."""
    labs = sorted(labs, key=lambda x: x[:dims])
    out: list = []
    for x in labs:
        if not any(all(y[d] <= x[d] for d in range(dims)) for y in out):
            out.append(x)
    return out


def allowed_arcs(spec: TruckSpec, pool: Pool, segs: list[tuple[int, int, int]],
             orders: list[tuple[int, ...]] | None = None) -> dict[int, set]:
    """The arc options (stop p → {(stop q, chargers)}) of the routes that follow the chain `segs`:
    each segment's deliveries in any order (or in `orders`, one per segment), joined through the
    chargers between them."""
    out: dict[int, set] = {}
    prev, pending = [0], ()

    def link(A, B, chs: tuple) -> None:
        for p in A:
            out.setdefault(p, set()).update((q, chs) for q in B if q != p)

    for j, (a, b, S) in enumerate(segs):
        members = list(orders[j]) if orders is not None else \
            [pool.dels[i] for i in range(len(pool.dels)) if (S >> i) & 1]
        if members:
            if orders is None:
                link(prev, members, pending)
                link(members, members, ())
                prev = members
            else:
                link(prev, members[:1], pending)
                for x, y in zip(members, members[1:]):
                    link([x], [y], ())
                prev = members[-1:]
            pending = ()
        if b <= pool.nc:
            pending = pending + (b - 1,)
    link(prev, [spec.terminal], pending)
    return out
