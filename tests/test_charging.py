"""Charging curves: the CCCV power profile, its integration, piecewise-linear and linear curves."""
from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etruck_opt.charging import ChargingCurve, cccv_euler, cccv_power_kw

CAP = 400.0
PEAK, FLOOR, ETA = 50.0, 25.0, 0.85
CCCV = ChargingCurve("cccv", peak_kw=PEAK, floor_kw=FLOOR, efficiency=ETA)
PWL = ChargingCurve("piecewise_linear", breakpoints=((0.0, 0.0), (1.0, 50.0), (2.0, 80.0), (4.0, 100.0)))
LIN = ChargingCurve("linear", power_kw=40.0, efficiency=0.9)  # 36 kW into the battery


# ---------------------------------------------------------------- the CCCV power formula, piece by piece

@pytest.mark.parametrize("soc, expected", [
    (0.0, 0.6 * PEAK),                 # first piece: peak (0.6 + 3 SoC)
    (0.05, 0.75 * PEAK),
    (0.10, 0.9 * PEAK),                # both pieces meet at 10 %
    (0.30, (0.9 + 0.25 * 0.2) * PEAK),  # second piece: peak (0.9 + 0.25 (SoC − 0.1))
    (0.50, 1.0 * PEAK),                # meets the constant piece at 50 %
    (0.65, PEAK),
    (0.80, PEAK),
    (0.90, PEAK * (1 - 0.6 * 0.5 ** 1.5)),  # taper: p = 0.5
    (0.95, PEAK * (1 - 0.6 * 0.75 ** 1.5)),
    (1.00, FLOOR),                     # peak·0.4 = 20 kW < floor 25 kW
])
def test_cccv_power_pieces(soc, expected):
    assert cccv_power_kw(soc, PEAK, FLOOR) == pytest.approx(expected, rel=1e-12)


def test_cccv_power_floor_only_binds_when_above_taper():
    assert cccv_power_kw(1.0, PEAK, 10.0) == pytest.approx(0.4 * PEAK)
    assert cccv_power_kw(0.99, 100.0, 90.0) == pytest.approx(90.0)
    # the floor never raises the power below 80 % SoC
    assert cccv_power_kw(0.0, PEAK, 45.0) == pytest.approx(0.6 * PEAK)


def test_cccv_power_continuous_and_positive():
    socs = [k / 1000 for k in range(1001)]
    ps = [cccv_power_kw(s, PEAK, FLOOR) for s in socs]
    assert min(ps) > 0
    assert max(abs(a - b) for a, b in zip(ps, ps[1:])) < 0.3  # no jumps (slopes ≤ 225 kW per unit SoC)


# ---------------------------------------------------------------- CCCV integration vs the paper's Euler

def _pairs(n: int, seed: int) -> list[tuple[float, float]]:
    rng = random.Random(seed)
    pts = [(0.0, 5.5), (0.0, 10.0), (390.0, 1.0), (200.0, 0.3), (30.0, 12.0)]
    pts += [(rng.uniform(0, CAP), rng.uniform(0.01, 12.0)) for _ in range(n)]
    return pts


def test_cccv_matches_paper_euler_dt_001():
    # The paper integrates db/dt = η P(b / cap) with explicit Euler, dt = 0.01 h. That scheme's own
    # discretisation error reaches ~0.109 kWh (e.g. from empty for ~5.5 h, measured against
    # dt = 1e-4), so an exact integrator can differ from it by slightly more than 0.1 kWh; 0.12 kWh
    # is the tightest bound that an exact integration can meet.
    for b0, h in _pairs(60, 1):
        exact = CCCV.energy_after(b0, h, CAP)
        coarse = cccv_euler(b0, h, CAP, PEAK, FLOOR, ETA, dt_h=0.01)
        assert exact == pytest.approx(coarse, abs=0.12), (b0, h)


def test_cccv_matches_fine_euler():
    worst = 0.0
    for b0, h in _pairs(12, 2):
        exact = CCCV.energy_after(b0, h, CAP)
        fine = cccv_euler(b0, h, CAP, PEAK, FLOOR, ETA, dt_h=1e-4)
        coarse = cccv_euler(b0, h, CAP, PEAK, FLOOR, ETA, dt_h=0.01)
        assert exact == pytest.approx(fine, abs=0.01), (b0, h)
        # "accurate to the paper's dt = 0.01 h integration or better"
        assert abs(exact - fine) <= abs(coarse - fine) + 1e-3, (b0, h)
        worst = max(worst, abs(exact - fine))
    assert worst < 0.01


