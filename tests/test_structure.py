"""The modal structure FMU (Eq. 18) against closed-form single-mode solutions."""
import math

import fmpy
import numpy as np
import pytest


def run(fmu, stop, h, start, inputs=None):
    res = fmpy.simulate_fmu(str(fmu), stop_time=stop, step_size=h, output_interval=h,
                            start_values=start, input=inputs)
    return res


def inertia_vectors(wing):
    """Eqs. 10-11 summed node by node, independently of fmus.wing."""
    a = np.zeros((wing.n_modes, 3))
    b = np.zeros((wing.n_modes, 3))
    for x, y, dm, phi in zip(wing.x, wing.y, wing.dm, wing.phi):
        for k in range(wing.n_modes):
            a[k] += phi[k] * dm * np.array([x, y, 0.0])
            b[k] += phi[k] * dm * np.array([-y, x, 0.0])
    return a, b


def damped_step(t, q_static, omega, zeta, k_eff, q0=0.0, dq0=0.0):
    """q'' + 2 zeta omega q' + k_eff q = k_eff q_static, from q0, dq0 (underdamped)."""
    s = zeta * omega
    wd = math.sqrt(k_eff - s * s)
    A = q0 - q_static
    B = (dq0 + s * A) / wd
    return q_static + np.exp(-s * t) * (A * np.cos(wd * t) + B * np.sin(wd * t))


def test_free_decay(hawkmoth_fmus, hawkmoth_wing):
    q0, dq0 = (1.0e-4, -2.0e-4), (0.03, 0.0)
    start = {"q0[1]": q0[0], "q0[2]": q0[1], "dq0[1]": dq0[0], "dq0[2]": dq0[1]}
    res = run(hawkmoth_fmus["structure"], 0.06, 1e-4, start)
    t = res["time"]
    for k in range(2):
        w = 2 * math.pi * hawkmoth_wing.f_n[k]
        ref = damped_step(t, 0.0, w, 0.05, w * w, q0[k], dq0[k])
        assert np.abs(res[f"q[{k + 1}]"] - ref).max() < 1e-6 * np.abs(ref).max()   # RK4 at w h = 0.05
    assert np.all(res["Q_inertial[1]"] == 0.0)


def test_constant_omega_forcing(hawkmoth_fmus, hawkmoth_wing):
    """Constant Omega: centrifugal softening and the centrifugal force -Omega_z (Omega . a_k)."""
    Omega, Q = np.array([100.0, 50.0, 80.0]), np.array([0.3, -0.2])
    start = {f"Omega[{i + 1}]": Omega[i] for i in range(3)}
    start.update({"Q[1]": Q[0], "Q[2]": Q[1], "zeta[1]": 0.02, "zeta[2]": 0.08})
    res = run(hawkmoth_fmus["structure"], 0.05, 1e-4, start)
    a, b = inertia_vectors(hawkmoth_wing)
    t = res["time"]
    for k, zeta in enumerate((0.02, 0.08)):
        w = 2 * math.pi * hawkmoth_wing.f_n[k]
        k_eff = w * w - Omega[0] ** 2 - Omega[1] ** 2
        force = -Omega[2] * (Omega @ a[k]) + Q[k]
        ref = damped_step(t, force / k_eff, w, zeta, k_eff)
        assert np.abs(res[f"q[{k + 1}]"] - ref).max() < 1e-6 * abs(force / k_eff)
        assert res[f"Q_inertial[{k + 1}]"][-1] == pytest.approx(-Omega[2] * (Omega @ a[k]), rel=1e-12)
        ddq = force - 2 * zeta * w * res[f"dq[{k + 1}]"][-1] - k_eff * res[f"q[{k + 1}]"][-1]
        assert res[f"ddq[{k + 1}]"][-1] == pytest.approx(ddq, rel=1e-9, abs=1e-9 * abs(force))


def steady_response(fmu, order, f=75.0, h=4e-4, stop=0.8):
    """Complex amplitude of q_2 at f for Q_2 = cos(2 pi f t) given to the FMU as an fmpy input."""
    t = np.arange(0, stop + h / 2, h)
    names = ["Omega[1]", "Omega[2]", "Omega[3]", "dOmega[1]", "dOmega[2]", "dOmega[3]", "Q[1]", "Q[2]"]
    signal = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in names])
    signal["time"], signal["Q[2]"] = t, np.cos(2 * math.pi * f * t)
    res = run(fmu, stop, h, {"input_order": order}, inputs=signal)
    last = res["time"] > stop - 3 / f + h / 2          # three whole periods of the forcing
    tt, q = res["time"][last], res["q[2]"][last]
    return 2 / tt.size * np.sum(q * np.exp(-2j * math.pi * f * tt))


