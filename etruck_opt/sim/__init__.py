"""The simulator: engine (events, trucks, ports), actions (feasibility), env (Gymnasium), metrics."""
from .engine import Simulator  # noqa: F401
