"""Implicit coupling: convergence measures and accelerations, after preCICE.

Within a communication step, the FMUs of a feedback loop are stepped over and over from the state
saved at the start of the step. The *coupling data* ``x`` (the loop's fed-back outputs chosen for
acceleration) goes in, a sweep of the loop gives ``H(x)``, the residual is ``r = H(x) - x``, and
an acceleration picks the next ``x`` until the convergence measure is met.

Every vector here is the concatenation of *groups* (one per accelerated variable, e.g.
``structure.q``); norms and least squares are taken on values scaled per group by the size of
that group at the first sweep of the step (preCICE's value preconditioner), so that q, dq and ddq
of very different magnitude weigh alike.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ConvergenceMeasure:
    """Met when, for every group, ``|r_g| <= absolute`` or ``|r_g| <= relative * |H(x)_g|``
    (2-norms): preCICE's absolute and relative convergence measures, all groups required."""

    relative: float = 1e-6
    absolute: float = 0.0

    def check(self, r: np.ndarray, h: np.ndarray, groups: list[slice]) -> tuple[bool, float]:
        """(converged, worst relative residual over the groups)."""
        ok, worst = True, 0.0
        rs, hs = r.tolist(), h.tolist()     # a few values a group: math.hypot beats two numpy dots
        for g in groups:
            nr, nh = math.hypot(*rs[g]), math.hypot(*hs[g])
            rel = nr / nh if nh > 0 else (0.0 if nr == 0 else np.inf)
            worst = max(worst, rel)
            ok &= (nr <= self.absolute) or (rel <= self.relative)
        return ok, worst


