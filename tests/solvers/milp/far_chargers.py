"""One flexible truck whose chargers lie far from its deliveries (California 1T20S in small), and
its reference optimum: the arc model alone (formulation "disagg"), solved to optimality. Shared by
the segment, set-partitioning and chain tests."""
import functools

import numpy as np

from etruck_opt.solvers import solve_instance
from tests.solvers.milp.builders import instance, network, truck

CCCV = {"type": "cccv", "peak_kw": 50.0, "floor_kw": 25.0, "efficiency": 0.85}


@functools.lru_cache(maxsize=None)
def cluster(seed: int, n: int, battery: float):
    """Deliveries over 60 × 60 km, two chargers 75–80 km away (1 kWh/km, 60 km/h), α = 1.2 and
    the reachable-charger rule: California 1T20S in small (every delivery keeps a reserve)."""
    rng = np.random.default_rng(seed)
    pts = {"o": (30.0, 30.0)}
    pts.update({f"d{i}": tuple(rng.uniform(0, 60, 2)) for i in range(n)})
    pts["k0"] = (30.0 + 80.0, 30.0 + rng.uniform(-10, 10))
    pts["k1"] = (30.0 - 75.0, 30.0 + rng.uniform(-10, 10))
    return _instance(pts, n, battery, f"cluster-{seed}")


@functools.lru_cache(maxsize=None)
def strip(seed: int, n: int = 6, battery: float = 140.0, span: float = 90.0):
    """Deliveries along a 90 km strip, chargers 45 km off it: the optimum charges twice."""
    rng = np.random.default_rng(seed)
    pts = {"o": (0.0, 0.0)}
    pts.update({f"d{i}": (float(rng.uniform(0, span)), float(rng.uniform(-15, 15))) for i in range(n)})
    pts["k0"], pts["k1"] = (span / 3, 45.0), (2 * span / 3, -45.0)
    return _instance(pts, n, battery, f"strip-{seed}")


def _instance(pts: dict, n: int, battery: float, name: str):
    names = list(pts)
    P = np.array([pts[v] for v in names])
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
    t = (d / 60.0 + 1e-3 * (d > 0)).tolist()
    chargers = [{"node": k, "ports": 1, "curve": CCCV} for k in ("k0", "k1")]
    dels = [f"d{i}" for i in range(n)]
    return instance(network(names, t, d.tolist()), chargers,
                    [truck("T0", "o", dels, battery=battery, bmin=10.0, order="flexible", end="o")],
                    alpha=1.2, unloading=0.1, require=True, name=name)


@functools.lru_cache(maxsize=None)
def reference(inst):
    """The optimal plan of the arc model alone (formulation "disagg")."""
    ref = solve_instance(inst, "milp", time_limit=120, mip_gap=1e-6, formulation="disagg")
    assert ref.status == "optimal"
    return ref


def truck_spec(inst):
    """(context, flexible spec of truck 0, its least number of charges on any tour)."""
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.specs import flexible_spec, tour_k_min
    from etruck_opt.solvers.milp.types import Settings

    ctx = Ctx(inst, Settings(mip_gap=1e-6))
    spec, why = flexible_spec(ctx, 0)
    assert spec is not None, why
    return ctx, spec, tour_k_min(spec)


CASES = [(cluster, (5, 7, 210.0)), (cluster, (2, 7, 210.0)), (cluster, (0, 9, 230.0)), (strip, (3,))]


def route_segments(inst, plan, ctx, spec, pool) -> list[tuple[int, int, int]]:
    """A plan's route cut at its charges: (source, sink, delivery bits) in the pool's numbering."""
    bit = {spec.stops[p].node: i for i, p in enumerate(pool.dels)}
    ch = {int(c): k + 1 for k, c in enumerate(ctx.charger_nodes)}
    pieces, src, S = [], 0, 0
    for step in plan.routes[0].steps:
        v = inst.network.index[step.node]
        if step.kind == "charge":
            pieces.append((src, ch[v], S))
            src, S = ch[v], 0
        elif step.kind == "unload":
            S |= 1 << bit[v]
    pieces.append((src, pool.nc + 1, S))
    return pieces
