"""The routing–charging MILP (Pyomo + HiGHS): `plan_milp(inst, **options)` → `Plan`."""
from .driver import plan_milp, solve_milp
from .types import Settings

__all__ = ["Settings", "plan_milp", "solve_milp"]
