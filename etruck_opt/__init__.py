"""etruck-opt: routing and charging fleets of electric trucks under uncertainty.

Importing the package registers the Gymnasium environment `etruck_opt/Fleet-v0`.
"""
from .registration import ENV_ID  # noqa: F401  (registers the environment)

__version__ = "0.1.0"
