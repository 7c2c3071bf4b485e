"""Signals known only at communication points, as polynomials in time.

FMI 2 hands an FMU its inputs once per communication step. ``SampleHistory`` keeps the last few
samples and gives their Lagrange polynomial anywhere in a step: the structure integrates Eq. 18
against it, and an aerodynamic FMU averages its load over the step with it (fmus.bet
``step_mean_forces``).

A load that is the mean over each step (a cell average) is read back by ``CellMeans``: the
polynomial through the running integral of the means at the step ends, differentiated. Its mean
over every step is the given mean exactly, so a jump of the load inside a step (the centre of
pressure moving from one edge to the other) costs only the first moment of the jump, O(h^2),
where a sample taken on either side of it costs O(h).
"""
from __future__ import annotations

import math

import numpy as np

# Two-point Gauss-Legendre on [0, 1]: exact for cubics, and its points never fall on a step end.
GAUSS_FRACTIONS = np.array([0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0])
GAUSS_WEIGHTS = np.array([0.5, 0.5])
SAME_TIME = 1e-12       # relative: a sample at the time of the last one replaces it


def lagrange_weights(nodes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``W[i, j]`` = j-th Lagrange basis polynomial on ``nodes`` evaluated at ``points[i]``."""
    W = np.ones((points.size, nodes.size))
    for j, tj in enumerate(nodes):
        for m, tm in enumerate(nodes):
            if m != j:
                W[:, j] *= (points - tm) / (tj - tm)
    return W


def lagrange_derivative_weights(nodes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``D[i, j]`` = derivative of the j-th Lagrange basis polynomial on ``nodes`` at ``points[i]``."""
    D = np.zeros((points.size, nodes.size))
    for j, tj in enumerate(nodes):
        others = [tm for m, tm in enumerate(nodes) if m != j]
        scale = np.prod([tj - tm for tm in others])
        for skip in range(len(others)):
            term = np.ones(points.size)
            for m, tm in enumerate(others):
                if m != skip:
                    term *= points - tm
            D[:, j] += term
        D[:, j] /= scale
    return D


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= SAME_TIME * max(1.0, abs(b))


def _cached_weights(last: dict, times, t: float, h: float, fractions: np.ndarray, make) -> np.ndarray:
    """``make(nodes, fractions)`` for the sample ``times`` in units of ``h`` from ``t``, kept in
    ``last`` (the owner's: a history's).

    Equal steps give the same weights every step. They are computed from the rounded key itself,
    so they never depend on which step (or which object: an FMU state restored into a new one)
    first computed them: a restored FMU state continues bit for bit. ``last`` holds, per set of
    fractions, the key last used with it, tried first without rounding, and under ``None`` the
    weights by rounded key."""
    offsets = [(s - t) / h for s in times]
    fkey = fractions.tobytes()
    hit = last.get(fkey)
    if hit is not None:
        key, W = hit
        if len(key) == len(offsets):
            for a, b in zip(offsets, key):
                if abs(a - b) > _ROUNDING:
                    break
            else:
                return W
    key = tuple(round(x, 9) for x in offsets)
    by_key = last.setdefault(None, {})
    W = by_key.get((key, fkey))
    if W is None:
        W = make(np.array(key), fractions)
        if fractions.size <= 32 and len(by_key) < 64:     # not a step's per-strip instants
            by_key[(key, fkey)] = W
    if hit is not None or len(last) < 17:
        last[fkey] = (key, W)
    return W


_ROUNDING = 4e-10       # within this of a 9-decimal key, an offset rounds to it


class SampleHistory:
    """The last ``order + 1`` samples ``(t, row)`` of a vector signal and their polynomial."""

    def __init__(self, order: int, width: int):
        self.order = int(order)
        self.times: list[float] = []
        self.rows = np.zeros((0, int(width)))
        self._weights: dict = {}

    def clear(self) -> None:
        self.times = []
        self.rows = np.zeros((0, self.rows.shape[1]))

    def add(self, t: float, row) -> None:
        """Append a sample; one at the time of the last replaces it (a step redone, or the
        initial value given again)."""
        row = np.asarray(row, dtype=float)
        times = self.times
        if times and _same(times[-1], t):
            self.rows[-1] = row
            return
        if len(times) == self.order + 1:
            del times[0]
            self.rows[:-1] = self.rows[1:]
            self.rows[-1] = row
        else:
            self.rows = np.vstack([self.rows, row[None, :]])
        times.append(float(t))

    def weights(self, t: float, h: float, fractions: np.ndarray) -> np.ndarray:
        """Lagrange weights of the samples at ``t + h*fractions``, shape (len, samples)."""
        return _cached_weights(self._weights, self.times, t, h, fractions, lagrange_weights)

    def at(self, t: float, h: float, fractions: np.ndarray) -> np.ndarray:
        """The polynomial through the samples at ``t + h*fractions``, shape (len, width)."""
        return self.weights(t, h, fractions) @ self.rows


class CellMeans:
    """A signal given as its means over consecutive steps ("cells"), each tagged with the time
    its step ends; read back as the derivative of the polynomial through its running integral.

    ``order`` is the degree of the reconstructed signal (0: the means held; 2: quadratic, as the
    structure's point inputs). The first sample, before any step, is a point value: it is held
    until the first mean arrives.
    """

    def __init__(self, order: int, width: int):
        self.order = int(order)
        self.ends: list[float] = []              # step ends; ends[0] starts the first cell kept
        self.means = np.zeros((0, int(width)))   # means[j]: over [ends[j], ends[j + 1]]
        self.start_value = np.zeros(int(width))
        self._weights: dict = {}

    def start(self, t0: float, value) -> None:
        self.ends = [float(t0)]
        self.means = np.zeros((0, self.means.shape[1]))
        self.start_value = np.array(value, dtype=float)

    def add(self, t_end: float, mean) -> None:
        """The mean over the step from the last end to ``t_end`` (the same ``t_end`` again
        replaces it; at the start time it replaces the start value)."""
        mean = np.asarray(mean, dtype=float)
        if _same(self.ends[-1], t_end):
            if self.means.shape[0]:
                self.means[-1] = mean
            else:
                self.start_value = mean.copy()
            return
        if self.means.shape[0] == self.order + 1:
            del self.ends[0]
            self.means[:-1] = self.means[1:]
            self.means[-1] = mean
        else:
            self.means = np.vstack([self.means, mean[None, :]])
        self.ends.append(float(t_end))

    def at(self, t: float, h: float, fractions: np.ndarray) -> np.ndarray:
        """The signal at ``t + h*fractions``, shape (len, width)."""
        if not self.means.shape[0]:
            return np.repeat(self.start_value[None, :], fractions.size, axis=0)
        return _cached_weights(self._weights, self.ends, t, h, fractions, _derivative_of_integral) @ self.means

    def get_state(self) -> dict:
        return {"ends": np.array(self.ends), "means": self.means.copy(), "start_value": self.start_value.copy()}

    def set_state(self, state: dict) -> None:
        self.ends = [float(x) for x in state["ends"]]
        self.means = np.array(state["means"], dtype=float)
        self.start_value = np.array(state["start_value"], dtype=float)


def _derivative_of_integral(nodes: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """``M`` with signal ``= M @ means``: the running integral at the ends, in units of h, is
    ``L @ means`` (its constant does not matter to the derivative), and the signal is ``D @ L``."""
    widths = np.diff(nodes)
    L = np.tril(np.broadcast_to(widths, (nodes.size, widths.size)), -1)
    return lagrange_derivative_weights(nodes, fractions) @ L
