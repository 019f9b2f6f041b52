"""What every planner shares: the fleet's matrices, charger-option screening, time budgets, results."""
from .deadline import Deadline
from .fleet import FleetData
from .result import SolveResult

__all__ = ["Deadline", "FleetData", "SolveResult"]