@pytest.mark.parametrize("cap", [100.0, 16.0, 1000.0])
def test_cccv_other_capacities(cap):
    for frac, h in [(0.0, 1.0), (0.3, 2.0), (0.85, 0.5), (0.0, 30.0)]:
        b0 = frac * cap
        exact = CCCV.energy_after(b0, h, cap)
        fine = cccv_euler(b0, h, cap, PEAK, FLOOR, ETA, dt_h=1e-4)
        assert exact == pytest.approx(fine, abs=max(0.01, 2e-5 * cap)), (cap, b0, h)


def test_cccv_low_soc_closed_form():
    # Below 10 % SoC, db/dt = η p̄ (0.6 + 3 b / cap): b(t) = cap/3 ((0.6 + 3 b0/cap) e^{3ηp̄t/cap} − 0.6)
    import math

    b0, h = 0.0, 0.5
    k = 3 * ETA * PEAK / CAP
    expected = CAP / 3 * ((0.6 + 3 * b0 / CAP) * math.exp(k * h) - 0.6)
    assert expected < 0.1 * CAP
    assert CCCV.energy_after(b0, h, CAP) == pytest.approx(expected, abs=1e-4)


def test_cccv_full_charge_time():
    full = CCCV.time_to(0.0, CAP, CAP)
    # integral of cap/(η P(s)) ds; a fine midpoint sum as reference
    n = 200_000
    ref = sum(CAP / (ETA * cccv_power_kw((k + 0.5) / n, PEAK, FLOOR)) for k in range(n)) / n
    assert full == pytest.approx(ref, abs=1e-4)
    assert CCCV.energy_after(0.0, full, CAP) == pytest.approx(CAP)
    assert CCCV.energy_after(0.0, full - 0.01, CAP) < CAP


# ---------------------------------------------------------------- shared API properties (every curve kind)

CURVES = {"cccv": (CCCV, CAP), "piecewise_linear": (PWL, 100.0), "linear": (LIN, 100.0)}


@pytest.mark.parametrize("kind", sorted(CURVES))
@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(frac=st.floats(0.0, 1.0), h=st.floats(0.0, 15.0))
def test_time_to_inverts_energy_after(kind, frac, h):
    curve, cap = CURVES[kind]
    b0 = frac * cap
    b1 = curve.energy_after(b0, h, cap)
    assert b0 - 1e-9 <= b1 <= cap + 1e-9
    if b1 < cap - 1e-6:
        # not capped: the time back is exactly h
        assert curve.time_to(b0, b1, cap) == pytest.approx(h, abs=1e-6)
    else:
        assert curve.time_to(b0, b1, cap) <= h + 1e-6


@pytest.mark.parametrize("kind", sorted(CURVES))
@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(f0=st.floats(0.0, 1.0), f1=st.floats(0.0, 1.0))
def test_energy_after_inverts_time_to(kind, f0, f1):
    curve, cap = CURVES[kind]
    b0, b1 = sorted((f0 * cap, f1 * cap))
    h = curve.time_to(b0, b1, cap)
    assert h >= 0
    assert curve.energy_after(b0, h, cap) == pytest.approx(b1, abs=1e-6)
    assert curve.time_to(b1, b0, cap) == 0.0  # going down takes no charging


@pytest.mark.parametrize("kind", sorted(CURVES))
@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(frac=st.floats(0.0, 1.0), h1=st.floats(0.0, 8.0), h2=st.floats(0.0, 8.0))
def test_monotone_and_additive(kind, frac, h1, h2):
    curve, cap = CURVES[kind]
    b0 = frac * cap
    a = curve.energy_after(b0, h1, cap)
    b = curve.energy_after(b0, h1 + h2, cap)
    assert b >= a - 1e-9  # more time, more energy
    assert curve.energy_after(b0 * 0.5, h1, cap) <= a + 1e-9  # less start, not more energy
    # charging h1 then h2 = charging h1 + h2 (the curve is time-homogeneous in "time from empty")
    assert curve.energy_after(a, h2, cap) == pytest.approx(b, abs=1e-6)


@pytest.mark.parametrize("kind", sorted(CURVES))
def test_charging_stops_at_capacity(kind):
    curve, cap = CURVES[kind]
    assert curve.energy_after(0.0, 1000.0, cap) == pytest.approx(cap)
    assert curve.energy_after(cap, 5.0, cap) == pytest.approx(cap)
    assert curve.energy_after(0.999 * cap, 100.0, cap) == pytest.approx(cap)
    assert curve.time_to(0.0, 2 * cap, cap) == pytest.approx(curve.time_to(0.0, cap, cap))
    assert curve.energy_after(0.3 * cap, 0.0, cap) == pytest.approx(0.3 * cap)


