"""One truck alone: the formulations in a portfolio, each given a share of the time.

Flexible trucks that start away from a charger get the charge classes of the segment model and
the arc model, in the order their number of charges suggests; others get the arc model, per
option first and then aggregated. The better route and the larger bound are reported.
"""
from __future__ import annotations

from dataclasses import replace

from ..core.deadline import Deadline
from ..core.result import SolveResult
from .arc_model import Model
from .budget import ARC_FIRST, MIN_SOLVE_S, PORTFOLIO_FIRST, SEG_FIRST
from .charge_classes import solve_segments
from .context import Ctx
from .segments import eligible
from .specs import min_charges, n_deliveries, n_options, tour_k_min
from .types import FULL_DFJ, Settings, TruckSpec


def _better(r1: SolveResult, r2: SolveResult) -> bool:
    """r2 has a route no worse than r1's (or r1 has none)."""
    return r2.objective is not None and (r1.objective is None or r2.objective <= r1.objective + 1e-9)


def solve_truck(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float,
                hints: dict[int, list] | None = None) -> tuple[Model, SolveResult]:
    """One truck alone; returns the model holding the best route, and the result.

    Flexible trucks that start away from a charger and must charge (k_min ≥ 1) get the segment
    model's charge classes: alone with more than FULL_DFJ deliveries, else for SEG_FIRST of the
    time before the arc model. When a charge-free route may be optimal (k_min = 0) the arc model
    goes first (ARC_FIRST), then the classes. Others get the arc portfolio (`solve_arc`).
    """
    if settings.formulation not in ("auto", "segments") or not eligible(spec, ctx):
        return solve_arc(ctx, spec, settings, time_left, hints)
    budget = Deadline(time_left)
    k_min = max(min_charges(spec), tour_k_min(spec))

    def segments(seconds: float, hints_):
        model = Model(ctx, [spec], [], replace(settings, formulation="auto"))
        return model, solve_segments(ctx, spec, settings, seconds, hints_, k_min, model)

    def arc(seconds: float, hints_):
        return solve_arc(ctx, spec, settings, seconds, hints_)

    if settings.formulation == "segments" or (k_min > 0 and n_deliveries(spec) > FULL_DFJ):
        return segments(time_left, hints)
    first, second = (segments, arc) if k_min > 0 else (arc, segments)
    m1, r1 = first(time_left * (SEG_FIRST if k_min > 0 else ARC_FIRST), hints)
    if r1.status in ("optimal", "infeasible") or budget.passed(MIN_SOLVE_S):
        return m1, r1
    if r1.objective is not None:
        hints = {spec.index: m1.extract()[0].arcs()}
    m2, r2 = second(max(0.05, budget.left()), hints)
    bounds = [b for b in (r1.bound, r2.bound) if b is not None]
    pick_m, pick = (m2, r2) if _better(r1, r2) else (m1, r1)
    if pick.objective is not None and bounds:
        pick = pick.with_(bound=min(pick.objective, max(bounds)))
        if pick.proven(settings.mip_gap):
            pick = pick.with_(status="optimal")
    elif r2.status == "infeasible":
        return m2, r2
    return pick_m, pick


def solve_arc(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float,
              hints: dict[int, list] | None = None) -> tuple[Model, SolveResult]:
    """The arc model alone. Flexible trucks ('auto'): the per-option model first; if it has not
    proven optimality within PORTFOLIO_FIRST of the time, the aggregated model warm-started from
    the best route so far; the better route and the larger of the two (valid) bounds win."""
    if not (settings.formulation in ("auto", "segments") and spec.flexible
            and n_options(spec) <= settings.disagg_max_options):
        model = Model(ctx, [spec], [], settings)
        return model, model.solve(time_left, hints=hints)
    budget = Deadline(time_left)
    m1 = Model(ctx, [spec], [], replace(settings, formulation="disagg"))
    r1 = m1.solve(time_left * PORTFOLIO_FIRST, hints=hints)
    if r1.status in ("optimal", "infeasible") or budget.passed(0.05):
        return m1, r1
    hints = {spec.index: m1.extract()[0].arcs()} if r1.objective is not None else None
    m2 = Model(ctx, [spec], [], replace(settings, formulation="agg"))
    r2 = m2.solve(max(0.05, budget.left()), hints=hints)
    bounds = [b for b in (r1.bound, r2.bound) if b is not None]
    if r2.status == "infeasible":
        return m2, r2
    pick_m, pick = (m2, r2) if _better(r1, r2) else (m1, r1)
    out = pick.with_(bound=max(bounds) if bounds else None, runtime=r1.runtime + r2.runtime)
    if out.proven(settings.mip_gap, slack=0.0):
        out = out.with_(status="optimal")
    return pick_m, out


def diagnose(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float) -> str:
    """Why truck `spec` has no plan: its maximum duration (if a plan exists without it), or energy."""
    truck = ctx.inst.trucks[spec.index]
    if spec.max_finish is not None:
        m = Model(ctx, [spec], [], settings, relax_duration=True)
        r = m.solve(time_left) if time_left >= MIN_SOLVE_S else None
        if r is not None and r.has_solution:
            return (f"truck {truck.id}: max_duration_h = {spec.max_finish:g} cannot be met "
                    f"(the conservative plan needs {r.objective:.4g} h)")
        if r is None or not r.status == "infeasible":  # not told apart in the time left
            return (f"truck {truck.id}: no plan meets max_duration_h = {spec.max_finish:g} and keeps the battery "
                    f"above min_energy_kwh = {spec.bmin:g} under α = {ctx.alpha:g} with at most {settings.K} "
                    f"charger stop(s) per leg")
    return (f"truck {truck.id}: no plan keeps the battery above min_energy_kwh = {spec.bmin:g} under α = "
            f"{ctx.alpha:g} with at most {settings.K} charger stop(s) per leg within {spec.horizon:g} h")
