"""Piecewise-linear charging curves for the MILP: few breakpoints, small energy error."""
import pytest

from etruck_opt.charging import ChargingCurve
from etruck_opt.solvers.core.pwl import curve_pwl, max_energy_error_kwh


def test_cccv_breakpoints_within_half_a_percent():
    curve = ChargingCurve("cccv", peak_kw=50.0, floor_kw=25.0, efficiency=0.85)
    pw = curve_pwl(curve, 400.0, 20.0)
    assert len(pw.b) - 1 <= 10
    err = max_energy_error_kwh(curve, 400.0, pw)
    assert err < 0.005 * 400.0
    assert err == pytest.approx(pw.error_kwh, rel=1e-3)
    lin = curve_pwl(ChargingCurve("linear", power_kw=50.0, efficiency=1.0), 100.0)
    assert lin.b == (0.0, 100.0) and lin.t == (0.0, 2.0)
