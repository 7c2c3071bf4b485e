"""The periodic cubic spline (C2), numpy only: the FMUs need no scipy."""
from __future__ import annotations

import numpy as np


class PeriodicCubicSpline:
    """The periodic cubic spline through ``(x_i, y_i)``, ``y_0 = y_n``, period ``x_n - x_0``
    (numpy only: the FMUs do not need scipy). ``y`` may have several columns."""

    def __init__(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float).reshape(x.size, -1)
        self.x, self.y, self.period = x, y, x[-1] - x[0]
        h = np.diff(x)
        n = h.size
        # second derivatives M_i (i = 0..n-1, M_n = M_0) from the cyclic tridiagonal system
        A = np.zeros((n, n))
        rhs = np.zeros((n, y.shape[1]))
        for i in range(n):
            hp, hn = h[i - 1], h[i]
            A[i, (i - 1) % n] += hp / 6
            A[i, i] += (hp + hn) / 3
            A[i, (i + 1) % n] += hn / 6
            rhs[i] = (y[(i + 1)] - y[i]) / hn - (y[i] - y[i - 1 if i > 0 else n - 1]) / hp
        self.M = np.vstack([np.linalg.solve(A, rhs), np.zeros((1, y.shape[1]))])
        self.M[-1] = self.M[0]
        self.h = h

    def _segment(self, t):
        t = self.x[0] + np.mod(np.asarray(t, dtype=float) - self.x[0], self.period)
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.h.size - 1)
        h = self.h[i][..., None]
        a = (self.x[i + 1][..., None] - t[..., None]) / h
        return i, h, a, 1.0 - a

    def __call__(self, t):
        i, h, a, b = self._segment(t)
        return (a * self.y[i] + b * self.y[i + 1]
                + ((a ** 3 - a) * self.M[i] + (b ** 3 - b) * self.M[i + 1]) * h * h / 6.0)

    def derivatives(self, t):
        """The spline's first and second derivatives at ``t`` (exact: of the cubic pieces)."""
        i, h, a, b = self._segment(t)
        first = ((self.y[i + 1] - self.y[i]) / h
                 + ((1.0 - 3.0 * a * a) * self.M[i] + (3.0 * b * b - 1.0) * self.M[i + 1]) * h / 6.0)
        second = a * self.M[i] + b * self.M[i + 1]
        return first, second
