"""ThrustCurve.pwm's single-table inverse gives what inverting each side separately gives."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_stub.thrust_curve import ThrustCurve
from firmware_stub.vehicle import load_vehicle
from tests.conftest import VEHICLES

CURVES = {
    "linear": ThrustCurve("linear", max_forward_n=40.0, max_reverse_n=30.0),
    "linear_deadband": ThrustCurve(
        "linear", max_forward_n=40.0, max_reverse_n=30.0, deadband_us=10
    ),
    "quadratic": ThrustCurve("quadratic", max_forward_n=51.48, max_reverse_n=40.0, deadband_us=25),
    "quadratic_no_deadband": ThrustCurve("quadratic", max_forward_n=51.48, max_reverse_n=51.48),
    "t200": load_vehicle(VEHICLES / "bluerov2_heavy.toml").thrust_curve,
    "t200_no_deadband": ThrustCurve(
        "t200", 30.4, 30.4, poly_coeffs=(8.9, 176.0, -404.1, 389.9, -140.3)
    ),
}


def two_sided_pwm(curve: ThrustCurve, thrust_n: np.ndarray) -> np.ndarray:
    """The inverse as first written: each side's monotone envelope interpolated on its own."""
    pwm_grid = np.linspace(curve.pwm_min, curve.pwm_max, 1601)
    f_grid = curve.thrust(pwm_grid)
    above = pwm_grid > curve.pwm_neutral + curve.deadband_us
    below = pwm_grid < curve.pwm_neutral - curve.deadband_us
    fwd = np.interp(thrust_n, np.maximum.accumulate(f_grid[above]), pwm_grid[above])
    rev_f = np.minimum.accumulate(f_grid[below][::-1])[::-1]
    rev = np.interp(thrust_n, rev_f, pwm_grid[below])
    return np.where(thrust_n > 0.0, fwd, np.where(thrust_n < 0.0, rev, curve.pwm_neutral))


def _thrusts(curve: ThrustCurve) -> np.ndarray:
    """Forces over and past the curve's range, on and beside its knots, and the odd ones."""
    knots = curve.thrust(np.linspace(curve.pwm_min, curve.pwm_max, 1601))
    limit = 1.5 * max(curve.max_forward_n, curve.max_reverse_n)
    return np.concatenate(
        [
            np.linspace(-limit, limit, 20_001),
            knots,  # exactly on the table's knots, including the deadband edges
            np.nextafter(knots, np.inf),
            np.nextafter(knots, -np.inf),
            [0.0, -0.0, 1e-300, -1e-300, 1e-9, -1e-9, np.inf, -np.inf, np.nan],
        ]
    )


@pytest.mark.parametrize("name", CURVES)
def test_pwm_matches_the_two_sided_inverse(name: str) -> None:
    curve = CURVES[name]
    thrust = _thrusts(curve)
    np.testing.assert_allclose(curve.pwm(thrust), two_sided_pwm(curve, thrust), rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", [*CURVES, *sorted(path.stem for path in VEHICLES.glob("*.toml"))])
def test_pwm_values_are_pwms_bits(name: str) -> None:
    """The plain-Python inverse the log uses gives numpy's doubles bit for bit."""
    curve = CURVES.get(name) or load_vehicle(VEHICLES / f"{name}.toml").thrust_curve
    limit = 1.5 * max(curve.max_forward_n, curve.max_reverse_n)
    rng = np.random.default_rng(7)
    thrust = np.concatenate(
        [
            _thrusts(curve),
            rng.uniform(-limit, limit, 20_000),
            rng.normal(0.0, 1e-3, 2_000),
            [5e-324, -5e-324, 2.2e-308, -2.2e-308, -np.nan],
        ]
    )
    values = np.array(curve.pwm_values(thrust.tolist()))
    assert values.tobytes() == curve.pwm(thrust).tobytes()


def test_pwm_of_a_scalar_and_of_nan() -> None:
    curve = CURVES["quadratic"]
    assert curve.pwm(0.0) == curve.pwm_neutral and curve.pwm(np.nan) == curve.pwm_neutral
    assert curve.pwm(1e-6) == pytest.approx(curve.pwm_neutral + curve.deadband_us, abs=0.5)
    assert curve.pwm(-1e-6) == pytest.approx(curve.pwm_neutral - curve.deadband_us, abs=0.5)
    assert curve.pwm(1e3) == curve.pwm_max and curve.pwm(-1e3) == curve.pwm_min
