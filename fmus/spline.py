"""The periodic cubic spline (C2), numpy only: the FMUs need no scipy."""
from __future__ import annotations

import bisect

import numpy as np


class PeriodicCubicSpline:
    """The periodic cubic spline through ``(x_i, y_i)``, ``y_0 = y_n``, period ``x_n - x_0``
    (numpy only: the FMUs do not need scipy). ``y`` may have several columns."""

    def __init__(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float).reshape(x.size, -1)
        self.x, self.y, self.period = x, y, x[-1] - x[0]
        h = np.diff(x)
        # second derivatives M_i (i = 0..n-1, M_n = M_0) from the cyclic tridiagonal system
        # (hp/6) M_{i-1} + ((hp + hn)/3) M_i + (hn/6) M_{i+1} = slope_i - slope_{i-1}
        hp = np.roll(h, 1)
        slope = (y[1:] - y[:-1]) / h[:, None]
        rhs = slope - np.roll(slope, 1, axis=0)
        self.M = np.vstack([cyclic_tridiagonal(hp / 6, (hp + h) / 3, h / 6, rhs), np.zeros((1, y.shape[1]))])
        self.M[-1] = self.M[0]
        self.h = h
        self._lists = None            # x, y, M, h as lists, for evaluate() at one instant

    def evaluate(self, t):
        """The spline and its first and second derivatives at ``t``: ``(value, first, second)``,
        each of shape ``t.shape + (columns,)``. A scalar ``t`` takes a path of floats (a
        kinematics driver or an ODE solver asks for one instant at a time)."""
        if np.ndim(t) == 0:
            return self._at_scalar(float(t))
        return self(t), *self.derivatives(t)

    def _at_scalar(self, t: float):
        if self._lists is None:
            self._lists = (self.x.tolist(), self.y.tolist(), self.M.tolist(), self.h.tolist())
        x, y, M, hs = self._lists
        t = x[0] + (t - x[0]) % self.period
        i = min(max(bisect.bisect_right(x, t) - 1, 0), len(hs) - 1)
        h = hs[i]
        a = (x[i + 1] - t) / h
        b, c0, c1, d0, d1 = _piece_weights(a, h)
        y0, y1, M0, M1 = y[i], y[i + 1], M[i], M[i + 1]
        value = [a * p + b * q + c0 * m + c1 * n for p, q, m, n in zip(y0, y1, M0, M1)]
        first = [(q - p) / h + d0 * m + d1 * n for p, q, m, n in zip(y0, y1, M0, M1)]
        second = [a * m + b * n for m, n in zip(M0, M1)]
        return np.array(value), np.array(first), np.array(second)

    def _segment(self, t):
        t = self.x[0] + np.mod(np.asarray(t, dtype=float) - self.x[0], self.period)
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.h.size - 1)
        h = self.h[i][..., None]
        a = (self.x[i + 1][..., None] - t[..., None]) / h
        return i, h, a, _piece_weights(a, h)

    def __call__(self, t):
        i, _, a, (b, c0, c1, _, _) = self._segment(t)
        return a * self.y[i] + b * self.y[i + 1] + c0 * self.M[i] + c1 * self.M[i + 1]

    def derivatives(self, t):
        """The spline's first and second derivatives at ``t`` (exact: of the cubic pieces)."""
        i, h, a, (b, _, _, d0, d1) = self._segment(t)
        first = (self.y[i + 1] - self.y[i]) / h + d0 * self.M[i] + d1 * self.M[i + 1]
        second = a * self.M[i] + b * self.M[i + 1]
        return first, second


def _piece_weights(a, h):
    """The cubic piece over an interval of width ``h``, at ``a`` (the fraction of it still to go;
    floats or arrays alike): ``b = 1 - a``, the value's weights on the knots' second derivatives
    ``c0, c1`` (with ``a``, ``b`` on their values) and the first derivative's ``d0, d1``."""
    b = 1.0 - a
    return (b, (a * a * a - a) * h * h / 6.0, (b * b * b - b) * h * h / 6.0,
            (1.0 - 3.0 * a * a) * h / 6.0, (3.0 * b * b - 1.0) * h / 6.0)


def cyclic_tridiagonal(lower, diag, upper, rhs):
    """Solve ``lower_i u_{i-1} + diag_i u_i + upper_i u_{i+1} = rhs_i`` with indices modulo n, in
    O(n) time and memory (Sherman-Morrison on the Thomas algorithm; the spline's system is
    diagonally dominant, so no pivoting is needed). ``rhs`` is (n, columns)."""
    n = diag.size
    if n == 1:
        return rhs / (lower + diag + upper)[:, None]
    if n == 2:
        A = np.array([[diag[0], lower[0] + upper[0]], [lower[1] + upper[1], diag[1]]])
        return np.linalg.solve(A, rhs)
    gamma = -diag[0]
    b = diag.astype(float).copy()
    b[0] -= gamma
    b[-1] -= upper[-1] * lower[0] / gamma
    u = np.zeros(n)
    u[0], u[-1] = gamma, upper[-1]
    both = np.column_stack([rhs, u])
    solved = _thomas(lower, b, upper, both)
    y, z = solved[:, :-1], solved[:, -1]
    v0, vn = 1.0, lower[0] / gamma
    factor = (v0 * y[0] + vn * y[-1]) / (1.0 + v0 * z[0] + vn * z[-1])
    return y - z[:, None] * factor[None, :]


def _thomas(lower, diag, upper, rhs):
    """The tridiagonal solve (no wrap-around), one sweep forward and one back."""
    n = diag.size
    c = np.empty(n)
    d = np.empty_like(rhs, dtype=float)
    c[0] = upper[0] / diag[0]
    d[0] = rhs[0] / diag[0]
    for i in range(1, n):
        m = diag[i] - lower[i] * c[i - 1]
        c[i] = upper[i] / m
        d[i] = (rhs[i] - lower[i] * d[i - 1]) / m
    for i in range(n - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d
