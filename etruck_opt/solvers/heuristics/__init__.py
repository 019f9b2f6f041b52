"""Heuristics on delivery orders: the label DP route cost, the routing problem, construction, local
search, OR-Tools routing with charge copies, and the order layer (`ortools_orders`) that combines
them; `routes` turns unit routes into plan steps and instances. The planners are in
`etruck_opt.solvers.planners`."""
from .construct import construct_routes
from .orders import OrderSearch, charging_reserve_s, ortools_orders
from .ortools import RoutingResult, charge_copies, curve_ceilings, solve_routing
from .problem import Problem, Unit
from .route_cost import RouteCost
from .routes import assign_routes, dp_steps, dp_truck_routes, routed_instance
from .search import Search
from .vehicles import Vehicle, fleet_value, pool_vehicle_count, vehicles_of

__all__ = [
    "OrderSearch", "Problem", "RouteCost", "RoutingResult", "Search", "Unit", "Vehicle", "assign_routes",
    "charge_copies", "charging_reserve_s", "construct_routes", "curve_ceilings", "dp_steps", "dp_truck_routes",
    "fleet_value", "ortools_orders", "pool_vehicle_count", "routed_instance", "solve_routing", "vehicles_of",
]
