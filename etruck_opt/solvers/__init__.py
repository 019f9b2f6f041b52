"""Planners by name: `solve_instance(inst, method=...)` returns a `Plan` (etruck_opt.plan).

Methods register in `METHODS` (name → callable(inst, **options) -> Plan); "milp" is the
Pyomo + HiGHS routing–charging model of `milp_common` (sequential and flexible order).
Other planners (e.g. "nn2opt", "ortools") add themselves with `register_method`.
"""
from __future__ import annotations

from typing import Any, Callable

from ..errors import SolverError

METHODS: dict[str, Callable[..., Any]] = {}


def register_method(name: str, fn: Callable[..., Any]) -> None:
    METHODS[name] = fn


def _milp(inst: Any, *, mode: str | None = None, time_limit: float = 60.0, mip_gap: float = 1e-4,
          threads: int = 1, seed: int = 0, verbose: bool = False, port_capacity: bool = True,
          discrete: bool = False, max_chargers_per_leg: int = 2, **extra: Any) -> Any:
    from .milp_common import Settings, solve_milp

    if max_chargers_per_leg not in (0, 1, 2):
        raise SolverError(f"max_chargers_per_leg must be 0, 1 or 2 (got {max_chargers_per_leg})")
    if mode not in (None, "sequential", "flexible"):
        raise SolverError(f"mode must be 'sequential' or 'flexible' (got {mode!r})")
    if time_limit is None or time_limit <= 0:
        raise SolverError(f"time_limit must be > 0 (got {time_limit})")
    unknown = set(extra) - {"tol_frac", "respect_mask", "max_exact", "formulation"}
    if unknown:
        raise SolverError(f"unknown option(s) for milp: {', '.join(sorted(unknown))}")
    if extra.get("formulation", "auto") not in ("auto", "agg", "disagg", "segments"):
        raise SolverError(f"formulation must be auto, agg, disagg or segments (got {extra['formulation']!r})")
    settings = Settings(K=int(max_chargers_per_leg), discrete=bool(discrete), port_capacity=bool(port_capacity),
                        time_limit=float(time_limit), mip_gap=float(mip_gap), threads=int(threads), seed=int(seed),
                        verbose=bool(verbose), **extra)
    try:
        import pyomo.environ  # noqa: F401
        from pyomo.contrib.appsi.solvers import Highs
    except ImportError as exc:  # pragma: no cover - dependency problem
        raise SolverError(f"the milp method needs pyomo and highspy: {exc}") from None
    if not Highs().available():  # pragma: no cover
        raise SolverError("HiGHS is not available to pyomo (pip install highspy)")
    return solve_milp(inst, settings, mode=mode, method="milp")


register_method("milp", _milp)


def solve_instance(inst: Any, method: str = "milp", *, mode: str | None = None, time_limit: float = 60.0,
                   mip_gap: float = 1e-4, threads: int = 1, seed: int = 0, verbose: bool = False,
                   port_capacity: bool = True, discrete: bool = False, max_chargers_per_leg: int = 2,
                   **extra: Any) -> Any:
    """Plan the instance with `method`; never raises on infeasibility (status 'infeasible')."""
    fn = METHODS.get(method)
    if fn is None:
        raise SolverError(f"unknown method {method!r} (known: {', '.join(sorted(METHODS))})")
    return fn(inst, mode=mode, time_limit=time_limit, mip_gap=mip_gap, threads=threads, seed=seed,
              verbose=verbose, port_capacity=port_capacity, discrete=discrete,
              max_chargers_per_leg=max_chargers_per_leg, **extra)


from .register_heuristics import register as _register_heuristics  # noqa: E402

_register_heuristics()
