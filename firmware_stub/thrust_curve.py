"""PWM <-> thrust for ESC-driven thrusters (shared by simulator and controller).

The normalised demand s = (pwm - neutral) / half_range lies in [-1, 1]; inside the deadband
around neutral the thruster gives nothing. Curves:
- ``linear``: F = s * F_max (F_max forward or reverse by the sign of s);
- ``quadratic``: F = s |s| * F_max, as ArduPilot's SITL submarine (SIM_Submarine.cpp);
- ``t200``: odd polynomial F(s) = sum c_k s^(2k+1), Blue Robotics T200 fit transcribed from
  von Benzon et al. 2022 (see configs/vehicles/bluerov2_heavy.toml).
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

CURVE_KINDS = ("linear", "quadratic", "t200")


@dataclass(frozen=True)
class ThrustCurve:
    """Static thrust map of one thruster model; limits are positive magnitudes in N."""

    kind: str
    max_forward_n: float
    max_reverse_n: float
    deadband_us: float = 0.0
    pwm_neutral: float = 1500.0
    pwm_half_range: float = 400.0
    poly_coeffs: tuple[float, ...] = ()
    # Knots (thrust, pwm) of the inverse map, both sides of neutral in one increasing table.
    _inverse: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)
    # The same knots as Python floats, and each interval's slope, for `pwm_values`.
    _inverse_floats: tuple[list[float], list[float], list[float]] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "_inverse", self._inverse_knots())
        object.__setattr__(self, "_inverse_floats", self._inverse_slopes())

    def _inverse_knots(self) -> tuple[np.ndarray, np.ndarray]:
        """Tabulate `thrust` once and invert it, so `pwm` is a single interpolation.

        A fitted polynomial may bend back near full demand: each side inverts its monotone
        envelope. The reverse side (thrust < 0) comes first; between its last knot and the
        forward side's first, two knots at zero thrust hold each side's PWM at the
        deadband edge, so small forces on either side map to just outside the deadband.
        """
        pwm_grid = np.linspace(self.pwm_min, self.pwm_max, 1601)
        f_grid = self.thrust(pwm_grid)
        above = pwm_grid > self.pwm_neutral + self.deadband_us
        below = pwm_grid < self.pwm_neutral - self.deadband_us
        fwd_f, fwd_pwm = np.maximum.accumulate(f_grid[above]), pwm_grid[above]
        rev_f, rev_pwm = np.minimum.accumulate(f_grid[below][::-1])[::-1], pwm_grid[below]
        thrust_knots = np.concatenate([rev_f, [0.0, 0.0], fwd_f])
        pwm_knots = np.concatenate([rev_pwm, [rev_pwm[-1], fwd_pwm[0]], fwd_pwm])
        return thrust_knots, pwm_knots

    def _inverse_slopes(self) -> tuple[list[float], list[float], list[float]]:
        """The inverse's knots as floats and the slope of each interval between them, as
        numpy's interp works it out ((pwm[j+1] - pwm[j]) / (f[j+1] - f[j])); 0 where two
        knots share a force (no force falls between them)."""
        forces, pwms = (knots.tolist() for knots in self._inverse)
        slopes = [
            (pwm1 - pwm0) / (f1 - f0) if f1 != f0 else 0.0
            for (f0, f1), (pwm0, pwm1) in zip(pairwise(forces), pairwise(pwms), strict=True)
        ]
        return forces, pwms, slopes

    @property
    def pwm_min(self) -> float:
        return self.pwm_neutral - self.pwm_half_range

    @property
    def pwm_max(self) -> float:
        return self.pwm_neutral + self.pwm_half_range

    def _shape(self, s: np.ndarray) -> np.ndarray:
        if self.kind == "linear":
            return s
        if self.kind == "quadratic":
            return s * np.abs(s)
        powers = np.stack([s ** (2 * k + 1) for k in range(len(self.poly_coeffs))])
        return np.tensordot(np.asarray(self.poly_coeffs), powers, axes=1) / self._poly_at_one

    @property
    def _poly_at_one(self) -> float:
        return float(sum(self.poly_coeffs))

    def thrust(self, pwm: np.ndarray | float) -> np.ndarray:
        """Thrust (N) for a PWM pulse width (us); clamped to the PWM range."""
        pwm = np.clip(np.asarray(pwm, dtype=float), self.pwm_min, self.pwm_max)
        s = (pwm - self.pwm_neutral) / self.pwm_half_range
        shaped = self._shape(s)
        scale = np.where(s >= 0.0, self.max_forward_n, self.max_reverse_n)
        inside = np.abs(pwm - self.pwm_neutral) <= self.deadband_us
        return np.where(inside, 0.0, shaped * scale)

    def pwm(self, thrust_n: np.ndarray | float) -> np.ndarray:
        """PWM (us) that gives a thrust (N): the inverse of `thrust`, saturated at the limits.

        Zero thrust maps to neutral; a small non-zero thrust maps to just outside the deadband.
        """
        thrust_n = np.asarray(thrust_n, dtype=float)
        pwm = np.interp(thrust_n, *self._inverse)
        # Exactly zero (and NaN, which compares false) is neutral.
        return np.where(np.abs(thrust_n) > 0.0, pwm, self.pwm_neutral)

    def pwm_values(self, thrust_n: Iterable[float]) -> list[float]:
        """`pwm` of a few forces as Python floats, bit for bit (numpy's interp done by hand:
        the knot at or below the force, then slope * (force - knot) + its PWM).

        A few times cheaper than `pwm` for a vehicle's handful of thrusters, where numpy's
        per-call cost is all there is: the run log inverts the curve on every state it logs.
        """
        forces, pwms, slopes = self._inverse_floats
        lowest, highest, neutral = forces[0], forces[-1], float(self.pwm_neutral)
        out = []
        for f in thrust_n:
            if not (f > 0.0 or f < 0.0):  # zero and NaN: neutral
                out.append(neutral)
            elif f < lowest:
                out.append(pwms[0])
            elif f >= highest:
                out.append(pwms[-1])
            else:
                j = bisect_right(forces, f) - 1  # forces[j] <= f < forces[j + 1]
                knot = forces[j]
                out.append(pwms[j] if knot == f else slopes[j] * (f - knot) + pwms[j])
        return out
