"""Periodic analyses of Eq. 18 (Appendix): harmonic balance and Floquet stability.

Each mode obeys  q'' + c q' + g(t) q = f(t)  with
    c = 2 zeta_k w_k,   g(t) = w_k^2 - Omega_x^2 - Omega_y^2   (centrifugal softening),
    f(t) = dOmega.b_k - Omega_z (Omega.a_k) + Q_k(t),
all periodic with the wingbeat T = 1/f.

Harmonic balance (Eqs. A2-A5, with the modal damping the paper's A1 leaves out): with
q = sum Q_n e^{i n w t}, f = sum F_n e^{i n w t}, g = sum G_m e^{i m w t} (only even m for
harmonic kinematics), every harmonic n in [-N, N] gives
    (-(n w)^2 + i c n w) Q_n + sum_m G_{n-m} Q_m = F_n,
a (2N+1) x (2N+1) linear system. X_n = 2 Q_n are the harmonics of docs/conventions.md.

Floquet: the monodromy matrix of the homogeneous equation over one period, from the fundamental
solution (classical RK4, vectorised over modes and parameter points). Its multipliers decide:
inside the unit circle the mode is stable; outside, either the mean stiffness is negative
(centrifugal softening beats the elastic stiffness: divergence) or it is a parametric
(Mathieu-type) resonance of the periodic stiffness, which harmonic balance cannot see.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from flapfsi.fmus.kinematics import FourierKinematics, HarmonicKinematics, air_velocity
from flapfsi.fmus.modal import ModalParameters, inertial_forces, modal_stiffness
from flapfsi.studies.model import SystemModel

STEPS_PER_PERIOD = 2000     # RK4 steps for the monodromy matrix
SAMPLES = 1024              # forcing samples per period for the Fourier coefficients
UNIT_CIRCLE_TOLERANCE = 1e-7


def _params(m: SystemModel) -> ModalParameters:
    return ModalParameters.from_wing(m.wing, f_n=m.f_n, zeta=m.zeta)


def stiffness(kin: HarmonicKinematics, p: ModalParameters, t: np.ndarray) -> np.ndarray:
    """g_k(t), Eq. 18's stiffness (fmus.modal.modal_stiffness), shape (len(t), n_modes)."""
    _, Om, _ = kin.state(t, np)
    return modal_stiffness(p, Om)


def forcing(m: SystemModel, t: np.ndarray) -> np.ndarray:
    """f_k(t) = inertial-elastic + aerodynamic modal force, shape (len(t), n_modes)."""
    p = _params(m)
    out = []
    U = m.U if m.U is not None and np.any(m.U) else None
    for ti in t:
        angles, Om, dOm = m.kinematics.state(ti)
        Q = m.aero.loads(Om, dOm, None if U is None else air_velocity(angles, U)).Q
        out.append(inertial_forces(p, Om, dOm) + Q)
    return np.array(out)


def fourier(x: np.ndarray, N: int) -> np.ndarray:
    """Complex Fourier coefficients c_n, n = -N..N, of samples over one period (columns)."""
    c = np.fft.fft(x, axis=0) / x.shape[0]
    idx = np.arange(-N, N + 1) % x.shape[0]
    return c[idx]


def harmonic_balance(G: np.ndarray, F: np.ndarray, c: float, w: float, N: int) -> np.ndarray:
    """Solve for Q_n, n = -N..N. G holds g's coefficients for m = -2N..2N, F f's for n = -N..N."""
    n = np.arange(-N, N + 1)
    A = np.zeros((2 * N + 1, 2 * N + 1), dtype=complex)
    for i, ni in enumerate(n):
        for j, mj in enumerate(n):
            A[i, j] = G[(ni - mj) + 2 * N]
        A[i, i] += -(ni * w) ** 2 + 1j * c * ni * w
    return np.linalg.solve(A, F)


def periodic_solution(m: SystemModel, N: int = 5, samples: int = SAMPLES) -> dict[int, np.ndarray]:
    """Harmonic-balance Q_n (n = -N..N) of every mode."""
    T = 1.0 / m.kinematics.f
    w = 2 * math.pi * m.kinematics.f
    t = T * np.arange(samples) / samples
    p = _params(m)
    g = stiffness(m.kinematics, p, t)
    f = forcing(m, t)
    Gall, Fall = fourier(g, 2 * N), fourier(f, N)
    return {k: harmonic_balance(Gall[:, k], Fall[:, k], p.damping[k], w, N)
            for k in range(p.n_modes)}


def harmonics_of(Qn: np.ndarray, N: int, orders=(1, 3)) -> dict:
    """docs/conventions.md harmonics X_n = 2 Q_n from the HB coefficients."""
    out = {"mean": float(Qn[N].real), "orders": {}}
    for n in orders:
        X = 2 * Qn[N + n] if n <= N else 0j
        out["orders"][str(n)] = {"magnitude": float(abs(X)), "phase": float(np.angle(X))}
    return out


