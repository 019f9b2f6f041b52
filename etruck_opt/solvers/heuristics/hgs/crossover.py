"""Ordered crossover (OX) of two giant tours: a random slice of the first parent, the remaining
deliveries in the order of the second, read cyclically after the slice."""
from __future__ import annotations

import random
from typing import Sequence


def ordered_crossover(a: Sequence[int], b: Sequence[int], rng: random.Random) -> list[int]:
    """One OX child of the giant tours `a` and `b` (same deliveries, any order)."""
    n = len(a)
    if n < 2:
        return list(a)
    i, j = sorted(rng.sample(range(n + 1), 2))
    if j - i == n:
        return list(a)
    child: list[int | None] = [None] * n
    child[i:j] = a[i:j]
    taken = set(a[i:j])
    pos = j % n
    for k in range(n):
        c = b[(j + k) % n]
        if c in taken:
            continue
        child[pos] = c
        pos = (pos + 1) % n
    return [int(c) for c in child]  # type: ignore[arg-type]
