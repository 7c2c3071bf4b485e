"""Eq. 1 and its derivative, checked against rotation matrices differentiated numerically."""
import math

import fmpy
import numpy as np
import pytest

from flapfsi.fmus.kinematics import HarmonicKinematics


def rotation(a, b, g):
    """R = Rx(alpha) Ry(beta) Rz(gamma): roll about X, then pitch about y'', then yaw about z'."""
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    one, zero = np.ones_like(ca), np.zeros_like(ca)
    Rx = np.array([[one, zero, zero], [zero, ca, -sa], [zero, sa, ca]])
    Ry = np.array([[cb, zero, sb], [zero, one, zero], [-sb, zero, cb]])
    Rz = np.array([[cg, -sg, zero], [sg, cg, zero], [zero, zero, one]])
    return Rx @ Ry @ Rz


def omega_reference(kin: HarmonicKinematics, t: float) -> np.ndarray:
    """Body angular velocity vee(R^T dR/dt), dR/dt by the complex step (exact to round-off)."""
    w = 2 * math.pi * kin.f
    eps = 1e-30

    def angles(tc):
        return [amp * np.sin(w * tc + ph) for amp, ph in
                ((kin.alpha0, kin.phi_alpha), (kin.beta0, kin.phi_beta), (kin.gamma0, kin.phi_gamma))]

    R = rotation(*[a.real for a in angles(complex(t, 0))])
    dR = rotation(*angles(complex(t, eps))).imag / eps
    W = R.T @ dR
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def domega_reference(kin, t, h=1e-7):
    return (omega_reference(kin, t + h) - omega_reference(kin, t - h)) / (2 * h)


CASES = [HarmonicKinematics(),  # Table 3 hover
         HarmonicKinematics(f=31.0, alpha0=0.9, beta0=0.6, gamma0=0.35, phi_alpha=0.3,
                            phi_beta=2.0, phi_gamma=-1.1)]


@pytest.mark.parametrize("kin", CASES, ids=["hover", "with-yaw"])
def test_omega_and_domega_match_rotation_matrices(kin):
    for t in np.linspace(0.0, 1.0 / kin.f, 17):
        _, Omega, dOmega = kin.state(t)
        np.testing.assert_allclose(Omega, omega_reference(kin, t), rtol=0, atol=1e-9)
        scale = (2 * math.pi * kin.f) ** 2
        np.testing.assert_allclose(dOmega, domega_reference(kin, t), rtol=0, atol=1e-6 * scale)


def test_kinematics_fmu_alone_matches_reference(hawkmoth_fmus):
    kin = CASES[1]
    start = {k: getattr(kin, k) for k in ("f", "alpha0", "beta0", "gamma0", "phi_alpha",
                                          "phi_beta", "phi_gamma")}
    res = fmpy.simulate_fmu(str(hawkmoth_fmus["kinematics"]), stop_time=2 / kin.f,
                            step_size=1e-4, output_interval=1e-4, start_values=start)
    assert res["time"][-1] == pytest.approx(2 / kin.f, abs=1e-4)
    w = 2 * math.pi * kin.f
    for row in res[::37]:
        t = row["time"]
        assert row["gamma"] == pytest.approx(kin.gamma0 * math.sin(w * t + kin.phi_gamma), abs=1e-12)
        Omega = [row[f"Omega[{i}]"] for i in (1, 2, 3)]
        dOmega = [row[f"dOmega[{i}]"] for i in (1, 2, 3)]
        np.testing.assert_allclose(Omega, omega_reference(kin, t), atol=1e-9)
        np.testing.assert_allclose(dOmega, domega_reference(kin, t), atol=1e-6 * w * w)