# --- Floquet ------------------------------------------------------------------------------
def monodromy(g: np.ndarray, c: np.ndarray, T: float) -> np.ndarray:
    """Monodromy matrices of q'' + c q' + g(t) q = 0 for a batch of systems.

    ``g``: (n_systems, 2 M + 1) samples of g at t = j T / (2 M) (RK4 stage times), ``c``:
    (n_systems,). Returns (n_systems, 2, 2).
    """
    n_sys, n_samples = g.shape
    M = (n_samples - 1) // 2
    h = T / M
    X = np.zeros((n_sys, 2, 2))
    X[:, 0, 0] = X[:, 1, 1] = 1.0
    c = np.asarray(c, dtype=float)[:, None]

    def deriv(Y, gj):
        return np.stack([Y[:, 1, :], -gj[:, None] * Y[:, 0, :] - c * Y[:, 1, :]], axis=1)

    for j in range(M):
        g0, gm, g1 = g[:, 2 * j], g[:, 2 * j + 1], g[:, 2 * j + 2]
        k1 = deriv(X, g0)
        k2 = deriv(X + 0.5 * h * k1, gm)
        k3 = deriv(X + 0.5 * h * k2, gm)
        k4 = deriv(X + h * k3, g1)
        X = X + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


def multipliers(Mono: np.ndarray) -> np.ndarray:
    """Floquet multipliers (eigenvalues of each 2 x 2 monodromy matrix), shape (n, 2)."""
    return np.linalg.eigvals(Mono)


def verdict(mu: np.ndarray, mean_stiffness: float) -> str:
    rho = float(np.abs(mu).max())
    if rho <= 1 + UNIT_CIRCLE_TOLERANCE:
        return "stable"
    if mean_stiffness < 0:
        return "unstable: negative mean stiffness (centrifugal softening exceeds the elastic stiffness)"
    big = mu[np.argmax(np.abs(mu))]
    if abs(big.imag) < 1e-9 * abs(big):
        period = "2T (principal tongue)" if big.real < 0 else "T"
        return f"parametric resonance: the response grows with period {period}"
    return "parametric resonance: the response grows"


def stiffness_samples(kin: HarmonicKinematics, p: ModalParameters, steps: int = STEPS_PER_PERIOD) -> np.ndarray:
    T = 1.0 / kin.f
    t = T * np.arange(2 * steps + 1) / (2 * steps)
    return stiffness(kin, p, t).T                        # (n_modes, 2 steps + 1)


def floquet(m: SystemModel, steps: int = STEPS_PER_PERIOD) -> list[dict]:
    p = _params(m)
    g = stiffness_samples(m.kinematics, p, steps)
    Mono = monodromy(g, p.damping, 1.0 / m.kinematics.f)
    mu = multipliers(Mono)
    out = []
    for k in range(p.n_modes):
        mean_g = float(g[k, :-1].mean())
        out.append({"mode": k + 1, "multipliers": [[float(z.real), float(z.imag)] for z in mu[k]],
                    "spectral_radius": float(np.abs(mu[k]).max()), "mean_stiffness": mean_g,
                    "verdict": verdict(mu[k], mean_g)})
    return out


def with_parameter(m: SystemModel, name: str, value: float) -> SystemModel:
    """``kinematics.<field>``, ``structure.f_n``/``zeta`` (every mode) or ``structure.f_n[k]``."""
    role, _, par = name.partition(".")
    if role == "kinematics" and par in kinematics_parameters(m.kinematics):
        return dataclasses.replace(m, kinematics=with_kinematics_parameter(m.kinematics, par, value))
    base, _, idx = par.partition("[")
    if role == "structure" and base in ("f_n", "zeta"):
        arr = getattr(m, base).copy()
        if idx:
            arr[int(idx[:-1]) - 1] = value
        else:
            arr[:] = value
        return m.with_structure(**{base: arr})
    raise ValueError(f"{name!r}: expected kinematics.<one of {', '.join(kinematics_parameters(m.kinematics))}> "
                     f"or structure.<f_n, zeta>[k]")


def kinematics_parameters(kin) -> dict:
    """The kinematics' parameters by their FMU names (a table has only f)."""
    if isinstance(kin, FourierKinematics):
        return kin.parameters
    if isinstance(kin, HarmonicKinematics):
        return {f.name: getattr(kin, f.name) for f in dataclasses.fields(kin)}
    return {"f": kin.f}


def with_kinematics_parameter(kin, name: str, value: float):
    if isinstance(kin, HarmonicKinematics):
        return dataclasses.replace(kin, **{name: value})
    return kin.with_parameter(name, value)


def stability_map(m: SystemModel, x: tuple[str, np.ndarray], y: tuple[str, np.ndarray],
                  steps: int = 800) -> np.ndarray:
    """Spectral radius of every mode on the grid x by y: shape (len(y), len(x), n_modes)."""
    (xn, xs), (yn, ys) = x, y
    models = [with_parameter(with_parameter(m, xn, xv), yn, yv) for yv in ys for xv in xs]
    n = m.wing.n_modes
    g, c, T = [], [], []
    for mm in models:
        p = _params(mm)
        g.append(stiffness_samples(mm.kinematics, p, steps))
        c.append(p.damping)
        T.append(1.0 / mm.kinematics.f)
    g, c, T = np.concatenate(g), np.concatenate(c), np.repeat(T, n)
    # Periods differ across the grid: integrate in the normalised time s = t / T.
    # q'' + c q' + g q = 0 in s = t/T: q_ss + cT q_s + g T^2 q = 0; the multipliers are the same.
    Mono = monodromy(g * (T ** 2)[:, None], c * T, 1.0)
    rho = np.abs(multipliers(Mono)).max(axis=1)
    return rho.reshape(len(ys), len(xs), n)
