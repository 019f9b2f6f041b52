"""The MILP of a delivery pool: set partitioning over routes (`driver.plan_pool_milp`), columns bounded
by a relaxed labelling (`relaxed`), LP and integer master (`master`), subset orders (`orders`) and the
exact charging of the routes found (`charging`)."""
from .driver import plan_pool_milp

__all__ = ["plan_pool_milp"]
