"""The set-partitioning lower bound for flexible trucks: segment pool (`pool`), master LP (`master`),
chains (`chains`), exact segment orderings (`labels`); `bound.setpart_bound` combines them."""
from .bound import Result, setpart_bound

__all__ = ["Result", "setpart_bound"]
