"""Breakpoints of a station's charging curve for the MILP: T(b), the hours to charge from empty to b.

Linear and piecewise-linear curves are represented exactly (their own knots, cropped to the
energy range a truck can be in). The CCCV curve is a smooth function, tabulated by
`etruck_opt.charging` on 2000 cells; for the MILP it is simplified greedily to a few chords so
that the *energy-equivalent* error — the horizontal distance between the chord curve and the
exact table, i.e. how much energy the model's T̂ and the true T disagree on at the same time —
stays below `tol_frac` × capacity (default `DEFAULT_TOL_FRAC`).

A `PWL` also knows its *runs*: maximal stretches of non-increasing slopes (concave runs) and of
non-decreasing slopes (convex runs). The MILP needs a binary only between runs: within a concave
run an objective that wants T(b_in) large fills the segments in order by itself, and within a
convex run an objective that wants T(b_out) small does (see `milp/builder.py`, `Builder.pwl_time`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ...charging import ChargingCurve

DEFAULT_TOL_FRAC = 0.0025  # the largest energy-equivalent error of the CCCV chords, as a share of capacity


@dataclass(frozen=True)
class PWL:
    """Piecewise-linear T(b) on knots b[0] < … < b[-1] (kWh) with values t (h)."""

    b: tuple[float, ...]
    t: tuple[float, ...]
    error_kwh: float = 0.0  # max energy-equivalent error against the exact table

    @property
    def slopes(self) -> tuple[float, ...]:
        """Hours per kWh on each segment between knots."""
        return tuple((t1 - t0) / (b1 - b0) for b0, b1, t0, t1 in zip(self.b, self.b[1:], self.t, self.t[1:]))

    @property
    def widths(self) -> tuple[float, ...]:
        """The kWh width of each segment between knots."""
        return tuple(b1 - b0 for b0, b1 in zip(self.b, self.b[1:]))

    def __call__(self, x: float) -> float:
        return float(np.interp(x, self.b, self.t))

    def runs(self, kind: str) -> list[list[int]]:
        """Segment indices grouped into maximal concave ('concave': slopes non-increasing) or
        convex ('convex': slopes non-decreasing) runs."""
        s = self.slopes
        out: list[list[int]] = [[0]] if s else []
        for k in range(1, len(s)):
            ok = s[k] <= s[k - 1] * (1 + 1e-12) if kind == "concave" else s[k] >= s[k - 1] * (1 - 1e-12)
            if ok:
                out[-1].append(k)
            else:
                out.append([k])
        return out

    def hinges(self) -> tuple[float, list[tuple[float, float]]]:
        """T(b) = t[0] + s0·(b − b[0]) + Σ c_k·max(0, b − b[k]): returns (s0, [(b_k, c_k)])."""
        s = self.slopes
        return s[0], [(self.b[k], s[k] - s[k - 1]) for k in range(1, len(s))]


def _crop(b: list[float], t: list[float], lo: float) -> tuple[list[float], list[float]]:
    """Knots restricted to [lo, b[-1]], with an interpolated first knot at lo."""
    if lo <= b[0]:
        return list(b), list(t)
    t_lo = float(np.interp(lo, b, t))
    k = int(np.searchsorted(b, lo, side="right"))
    bb, tt = [lo] + list(b[k:]), [t_lo] + list(t[k:])
    if len(bb) >= 2 and bb[1] - bb[0] < 1e-12 * max(1.0, abs(bb[-1])):
        del bb[1], tt[1]
    return bb, tt


def _simplify(b: np.ndarray, t: np.ndarray, tol: float) -> tuple[list[int], float]:
    """Greedy chord simplification of a monotone table: returns kept indices and the max error
    (energy-equivalent, kWh) of the chords against the table knots."""
    n = len(b)
    keep = [0]
    i = 0
    worst = 0.0
    while i < n - 1:
        best, best_err = i + 1, 0.0
        j = i + 2
        while j < n:
            bb, tt = b[i:j + 1], t[i:j + 1]
            # energy of the chord at the table's times, against the table's energy
            chord_b = bb[0] + (tt - tt[0]) * (bb[-1] - bb[0]) / (tt[-1] - tt[0])
            err = float(np.max(np.abs(chord_b - bb)))
            if err > tol:
                break
            best, best_err = j, err
            j += 1
        keep.append(best)
        worst = max(worst, best_err)
        i = best
    return keep, worst


@lru_cache(maxsize=256)
def curve_pwl(curve: ChargingCurve, capacity_kwh: float, lo_kwh: float = 0.0,
              tol_frac: float = DEFAULT_TOL_FRAC) -> PWL:
    """The MILP's T(b) for `curve` and a battery of `capacity_kwh`, on [lo_kwh, capacity]."""
    table = curve.table(capacity_kwh)
    lo = max(0.0, min(float(lo_kwh), capacity_kwh * (1 - 1e-9)))
    b, t = _crop(list(table.b), list(table.t), lo)
    if curve.kind != "cccv":
        return PWL(tuple(b), tuple(t), 0.0)
    bn, tn = np.asarray(b), np.asarray(t)
    keep, err = _simplify(bn, tn, tol_frac * capacity_kwh)
    return PWL(tuple(float(bn[k]) for k in keep), tuple(float(tn[k]) for k in keep), err)


def max_energy_error_kwh(curve: ChargingCurve, capacity_kwh: float, pwl: PWL, samples: int = 4001) -> float:
    """Independent check of a PWL against the exact table: max |Φ̂(t) − Φ(t)| over a time grid."""
    table = curve.table(capacity_kwh)
    ts = np.linspace(pwl.t[0], pwl.t[-1], samples)
    exact = np.interp(ts, table.t, table.b)
    approx = np.interp(ts, pwl.t, pwl.b)
    return float(np.max(np.abs(exact - approx)))
