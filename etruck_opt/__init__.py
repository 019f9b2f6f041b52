"""etruck-opt: routing and charging fleets of electric trucks under uncertainty."""

__version__ = "0.1.0"
