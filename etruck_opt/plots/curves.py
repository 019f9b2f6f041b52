"""Charging curves (the paper's figure 3): power into the battery over SoC, and SoC over charging
time, for a CCCV profile given by its powers or for any instance charger's `ChargingCurve`."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .axes import new_axes


def describe_curve(curve: Any) -> str:
    """'CCCV 50 kW peak, 25 kW floor, η 0.85' and the like, for titles and legends."""
    if curve.kind == "cccv":
        return f"CCCV {curve.peak_kw:g} kW peak, {curve.floor_kw:g} kW floor, η {curve.efficiency:g}"
    if curve.kind == "linear":
        return f"linear {curve.power_kw:g} kW, η {curve.efficiency:g}"
    return f"piecewise linear, {len(curve.breakpoints)} breakpoints"


def _curve(curve: Any, peak_kw: float, floor_kw: float, efficiency: float) -> Any:
    from ..charging import ChargingCurve

    return curve if curve is not None else ChargingCurve("cccv", peak_kw=peak_kw, floor_kw=floor_kw,
                                                         efficiency=efficiency)


def _linear_reference(curve: Any, linear_kw: float | None) -> float | None:
    """The constant power to compare with: `linear_kw`, else a CCCV curve's peak × efficiency."""
    if linear_kw is not None:
        return linear_kw
    return curve.peak_kw * curve.efficiency if curve.kind == "cccv" else None


def charging_curve(ax: Any = None, peak_kw: float = 50.0, floor_kw: float = 25.0, efficiency: float = 0.85,
                   linear_kw: float | None = None, curve: Any = None, capacity_kwh: float = 400.0,
                   title: str | None = None) -> Any:
    """Power delivered to the battery over SoC: `curve` (else CCCV of the given powers) and, for CCCV,
    the linear model at peak × efficiency (or `linear_kw`). Returns the Axes."""
    from ..charging import cccv_power_kw

    ax = new_axes(ax)
    curve = _curve(curve, peak_kw, floor_kw, efficiency)
    if curve.kind == "cccv":
        soc = np.linspace(0.0, 1.0, 501)
        p = np.array([cccv_power_kw(s, curve.peak_kw, curve.floor_kw) for s in soc]) * curve.efficiency
        ax.plot(100 * soc, p, lw=2, label=describe_curve(curve))
    else:  # the simulator's own table: power is the slope of energy over time on each piece
        table = curve.table(capacity_kwh)
        b, t = np.asarray(table.b), np.asarray(table.t)
        keep = np.diff(t) > 0
        p = (np.diff(b)[keep] / np.diff(t)[keep])
        soc = np.append(b[:-1][keep], b[-1]) / table.capacity
        p = np.append(p, p[-1])
        ax.step(100 * soc, p, where="post", lw=2, label=describe_curve(curve))
    lin = _linear_reference(curve, linear_kw)
    if lin is not None:
        ax.axhline(lin, ls="--", lw=2, color="C1", label=f"linear {lin:g} kW")
    top = max(float(np.max(p)), lin or 0.0)
    if curve.kind == "cccv":
        ax.axvspan(80, 100, color="0.92", zorder=0)
        ax.text(90, 0.04 * top, "taper", ha="center", fontsize=8, color="0.4")
    ax.set(xlabel="state of charge (%)", ylabel="power into the battery (kW)", xlim=(0, 100),
           ylim=(0, 1.25 * top), title=title or "Charging power over SoC")
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    return ax


def soc_over_time(ax: Any = None, capacity_kwh: float = 400.0, soc0: float = 0.05, hours: float | None = 12.0,
                  peak_kw: float = 50.0, floor_kw: float = 25.0, efficiency: float = 0.85,
                  linear_kw: float | None = None, euler: bool = True, curve: Any = None,
                  title: str | None = None) -> Any:
    """SoC over charging time from `soc0` with the simulator's exact table of `curve` (else CCCV of
    the given powers); for CCCV also the paper's Euler steps (dt = 0.01 h) and the linear model.
    `hours=None` runs until full. Returns the Axes."""
    from ..charging import cccv_euler

    ax = new_axes(ax)
    curve = _curve(curve, peak_kw, floor_kw, efficiency)
    table = curve.table(capacity_kwh)
    cap = table.capacity
    b0 = soc0 * cap
    if hours is None:
        hours = max(1e-3, 1.05 * table.time_to(b0, cap))
    t = np.linspace(0.0, hours, 241)
    ax.plot(t, 100 * np.array([table.energy_after(b0, h) for h in t]) / cap, lw=2, label=describe_curve(curve))
    if euler and curve.kind == "cccv":
        te = t[::12]
        e = [cccv_euler(b0, h, cap, curve.peak_kw, curve.floor_kw, curve.efficiency) / cap for h in te]
        ax.plot(te, 100 * np.array(e), "o", ms=3, color="C0", alpha=0.6, label="CCCV, Euler dt = 0.01 h")
    lin = _linear_reference(curve, linear_kw)
    if lin is not None:
        ax.plot(t, 100 * np.minimum(1.0, soc0 + lin * t / cap), "--", lw=2, color="C1", label=f"linear {lin:g} kW")
    ax.axhline(80, color="0.7", lw=0.8, ls=":")
    ax.set(xlabel="charging time (h)", ylabel="state of charge (%)", xlim=(0, hours), ylim=(0, 102),
           title=title or f"SoC while charging a {cap:g} kWh battery from {100 * soc0:g} %")
    ax.legend(loc="lower right", fontsize=8, frameon=False)
    return ax


def charging_figure(axes: Sequence[Any] | None = None, **kw: Any) -> Any:
    """Power over SoC and SoC over time side by side (the paper's figure 3); returns the Figure.
    Keywords go to `charging_curve` and `soc_over_time` (those each takes)."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    shared = ("peak_kw", "floor_kw", "efficiency", "linear_kw", "curve", "capacity_kwh")
    charging_curve(axes[0], **{k: kw[k] for k in shared if k in kw})
    soc_over_time(axes[1], **{k: v for k, v in kw.items() if k != "title"})
    if kw.get("title"):
        axes[0].figure.suptitle(kw["title"])
    return axes[0].figure
