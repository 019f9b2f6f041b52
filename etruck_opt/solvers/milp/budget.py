"""How the MILP shares its time limit: every share and reserve in one place.

Each stage gets a `Deadline` (`core.deadline`) carved from what is left; the values below say how
much. Work caps that are not time (DP states, chains) stay with their algorithm (`setpart/`).
"""
from __future__ import annotations

# one truck alone (`portfolio`)
PORTFOLIO_FIRST = 0.3  # the per-option arc model's share before the aggregated one
SEG_FIRST = 0.25  # k_min ≥ 1, ≤ FULL_DFJ deliveries: the segment model's share before the arc model
ARC_FIRST = 0.4  # k_min = 0: the arc model's share before the segment model
DFJ_SHARE = 0.15  # at most this share of an arc-model solve separates subtour rows on the LP

# charge classes of a flexible truck (`charge_classes`)
INC_SHARE = 0.1  # the incumbent: the hint order re-solved in the arc model
SETPART_SHARE = 0.8  # the set-partitioning bound (`setpart`), before the classes
SETPART_MIN_S = 20.0  # the set-partitioning bound runs only with at least this much time
DFJ_SEG_SHARE = 0.15  # share of a class's time for its LP cut rounds
SEG_ORDER_S = 2.0  # seconds kept back for re-solving a segment model's route in the arc model
CHAIN_S = 5.0  # seconds at most for the arc model held to one chain of the set-partitioning bound

# MIP-start orders (`hints`)
HINT_SHARE = 0.15  # share of the time limit for the OR-Tools order search
HINT_MAX_S = 4.0  # and at most this many seconds
HINT_MIN_S = 1.0  # no order search with less than this (the incumbent's own order serves short limits)

# fleet port capacity (`ports`)
EXACT_SHARE = 0.25  # an exact component gets at most this share of the time limit (at least EXACT_MIN_S)
EXACT_MIN_S = 5.0
REPLAN_SHARE = 0.05  # one truck re-planned around the others: this share of the time limit + REPLAN_EXTRA_S
REPLAN_EXTRA_S = 1.0
IMPROVE_RESERVE = 0.03  # share of the time limit kept free at the end of the improvement pass (at least 1 s)
LATE_SHARE = 0.25  # heavy contention: this share of the time limit is kept from the port loop for the trucks
# the replay finds late (`late`: each re-planned around the others' replayed port use)

# the anytime driver (`driver`)
INCUMBENT_SHARE = 0.2  # share of the time for the trucks' incumbents (flexible orders improved on the exact cost)
MIN_SOLVE_S = 0.15  # no MILP is started with less time than this left (its model alone takes about as long)
NO_INCUMBENT_WEIGHT = 4.0  # a truck without an incumbent gets this many shares of the time left
FINISH_RESERVE_S = 0.15  # kept back for the plan's actions and nominal replay: this, plus per truck
FINISH_PER_TRUCK_S = 0.003
TOUR_K_SHARE = 0.1  # the minimum-energy-tour bound on charger stops: this share of the time limit,
TOUR_K_MAX_S = 2.0  # and at most this many seconds
DECOUPLED_SHARE = 0.6  # with ports to share: at most this share of the time for the trucks alone,
PORT_PER_TRUCK_S = 0.04  # less when the port loop would then have under this per truck (its in-order DP
# re-plan of every truck, and a re-plan and a fleet replay for each late one: docs/benchmarks.md),
DECOUPLED_MIN_SHARE = 0.3  # but never under this share
