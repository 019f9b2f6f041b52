"""Uncertainty model: rush-hour fraction, trip noise and its clipping, keyed normals, deterministic mode."""
from __future__ import annotations

import math
import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etruck_opt.uncertainty import EnergyNoise, TravelNoise, Uncertainty, UnloadingNoise, key_normals

U = Uncertainty()


# ---------------------------------------------------------------- rush_fraction (default windows 7–9, 17–19)

@pytest.mark.parametrize("depart, duration, expected", [
    (0.0, 24.0, 4 / 24),          # a whole day holds 4 rush hours
    (7.0, 2.0, 1.0),              # exactly the morning window
    (6.0, 2.0, 0.5),              # half in
    (8.0, 10.0, 2 / 10),          # 8–9 and 17–18
    (9.0, 8.0, 0.0),              # between the windows
    (0.0, 7.0, 0.0),
    (18.5, 1.0, 0.5),             # evening window's last half hour
    (23.0, 10.0, 2 / 10),         # spans midnight: 7–9 of the next day
    (22.0, 4.0, 0.0),             # spans midnight, no rush
    (30.0, 2.0, 0.5),             # day 2, hour 6–8
    (31.0, 2.0, 1.0),             # day 2, 7–9
    (5.0, 48.0, 8 / 48),          # two full days
    (0.0, 72.0, 12 / 72),
    (16.0, 16.0, 3 / 16),         # 17–19 and next day 7–8
    (16.0, 17.0, 4 / 17),         # 17–19 and next day 7–9
    (48 + 17.5, 0.25, 1.0),       # day 3 inside the evening window
])
def test_rush_fraction_exact(depart, duration, expected):
    assert U.rush_fraction(depart, duration) == pytest.approx(expected, abs=1e-12)


def test_rush_fraction_zero_duration_is_point_membership():
    assert U.rush_fraction(8.0, 0.0) == 1.0
    assert U.rush_fraction(24 + 18.0, 0.0) == 1.0
    assert U.rush_fraction(12.0, 0.0) == 0.0


def test_rush_fraction_custom_windows():
    u = Uncertainty(travel=TravelNoise(rush_windows_h=((0.0, 12.0),)))
    assert u.rush_fraction(6.0, 12.0) == pytest.approx(0.5)
    assert u.rush_fraction(20.0, 8.0) == pytest.approx(0.5)  # 20–24 out, 0–4 in


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(depart=st.floats(0.0, 150.0), duration=st.floats(0.05, 30.0))
def test_rush_fraction_vs_fine_sampling(depart, duration):
    n = 20_000
    inside = 0
    for k in range(n):
        h = (depart + (k + 0.5) * duration / n) % 24.0
        inside += (7.0 <= h < 9.0) or (17.0 <= h < 19.0)
    assert U.rush_fraction(depart, duration) == pytest.approx(inside / n, abs=2e-4 + 1.0 / n * 4)


# ---------------------------------------------------------------- trip: formula and clipping

def test_trip_formula_off_peak():
    tau, e = 2.0, 100.0
    t, en = U.trip(tau, e, 0.0, 0.5, 0.2)
    sigma = 0.15 * tau  # no rush at 0–2 h
    assert t == pytest.approx(tau + sigma * 0.5)
    ratio = t / tau
    assert en == pytest.approx(e * (1 + 0.5 * (ratio - 1)) + 0.05 * e * 0.2)


def test_trip_formula_rush_and_sigma_cap():
    t, _ = U.trip(2.0, 100.0, 7.0, 1.0, 0.0)  # fully in rush: σ = 0.15·2·2 = 0.6
    assert t == pytest.approx(2.6)
    t, _ = U.trip(2.0, 100.0, 8.0, 1.0, 0.0)  # half in rush: σ = 0.15·2·1.5 = 0.45
    assert t == pytest.approx(2.45)
    t, _ = U.trip(20.0, 100.0, 0.0, 1.0, 0.0)  # σ = min(1, 3) = 1 h
    assert t == pytest.approx(21.0)
    t, _ = U.trip(20.0, 100.0, 0.0, -1.0, 0.0)
    assert t == pytest.approx(19.0)


@pytest.mark.parametrize("tau", [0.1, 1.0, 5.0])
def test_trip_time_clipped(tau):
    hi, _ = U.trip(tau, 50.0, 7.5, 100.0, 0.0)
    lo, _ = U.trip(tau, 50.0, 7.5, -100.0, 0.0)
    assert hi == pytest.approx(2.5 * tau) or hi == pytest.approx(tau + 1.0)  # clip or σ cap, whichever first
    assert hi <= 2.5 * tau + 1e-12
    assert lo == pytest.approx(max(0.85 * tau, tau - 1.0))
    assert lo >= 0.85 * tau - 1e-12
    small_hi, _ = U.trip(0.1, 50.0, 7.5, 100.0, 0.0)
    assert small_hi == pytest.approx(0.25)


def test_trip_energy_clipped_positive_and_negative():
    e = 100.0
    assert U.trip(1.0, e, 0.0, 0.0, 100.0)[1] == pytest.approx(1.2 * e)
    assert U.trip(1.0, e, 0.0, 0.0, -100.0)[1] == pytest.approx(0.9 * e)
    neg = -10.0  # downhill: the battery gains; bounds are [1.2 e, 0.9 e] = [-12, -9]
    assert U.trip(1.0, neg, 0.0, 0.0, 100.0)[1] == pytest.approx(-12.0)
    assert U.trip(1.0, neg, 0.0, 0.0, -100.0)[1] == pytest.approx(-9.0)
    assert U.trip(1.0, 0.0, 0.0, 3.0, 3.0)[1] == 0.0


