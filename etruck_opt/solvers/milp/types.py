"""The MILP's data: charger options per arc, stops, one truck's model data, settings, and the
typed solution a model gives back (legs, charges, port visits)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from ...errors import SolverError
from ..core.options import Option
from ..core.pwl import DEFAULT_TOL_FRAC
from ..core.windows import PORT_SEP  # noqa: F401  (re-exported: the model and the port loop use it)

FULL_DFJ = 8  # flexible trucks with at most this many deliveries get every subtour cut
EPS_KWH = 1e-5  # arrival energies stay this much above b_min (the simulator's check is strict)
INF = math.inf


@dataclass
class Stop:
    """A stop of a truck's model: its node, kind, unloading hours and reachable-charger energy."""

    node: int  # network index (-1: virtual sink)
    kind: str  # start | delivery | end | sink
    unload: float = 0.0
    mask_lb: float = 0.0  # extra energy on arrival (reachable-charger rule), any order
    mask_lb_last: float | None = None  # flexible: the (smaller) requirement when it is the last delivery


@dataclass
class TruckSpec:
    """One truck's model data: stops, the options of every arc, battery, start state and limits."""

    index: int  # truck index in the instance
    stops: list[Stop]
    arcs: dict[int, list[tuple[int, list[Option]]]]
    terminal: int  # stop whose completion is the truck's finish
    flexible: bool
    cap: float
    bmin: float
    b0: float
    t0: float = 0.0
    max_finish: float | None = None
    horizon: float = 200.0
    start_charger: int = -1  # re-planning: the truck holds a port at its start and may charge first
    blocked: dict[int, list[tuple[float, float, float]]] = field(default_factory=dict)  # charger → no free
    # port in (open, close), the last truck that starts charging inside having arrived at `last`
    wait_ok: bool = False  # with `blocked`: may wait for a port (else charge only in free windows)
    empty: bool = False  # nothing to do
    k_min_tour: int | None = None  # cache of cuts.min_charges_tour (flexible, > FULL_DFJ deliveries)


@dataclass
class Settings:
    """The MILP's options (charger stops per leg, discrete durations, ports, time, gap, HiGHS)."""

    K: int = 2
    discrete: bool = False
    port_capacity: bool = True
    time_limit: float = 60.0
    mip_gap: float = 1e-4
    threads: int = 1
    seed: int = 0
    verbose: bool = False
    tol_frac: float = DEFAULT_TOL_FRAC
    respect_mask: bool = True
    max_exact: int = 6  # port conflicts among at most this many trucks are solved exactly (else repaired)
    disagg_max_options: int = 1500  # trucks with at most this many arc options get the per-option model
    formulation: str = "auto"  # auto (flexible: segments / per-option model, then aggregated) | agg | disagg | segments


@dataclass(frozen=True)
class ChargeVisit:
    """One planned charge: the charger, its target level or commanded duration, and model times."""

    charger: int
    target: float
    command_h: float | None
    wait: float
    A: float  # arrival at the charger (model time)
    S: float  # start of charging
    E: float  # end of charging
    slot: tuple[int, int, int]  # (truck index, stop position, slot number)


@dataclass(frozen=True)
class Leg:
    """One arc of a route: from stop p to stop q by `option`, with its charges."""

    p: int
    q: int
    option: Option
    charges: tuple[ChargeVisit, ...]


class PortVisit(NamedTuple):
    """A charger visit holding a port from S to E (model times) in the slot `slot`."""

    charger: int
    S: float
    E: float
    slot: tuple[int, int, int]


@dataclass(frozen=True)
class TruckSolution:
    """One truck's route as a model solved it: legs, port visits, finish time, start charge."""

    truck: int
    legs: tuple[Leg, ...]
    visits: tuple[PortVisit, ...]
    finish: float
    start_target: float | None = None

    def arcs(self) -> list[tuple[int, int]]:
        """The route's (p, q) stop pairs, a MIP start for the same truck."""
        return [(leg.p, leg.q) for leg in self.legs]


def check_options(mode: str | None, time_limit: float | None, max_chargers_per_leg: int, extra: dict,
                  allowed: set[str] | frozenset[str]) -> None:
    """The options every MILP (per-truck and pool) takes, checked alike: a bad one raises SolverError
    naming it; `allowed`: the extra option names this MILP knows."""
    if max_chargers_per_leg not in (0, 1, 2):
        raise SolverError(f"must be 0, 1 or 2 (got {max_chargers_per_leg})", "max_chargers_per_leg", "milp")
    if mode not in (None, "sequential", "flexible"):
        raise SolverError(f"must be 'sequential' or 'flexible' (got {mode!r})", "mode", "milp")
    if time_limit is None or time_limit <= 0:
        raise SolverError(f"must be > 0 (got {time_limit})", "time_limit", "milp")
    unknown = set(extra) - set(allowed)
    if unknown:
        raise SolverError(f"unknown option(s): {', '.join(sorted(unknown))}", "options", "milp")
