"""Planners: `solve_instance(inst, method=...)` → `Plan`; the names live in `registry`."""
from .registry import METHODS, method_names, register_method, solve_instance

__all__ = ["METHODS", "method_names", "register_method", "solve_instance"]
