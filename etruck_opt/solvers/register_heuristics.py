"""Register the heuristic planners ("nn2opt", "nn2opt+", "ortools", "construct") with
`etruck_opt.solvers.register_method`. Call `register()` once (the solvers package does)."""
from __future__ import annotations


def register() -> None:
    from . import register_method
    from .heuristics import PLANNERS

    for name, fn in PLANNERS.items():
        register_method(name, fn)
