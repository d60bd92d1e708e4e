"""Fixed-step integration (the thesis's MATLAB ode4: classical 4th-order Runge-Kutta)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def rk4_step(f: Callable[..., np.ndarray], x: np.ndarray, h: float, *args: object) -> np.ndarray:
    """One RK4 step of x_dot = f(x, *args) with step h; inputs are held constant over the step."""
    k1 = f(x, *args)
    k2 = f(x + 0.5 * h * k1, *args)
    k3 = f(x + 0.5 * h * k2, *args)
    k4 = f(x + h * k3, *args)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