@settings(max_examples=80, deadline=None, derandomize=True, database=None)
@given(tau=st.floats(0.01, 60.0), e=st.floats(-30.0, 1500.0), depart=st.floats(0.0, 200.0),
       z1=st.floats(-8.0, 8.0), z2=st.floats(-8.0, 8.0))
def test_trip_within_bounds(tau, e, depart, z1, z2):
    t, en = U.trip(tau, e, depart, z1, z2)
    assert 0.85 * tau - 1e-9 <= t <= 2.5 * tau + 1e-9
    assert abs(t - tau) <= 1.0 * abs(z1) + 1e-9  # σ ≤ 1 h; clipping only shrinks the deviation
    lo, hi = sorted((0.9 * e, 1.2 * e))
    assert lo - 1e-9 <= en <= hi + 1e-9


def test_trip_custom_clip_and_coupling():
    u = Uncertainty(travel=TravelNoise(clip=(1.0, 1.1)), energy=EnergyNoise(traffic_coupling=1.0, noise_cv=0.0,
                                                                            clip=(0.5, 2.0)))
    t, en = u.trip(1.0, 100.0, 0.0, 5.0, 0.0)
    assert t == pytest.approx(1.1)
    assert en == pytest.approx(110.0)  # energy follows the time ratio one-to-one
    t, _ = u.trip(1.0, 100.0, 0.0, -5.0, 0.0)
    assert t == pytest.approx(1.0)


# ---------------------------------------------------------------- keyed normals

def test_key_normals_deterministic():
    assert key_normals(1, 2, 3) == key_normals(1, 2, 3)
    assert key_normals(1, 2, 3) != key_normals(1, 2, 4)
    assert key_normals(1, 2, 3) != key_normals(3, 2, 1)
    assert key_normals(0) != key_normals(0, 0)
    z = key_normals(2**62, -1, 7)
    assert all(math.isfinite(x) for x in z)


def test_key_normals_standard_normal():
    a, b = [], []
    for k in range(20_000):
        z1, z2 = key_normals(7, k % 13, k, k // 13)
        a.append(z1)
        b.append(z2)
    for xs in (a, b):
        assert abs(statistics.fmean(xs)) < 0.04  # standard error 0.007
        assert statistics.pstdev(xs) == pytest.approx(1.0, abs=0.03)
        inside = sum(abs(x) < 1.0 for x in xs) / len(xs)
        assert inside == pytest.approx(0.6827, abs=0.015)
    corr = statistics.correlation(a, b)
    assert abs(corr) < 0.04
    # consecutive keys are not correlated either
    assert abs(statistics.correlation(a[:-1], a[1:])) < 0.04


# ---------------------------------------------------------------- unloading noise

def test_unloading_time_off_and_clipped():
    u0 = 0.2
    assert U.unloading_time(u0, 10.0, 3.0) == u0  # unloading noise off by default
    on = Uncertainty(unloading=UnloadingNoise(enabled=True))
    # 10 h is business hours: std = min(0.2 · 0.2 · 1.5, 0.25) = 0.06
    assert on.unloading_time(u0, 10.0, 1.0) == pytest.approx(0.26)
    assert on.unloading_time(u0, 20.0, 1.0) == pytest.approx(0.24)  # outside: std 0.04
    assert on.unloading_time(u0, 10.0, 10.0) == pytest.approx(1.5 * u0)
    assert on.unloading_time(u0, 10.0, -10.0) == pytest.approx(0.75 * u0)
    assert on.unloading_time(0.1, 10.0, -10.0) == pytest.approx(0.1)  # floor 0.1 h
    assert on.unloading_time(10.0, 10.0, 1.0) == pytest.approx(10.25)  # std capped at 0.25 h
    off = Uncertainty(enabled=False, unloading=UnloadingNoise(enabled=True))
    assert off.unloading_time(u0, 10.0, 5.0) == u0


# ---------------------------------------------------------------- deterministic mode in the simulator

@pytest.mark.parametrize("how", ["instance", "flag"])
def test_deterministic_mode_uses_matrix_values(how):
    from etruck_opt.policies.heuristic import FleetHeuristic
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode
    from tests.helpers import shipped, trace_trips

    inst = shipped("10T3S")
    assert inst.uncertainty.enabled
    sim = Simulator(inst.deterministic(), trace=True) if how == "instance" else Simulator(inst, trace=True,
                                                                                           deterministic=True)
    run_episode(sim, FleetHeuristic(), 3)
    tau, en = inst.network.time_h, inst.network.energy_kwh
    trips = trace_trips(sim)
    assert len(trips) >= 30
    for _, u, v, t0, t1, e0, e1 in trips:
        assert t1 - t0 == pytest.approx(tau[u, v], abs=1e-9)
        assert e1 == pytest.approx(min(400.0, e0 - en[u, v]), abs=1e-9)

    # and with noise on, at least one trip differs from the matrices
    noisy = Simulator(inst, trace=True)
    run_episode(noisy, FleetHeuristic(), 3)
    diffs = [abs((t1 - t0) - tau[u, v]) for _, u, v, t0, t1, *_ in trace_trips(noisy)]
    assert max(diffs) > 1e-3
