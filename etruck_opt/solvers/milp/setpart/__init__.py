"""The set-partitioning lower bound for flexible trucks: segment pool, master LP, chains."""
from .bound import Result, setpart_bound

__all__ = ["Result", "setpart_bound"]