class Acceleration:
    """x_{k+1} from x_k and H(x_k); ``start_step`` is called at every communication step."""

    def __init__(self, relaxation: float = 0.5):
        self.relaxation = relaxation
        self.scale = None

    def start_step(self, scale: np.ndarray) -> None:
        self.scale = scale

    def end_step(self) -> None:
        pass

    def next(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class ConstantRelaxation(Acceleration):
    """x_{k+1} = x_k + omega r_k."""

    def next(self, x, h):
        return x + self.relaxation * (h - x)


class Aitken(Acceleration):
    """Aitken's dynamic relaxation: omega_k = -omega_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2,
    restarting from the initial relaxation at every step. A factor that collapses to zero (the
    iterate would stand still and the next update has nothing to go on) or is not finite falls
    back to the initial relaxation."""

    def start_step(self, scale):
        super().start_step(scale)
        self.omega, self.r_prev = self.relaxation, None

    def next(self, x, h):
        r = (h - x) * self.scale
        if self.r_prev is not None:
            d = r - self.r_prev
            dd = float(d @ d)
            omega = -self.omega * float(self.r_prev @ d) / dd if dd > 0 else 0.0
            self.omega = omega if np.isfinite(omega) and abs(omega) > 1e-3 * self.relaxation else self.relaxation
        self.r_prev = r
        return x + self.omega * (h - x)


@dataclass
class IQNILS(Acceleration):
    """Interface quasi-Newton with inverse Jacobian from a least-squares model (IQN-ILS):
    columns V of residual differences and W of output differences, from this step's iterations
    and the last ``reuse`` steps; a QR1-type filter drops each column nearly in the span of the
    newer ones (``|R_ii| < filter * |V_i|``), then ``c = argmin |V c + r_k|`` and
    ``x_{k+1} = H(x_k) + W c``. Without columns, constant relaxation. The least squares comes
    out of the filter's own Gram-Schmidt: ``r_k`` rides along as one more column (never kept), so
    ``V_kept = B R`` and ``B^T r_k`` are there, and ``c = -R^-1 B^T r_k`` is a back-substitution."""

    relaxation: float = 0.5
    reuse: int = 8
    filter: float = 1e-2
    history: list = field(default_factory=list)     # [(V, W)] of previous steps, newest last

    def __post_init__(self):
        Acceleration.__init__(self, self.relaxation)

    def start_step(self, scale):
        super().start_step(scale)
        self.prev = None
        # Columns, newest first, in buffers made once a step: [free | this step's | kept steps' | r],
        # V scaled (the least squares' space), W as is; this step's V also unscaled, for history.
        old_V = [V for V, _ in reversed(self.history)]
        self._n_old = sum(V.shape[1] for V in old_V)
        self._make_buffers(scale.size, 8)
        if old_V:
            self._V[:, self._cap:-1] = np.concatenate(old_V, axis=1) * scale[:, None]
            self._W[:, self._cap:] = np.concatenate([W for _, W in reversed(self.history)], axis=1)
        self._k = 0

    def _make_buffers(self, m: int, cap: int) -> None:
        self._cap = cap
        self._V = np.empty((m, cap + self._n_old + 1))     # the last column: the scaled residual
        self._W = np.empty((m, cap + self._n_old))
        self._raw = np.empty((m, cap))

    def _add_column(self, v_raw, w) -> None:
        k, cap = self._k, self._cap
        if k == cap:                       # a long step: twice the room, the columns kept in place
            V, W, raw = self._V, self._W, self._raw
            self._make_buffers(raw.shape[0], 2 * cap)
            self._V[:, cap:-1], self._W[:, cap:], self._raw[:, cap:] = V[:, :-1], W, raw
            cap = self._cap
        pos = cap - 1 - k
        self._raw[:, pos] = v_raw
        self._V[:, pos] = v_raw * self.scale
        self._W[:, pos] = w
        self._k = k + 1

    def end_step(self):
        if self._k:
            cap = self._cap
            self.history.append((self._raw[:, cap - self._k:].copy(), self._W[:, cap - self._k:cap].copy()))
        self.history = self.history[-self.reuse:] if self.reuse > 0 else []

    def next(self, x, h):
        r = h - x
        if self.prev is not None:
            r_prev, h_prev = self.prev
            self._add_column(r - r_prev, h - h_prev)
        self.prev = (r, h)
        first = self._cap - self._k
        if first == self._W.shape[1]:          # no columns yet
            return x + self.relaxation * r
        np.multiply(r, self.scale, out=self._V[:, -1])
        keep, C = self._filtered(self._V[:, first:])
        if not keep:
            return x + self.relaxation * r
        # back-substitution R c = -B^T r, R = C[:, keep] upper triangular (k <= rows, a few)
        k = len(keep)
        R, z = C[:k, keep].tolist(), C[:k, -1].tolist()
        c = [0.0] * k
        for i in range(k - 1, -1, -1):
            row = R[i]
            c[i] = (-z[i] - sum(row[j] * c[j] for j in range(i + 1, k))) / row[i]
        step = h + self._W[:, first:][:, keep] @ np.array(c)
        return step if np.all(np.isfinite(step)) else x + self.relaxation * r

    def _filtered(self, V: np.ndarray):
        """QR1 filter, newest column first, on ``V``'s columns but the last (the residual, carried
        along): a column whose part outside the span of the kept ones is below ``filter`` times
        its norm is dropped; at most as many columns as rows are kept. Returns the kept columns
        and ``C``, row i ``b_i . V`` for the i-th orthonormal direction ``b_i``: Gram-Schmidt's
        decisions on the Gram matrix, each kept column updating the rest of every later column at
        once, so the loop runs once per kept column, not once per column."""
        m, n = V.shape[0], V.shape[1] - 1
        G = V.T @ V
        rest2 = np.diagonal(G).copy()
        f2 = self.filter * self.filter
        limit = [f2 * x if x > 0.0 else math.inf for x in rest2[:n].tolist()]     # a zero column is never kept
        C = np.empty((min(m, n), n + 1))
        keep = []
        j = 0
        left = rest2.tolist()       # the next kept column is picked in floats: a dozen columns, few numpy calls
        while len(keep) < m:
            while j < n and not (left[j] >= limit[j] and left[j] > 0.0):      # filter 0: any column not in the span
                j += 1
            if j == n:
                break
            k = len(keep)
            row = C[k]
            if k:
                np.subtract(G[j], C[:k, j] @ C[:k], out=row)
            else:
                row[:] = G[j]
            row *= 1.0 / math.sqrt(left[j])
            row[:j] = 0.0
            rest2 -= row * row
            left = rest2.tolist()
            keep.append(j)
            j += 1
        return keep, C


def make_acceleration(kind: str, relaxation: float, reuse: int, filter: float) -> Acceleration:
    if kind == "constant":
        return ConstantRelaxation(relaxation)
    if kind == "aitken":
        return Aitken(relaxation)
    return IQNILS(relaxation=relaxation, reuse=reuse, filter=filter)


@dataclass
class ImplicitSettings:
    """The ``[coupling.implicit]`` table of a scenario."""

    acceleration: str = "iqn-ils"       # constant | aitken | iqn-ils
    relaxation: float = 0.5             # constant; first iteration of aitken and iqn-ils
    max_iterations: int = 50
    relative_tolerance: float = 1e-6    # below the step's own error (docs/coupling.md)
    absolute_tolerance: float = 0.0
    reuse: int = 8                      # iqn-ils: steps whose columns are kept
    filter: float = 1e-2                # iqn-ils: QR filter (a typical preCICE limit)
    accelerated: list[str] | None = None   # "instance.variable"; default: every fed-back output
    on_divergence: str = "warn"         # warn | stop
    predictor: str = "quadratic"        # first iterate of a step: constant | linear | quadratic in the past steps
