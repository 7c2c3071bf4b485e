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

    relative: float = 1e-8
    absolute: float = 0.0

    def check(self, r: np.ndarray, h: np.ndarray, groups: list[slice]) -> tuple[bool, float]:
        """(converged, worst relative residual over the groups)."""
        ok, worst = True, 0.0
        for g in groups:
            rg, hg = r[g], h[g]
            nr, nh = math.sqrt(rg @ rg), math.sqrt(hg @ hg)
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
    ``x_{k+1} = H(x_k) + W c``. Without columns, constant relaxation."""

    relaxation: float = 0.5
    reuse: int = 8
    filter: float = 1e-2
    history: list = field(default_factory=list)     # [(V, W)] of previous steps, newest last

    def __post_init__(self):
        Acceleration.__init__(self, self.relaxation)

    def start_step(self, scale):
        super().start_step(scale)
        self.prev = None
        self.V, self.W = [], []

    def end_step(self):
        if self.V:
            self.history.append((np.column_stack(self.V), np.column_stack(self.W)))
        self.history = self.history[-self.reuse:] if self.reuse > 0 else []

    def next(self, x, h):
        r = h - x
        if self.prev is not None:
            r_prev, h_prev = self.prev
            self.V.insert(0, r - r_prev)
            self.W.insert(0, h - h_prev)
        self.prev = (r, h)
        if not self.V and not self.history:
            return x + self.relaxation * r
        # this step's columns (newest first), then the kept steps', newest step first
        V = np.concatenate(([np.column_stack(self.V)] if self.V else []) + [V for V, _ in reversed(self.history)],
                           axis=1) * self.scale[:, None]
        W = np.concatenate(([np.column_stack(self.W)] if self.W else []) + [W for _, W in reversed(self.history)],
                           axis=1)
        keep = self._filtered(V)
        V, W = V[:, keep], W[:, keep]
        if V.shape[1] == 0:
            return x + self.relaxation * r
        c, *_ = np.linalg.lstsq(V, -(r * self.scale), rcond=None)
        step = h + W @ c
        return step if np.all(np.isfinite(step)) else x + self.relaxation * r

    def _filtered(self, V: np.ndarray) -> list[int]:
        """QR1 filter by modified Gram-Schmidt, newest column first: a column whose part outside
        the span of the kept ones is below ``filter`` times its norm is dropped; at most as many
        columns as rows are kept."""
        R = V.copy()
        norms = np.linalg.norm(V, axis=0)
        keep = []
        for j in range(V.shape[1]):
            column = R[:, j]
            rest = math.sqrt(column @ column)          # np.linalg.norm of a vector, without its wrapper
            if norms[j] > 0 and rest >= self.filter * norms[j]:
                keep.append(j)
                if len(keep) == V.shape[0]:
                    break
                b = R[:, j] / rest
                R[:, j + 1:] -= b[:, None] * (b @ R[:, j + 1:])
        return keep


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
    relative_tolerance: float = 1e-8
    absolute_tolerance: float = 0.0
    reuse: int = 8                      # iqn-ils: steps whose columns are kept
    filter: float = 1e-2                # iqn-ils: QR filter (a typical preCICE limit)
    accelerated: list[str] | None = None   # "instance.variable"; default: every fed-back output
    on_divergence: str = "warn"         # warn | stop
    predictor: str = "quadratic"        # first iterate of a step: constant | linear | quadratic in the past steps
