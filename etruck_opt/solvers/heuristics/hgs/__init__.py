"""Hybrid genetic search (after Vidal's HGS-CVRP) over the pooled deliveries, on the exact route cost."""
from .individual import Individual
from .orders import hgs_orders
from .params import HGSParams
from .population import Population
from .solver import HGS, HGSResult

__all__ = ["HGS", "HGSParams", "HGSResult", "Individual", "Population", "hgs_orders"]
