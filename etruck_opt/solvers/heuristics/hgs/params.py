"""The parameters of the hybrid genetic search (population sizes, neighbourhood width, restarts)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HGSParams:
    """Population and search settings of `hgs.solve`, after Vidal's HGS-CVRP.

    mu: survivors kept after a selection; lam: offspring added before the next one; n_elite: the
    best individuals protected from diversity pressure; n_close: neighbours of the broken-pairs
    diversity measure; granular: each customer's nearest customers tried by the local search;
    restart_after: iterations without a new best before the population restarts; max_iterations:
    stop after this many offspring (None: only the deadline stops it); initial: individuals built
    before the first selection, within `initial_work` times the DP runs of the start's education
    (at least `initial_min_work`), `random_share` of them from random giant tours, the others from
    perturbed sweeps; swap_star: use SWAP*; filter_ratio: a
    move is priced exactly only when its lower bound rises by less than this share of the routes'
    charging overhead (1: whenever the bound allows an improvement); crossover_share: offspring
    made by crossover + split, the others by ruin and recreate of one parent (a share of the
    search's work, DP runs, rather than of the offspring: crossover children cost a full education
    at scale). Nothing depends on the clock, so a seed fixes the trajectory and a deadline only cuts it.
    """

    mu: int = 25
    lam: int = 40
    n_elite: int = 4
    n_close: int = 5
    granular: int = 12
    restart_after: int = 1500
    max_iterations: int | None = None
    initial: int = 50
    initial_work: float = 0.25
    initial_min_work: int = 5000
    random_share: float = 0.25
    swap_star: bool = True
    filter_ratio: float = 0.05
    crossover_share: float = 0.3