# ---------------------------------------------------------------- piecewise-linear and linear exactly

@pytest.mark.parametrize("t, level", [(0.0, 0.0), (1.0, 50.0), (2.0, 80.0), (4.0, 100.0)])
def test_piecewise_exact_at_breakpoints(t, level):
    assert PWL.energy_after(0.0, t, 100.0) == pytest.approx(level, abs=1e-12)
    assert PWL.time_to(0.0, level, 100.0) == pytest.approx(t, abs=1e-12)


def test_piecewise_linear_between_breakpoints():
    cap = 100.0
    assert PWL.energy_after(0.0, 0.5, cap) == pytest.approx(25.0)
    assert PWL.energy_after(0.0, 1.5, cap) == pytest.approx(65.0)
    assert PWL.energy_after(0.0, 3.0, cap) == pytest.approx(90.0)
    # from a non-empty level: Φ(Φ⁻¹(b0) + t)
    assert PWL.energy_after(50.0, 1.0, cap) == pytest.approx(80.0)
    assert PWL.energy_after(65.0, 0.5, cap) == pytest.approx(80.0)
    assert PWL.energy_after(25.0, 2.0, cap) == pytest.approx(85.0)  # Φ⁻¹(25)=0.5 → Φ(2.5)=85
    assert PWL.time_to(25.0, 90.0, cap) == pytest.approx(2.5)
    # exactly linear along a segment
    for k in range(11):
        t = 1.0 + k / 10
        assert PWL.energy_after(0.0, t, cap) == pytest.approx(50.0 + 30.0 * (t - 1.0), abs=1e-12)
    assert PWL.energy_after(0.0, 9.0, cap) == pytest.approx(100.0)


def test_linear_curve():
    cap = 100.0
    assert LIN.energy_after(10.0, 2.0, cap) == pytest.approx(82.0)
    assert LIN.energy_after(10.0, 3.0, cap) == pytest.approx(100.0)
    assert LIN.time_to(10.0, 82.0, cap) == pytest.approx(2.0)
    assert LIN.time_to(0.0, cap, cap) == pytest.approx(cap / 36.0)


def test_to_json_round_trip_of_curves():
    for curve, _ in CURVES.values():
        d = curve.to_json()
        assert d["type"] == curve.kind
    assert CCCV.to_json() == {"type": "cccv", "peak_kw": PEAK, "floor_kw": FLOOR, "efficiency": ETA}


# ---------------------------------------------------------------- the simulator charges with the same curve

def test_simulator_charging_follows_curve_and_stops_at_full():
    from etruck_opt.sim.engine import Simulator
    from tests.helpers import build, charger, instance_dict, truck

    d = instance_dict(chargers=[charger("n2", 1)], trucks=[truck("T0", "n2", ["n4"], initial=300.0)],
                      uncertainty={"enabled": False})
    inst = build(d)
    sim = Simulator(inst, trace=True)
    sp = sim.space
    twelve = sp.charge0 + sp.durations.index(12.0)
    assert twelve in sim.feasible
    k = sim.feasible.index(twelve)
    expected_end = CCCV.time_to(300.0, 400.0, 400.0)
    assert sim.est_energy[k] == pytest.approx(400.0)
    assert sim.est_time[k] == pytest.approx(expected_end)
    sim.step(twelve)
    charged = [r for r in sim.trace_rows if r[2] == "charged"]
    assert len(charged) == 1
    assert charged[0][0] == pytest.approx(expected_end, abs=1e-9)  # ends early, at 100 %
    assert charged[0][4] == pytest.approx(400.0)
    assert sim.charging_h[0] == pytest.approx(expected_end, abs=1e-9)

    # a 1 h charge from 100 kWh reaches exactly energy_after(100, 1)
    d = instance_dict(chargers=[charger("n2", 1)], trucks=[truck("T0", "n2", ["n4"], initial=100.0)],
                      uncertainty={"enabled": False})
    sim = Simulator(build(d), trace=True)
    sim.step(sp.charge0)
    row = [r for r in sim.trace_rows if r[2] == "charged"][0]
    assert row[0] == pytest.approx(1.0)
    assert row[4] == pytest.approx(CCCV.energy_after(100.0, 1.0, 400.0), abs=1e-9)