@pytest.mark.parametrize("order, tolerance", [(0, 0.12), (1, 0.03), (2, 0.004)])
def test_harmonic_forcing_at_the_hover_step(hawkmoth_fmus, hawkmoth_wing, order, tolerance):
    """Q_2 = cos(3 w t), w = 25 Hz, at 100 steps per wingbeat, near the 75 Hz resonance: the
    steady response for held (0), linear (1) and quadratic (2) inputs within a step, with the
    FMI semantics of fmpy (inputs belong to the start of the step). Held inputs lag by h/2."""
    w2, W = 2 * math.pi * hawkmoth_wing.f_n[1], 2 * math.pi * 75.0
    exact = 1 / (w2 ** 2 - W ** 2 + 2j * 0.05 * w2 * W)
    X = steady_response(hawkmoth_fmus["structure"], order)
    error = abs(X - exact) / abs(exact)
    assert error < tolerance
    if order == 0:
        assert error > 0.5 * W * 4e-4 / 2       # the h/2 lag is really there


def test_deflection_at_the_probes_is_eq_7(fmus_for, tmp_path):
    """Issue 26: W[p] = sum_k phi_k(probe p) q_k: at a node exactly phi @ q there, between nodes
    the interpolation the wing defines (fmus.wing.WingModel.modes_at); a wing without probes
    reports the default three at 90 % of the span; the probes' names are in the model description."""
    import dataclasses

    from tests.support import plate_wing
    base = plate_wing(0.0, 0.05, [-0.003, -0.003], [0.009, 0.009],
                      [lambda x, y: y * y, lambda x, y: (x - 0.001) * y], n_span=11, n_chord=5)
    node = 17                                                     # a structural node
    between = (0.00123, 0.0317)                                   # no node there
    wing = dataclasses.replace(base, probe_x=np.array([base.x[node], between[0]]),
                               probe_y=np.array([base.y[node], between[1]]), probe_names=("node 17", "between"))
    for w, expected_names in ((wing, ["node 17", "between"]), (base, None)):
        fmu = fmus_for(w, "structure")
        md = fmpy.read_model_description(str(fmu))
        described = [v.description for v in md.modelVariables if v.name.startswith("W[")]
        names, px, py = w.probes()
        assert len(described) == len(names) and all(n in d for n, d in zip(names, described))
        if expected_names:
            assert list(names) == expected_names
        else:
            assert len(names) == 3 and np.allclose(py, 0.045) and px[0] == -0.003 and px[2] == 0.009
        res = run(fmu, 0.02, 1e-4, {"Q[1]": 3.0, "Q[2]": -1.5})
        q = np.column_stack([res["q[1]"], res["q[2]"]])
        W = np.column_stack([res[f"W[{i + 1}]"] for i in range(len(names))])
        assert np.abs(q).max() > 0
        np.testing.assert_allclose(W, q @ w.modes_at(px, py).T, rtol=1e-12, atol=1e-15)
        if expected_names:
            np.testing.assert_allclose(W[:, 0], q @ w.phi[node], rtol=1e-9, atol=1e-15)     # exact at the node


def test_rigid_wing_inertia_and_its_power(tmp_path):
    """Issue 26: I_0 of a uniform rectangular plate against its closed form (about a corner on
    the hinge line: I_xx = m b^2/3, I_yy = m a^2/3, I_xy = -m a b/4, I_zz = I_xx + I_yy), and the
    inertial power integrates to zero over a wingbeat (it is d/dt of 1/2 Omega . I_0 Omega)."""
    from flapfsi.fmus.kinematics import FourierKinematics
    from flapfsi.fmus.wing import inertial_power
    from tests.support import plate_wing
    a, b, m = 0.012, 0.05, 1e-3                                   # chord along x, span along y, mass
    wing = plate_wing(0.0, b, [0.0, 0.0], [a, a], [lambda x, y: y], n_span=61, n_chord=21)
    nx, ny = 21, 61                                               # lumped masses by the trapezoid rule
    wx, wy = np.full(nx, 1.0), np.full(ny, 1.0)
    wx[[0, -1]] = wy[[0, -1]] = 0.5
    dm = (np.outer(wy, wx) / (wx.sum() * wy.sum()) * m).ravel()
    import dataclasses
    wing = dataclasses.replace(wing, dm=dm)
    I_0 = wing.inertia_tensor
    exact = np.array([[m * b * b / 3, -m * a * b / 4, 0], [-m * a * b / 4, m * a * a / 3, 0],
                      [0, 0, m * (a * a + b * b) / 3]])
    np.testing.assert_allclose(I_0, exact, rtol=2e-3)           # the trapezoid rule's error: 1/(2 n^2) of x^2
    k = FourierKinematics({"f": 25.0, "alpha0": 1.0, "beta0": 0.7, "gamma0": 0.3, "phi_beta": 1.5,
                           "phi_gamma": 0.4, "alpha_2": 0.2, "phi_alpha_2": 0.3})
    t = np.arange(400) / 400 / 25.0
    _, Omega, dOmega = k.state(t, np)
    P = inertial_power(I_0, np.column_stack(Omega), np.column_stack(dOmega))
    assert np.abs(P).max() > 0 and abs(P.mean()) < 1e-10 * np.abs(P).max()
