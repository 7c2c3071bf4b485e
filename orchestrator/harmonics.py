"""Harmonics of a periodic signal over its last whole period (docs/conventions.md, Table 4 style).

``X_n = (2/T) * integral over the last period of x(t) exp(-i n w t) dt``, so that
``x ~ X_0/2 + sum_n |X_n| cos(n w t + angle(X_n))``. On samples spaced evenly over the period
the integral is the trapezoidal rule: for a periodic signal the same as the rectangle rule (exact
for trigonometric polynomials of order below N/2), and for one not yet periodic (a transient
still decaying) its error is O(h^2), where the rectangle rule's, O(h) times the difference of
the two ends, would make every short run look first order in the step.
"""
from __future__ import annotations

import math

import numpy as np


def last_period_window(time: np.ndarray, period: float) -> slice | None:
    """Indices of the samples of the last whole period, both ends included; None if too short."""
    n = time.size
    if n < 3 or period <= 0:
        return None
    dt = (time[-1] - time[0]) / (n - 1)
    per_period = period / dt
    k = int(round(per_period))
    if k < 2 or abs(per_period - k) > 1e-6 * per_period or k > n - 1:
        return None
    return slice(n - 1 - k, n)


def harmonics(time: np.ndarray, x: np.ndarray, period: float, orders=(1, 3)) -> dict | None:
    """``{"mean": X_0/2, "orders": {n: {"magnitude", "phase"}}}`` over the last whole period."""
    window = last_period_window(time, period)
    if window is None:
        return None
    t, v = time[window], x[window]
    weights = np.ones(t.size)
    weights[0] = weights[-1] = 0.5
    weights /= t.size - 1
    w = 2.0 * math.pi / period
    out = {"mean": float(weights @ v), "orders": {}}
    for n in orders:
        X = 2.0 * np.sum(weights * v * np.exp(-1j * n * w * t))
        out["orders"][str(n)] = {"magnitude": float(abs(X)), "phase": float(np.angle(X))}
    return out


def as_complex(h: dict) -> dict[int, complex]:
    """``{n: X_n}`` from the ``harmonics`` dict (magnitude and phase per order)."""
    return {int(n): v["magnitude"] * np.exp(1j * v["phase"]) for n, v in h["orders"].items()}
