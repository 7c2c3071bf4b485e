"""BET (Eqs. 19-26) and Eq. 16 through the BET FMU, against strips computed by hand."""
import math
import os
from pathlib import Path

import fmpy
import numpy as np
import pytest

from flapfsi.fmus.bet import AeroCoefficients, blade_elements, modal_forces, strip_loads
from flapfsi.fmus.kinematics import HarmonicKinematics
from flapfsi.fmus.wing import WingModel
from tests.support import CDMAX, RHO, hand_strip, linear_modes, logging_slave, plate_wing, second_wing


def fmu_outputs(fmu, n_modes, Omega, dOmega, **params):
    start = {f"Omega[{i + 1}]": v for i, v in enumerate(Omega)}
    start.update({f"dOmega[{i + 1}]": v for i, v in enumerate(dOmega)})
    start.update(params)
    res = fmpy.simulate_fmu(str(fmu), stop_time=1e-3, step_size=1e-3, start_values=start)
    row = res[0]
    return np.array([row[f"Q[{k + 1}]"] for k in range(n_modes)]), row["F_N"]


@pytest.fixture(scope="module")
def rect_wing():
    # 50 mm x 12 mm rectangle, pitch axis 3 mm behind the leading edge
    return plate_wing(0.0, 0.05, [-0.003, -0.003], [0.009, 0.009],
                      [lambda x, y: y, lambda x, y: x + 0.2 * y])


@pytest.fixture(scope="module")
def tapered_wing():
    # chord 16 mm at the root, 8 mm at the tip, swept leading edge
    return plate_wing(0.002, 0.052, [-0.004, 0.001], [0.012, 0.009],
                      [lambda x, y: y - 0.002, lambda x, y: x - 0.4 * y])


@pytest.mark.parametrize("Omega, dOmega", [
    ((120.0, -35.0, 80.0), (9000.0, -4000.0, 2000.0)),      # V_x > 0: flow meets the leading edge
    ((-150.0, 20.0, -60.0), (-3000.0, 5000.0, 100.0)),      # V_x < 0: flow from the trailing edge
])
def test_single_strip_by_hand(rect_wing, fmus_for, Omega, dOmega):
    phi = linear_modes(rect_wing)
    h = hand_strip(0.025, 0.05, -0.003, 0.009, Omega, dOmega)
    dF = h["dFN"] + h["dFAM"]
    Q_hand = dF * (phi[:, 0] + phi[:, 1] * h["x_cp"] + phi[:, 2] * 0.025)

    el = blade_elements(rect_wing, 1)
    loads = strip_loads(el, AeroCoefficients(), Omega, dOmega)
    for key, name in (("A", "A"), ("dL", "dL"), ("dD", "dD"), ("dFN", "dF_N"), ("dFAM", "dF_AM"),
                      ("x_cp", "x_cp")):
        assert getattr(loads, name)[0] == pytest.approx(h[key], rel=1e-12, abs=1e-15), name

    Q, F_N = fmu_outputs(fmus_for(rect_wing, "bet"), 2, Omega, dOmega, n_strips=1)
    np.testing.assert_allclose(Q, Q_hand, rtol=1e-9)
    assert F_N == pytest.approx(dF, rel=1e-12)


def test_two_strips_by_hand(tapered_wing, fmus_for):
    phi = linear_modes(tapered_wing)
    Omega, dOmega = (90.0, 40.0, -110.0), (-6000.0, 2500.0, 700.0)
    Q_hand, F_hand = np.zeros(2), 0.0
    for r in (0.002 + 0.0125, 0.002 + 0.0375):                  # strip centres, dr = 25 mm
        x_le = np.interp(r, [0.002, 0.052], [-0.004, 0.001])
        x_te = np.interp(r, [0.002, 0.052], [0.012, 0.009])
        h = hand_strip(r, 0.025, x_le, x_te, Omega, dOmega)
        dF = h["dFN"] + h["dFAM"]
        Q_hand += dF * (phi[:, 0] + phi[:, 1] * h["x_cp"] + phi[:, 2] * r)
        F_hand += dF
    Q, F_N = fmu_outputs(fmus_for(tapered_wing, "bet"), 2, Omega, dOmega, n_strips=2)
    np.testing.assert_allclose(Q, Q_hand, rtol=1e-9)
    assert F_N == pytest.approx(F_hand, rel=1e-12)


def test_vacuum_gives_zero(hawkmoth_fmus):
    kin = HarmonicKinematics()
    for t in (0.003, 0.011, 0.027):
        _, Omega, dOmega = kin.state(t)
        Q, F_N = fmu_outputs(hawkmoth_fmus["bet"], 2, Omega, dOmega, rho=0.0)
        assert F_N == 0.0 and np.all(Q == 0.0)
        Q_air, F_air = fmu_outputs(hawkmoth_fmus["bet"], 2, Omega, dOmega)
        assert abs(F_air) > 1e-4 and np.all(np.abs(Q_air) > 1e-3)   # the same instants in air do load


def test_normal_force_opposes_the_stroke(hawkmoth_fmus, hawkmoth_wing):
    """Pure roll: the air pushes the wing against its motion, F_N = -sign(Omega_x) * CDmax * sum(q)."""
    kin = HarmonicKinematics(beta0=0.0, phi_beta=0.0)
    el = blade_elements(hawkmoth_wing, 20)
    T = 1 / kin.f
    for t in (0.0, T / 2):                       # mid-downstroke and mid-upstroke: dOmega_x = 0
        _, Omega, dOmega = kin.state(t)
        assert Omega[1] == 0 and Omega[2] == 0 and abs(dOmega[0]) < 1e-6 * abs(Omega[0]) ** 2
        _, F_N = fmu_outputs(hawkmoth_fmus["bet"], 2, Omega, dOmega)
        drag = CDMAX * np.sum(0.5 * RHO * (el.r * Omega[0]) ** 2 * el.c * el.dr)
        assert F_N == pytest.approx(-math.copysign(drag, Omega[0]), rel=1e-6)
    loads = strip_loads(el, AeroCoefficients(), *kin.state(0.0)[1:])
    assert np.all(loads.dF_N < 0)                # every strip, downstroke (Omega_x > 0)


def test_bet_fmu_alone_in_simulate_fmu(hawkmoth_fmus):
    res = fmpy.simulate_fmu(str(hawkmoth_fmus["bet"]), stop_time=0.01, step_size=1e-3)
    assert res["time"][-1] == pytest.approx(0.01) and np.all(res["F_N"] == 0.0)


@pytest.mark.parametrize("V_inf", [(0.0, 0.0, 0.0), (-1.2, 0.3, 0.4)])
def test_force_moment_and_power_of_one_strip_by_hand(rect_wing, fmus_for, V_inf):
    """Issue 26: the BET FMU's F_w, M_w, P_aero from one strip by hand (f = (dF_A, 0, dF_N + dF_AM)
    at (x_cp, r, 0); P_aero = -f . (Omega x p - V_inf)); for the rigid wing P_aero is also
    -Omega . M_w + F_w . V_inf (docs/conventions.md)."""
    Omega, dOmega = (120.0, -35.0, 80.0), (9000.0, -4000.0, 2000.0)
    h = hand_strip(0.025, 0.05, -0.003, 0.009, Omega, dOmega, V_inf=V_inf)
    dF_A = h["dD"] * math.cos(h["A"]) - h["dL"] * math.sin(h["A"])
    f = np.array([dF_A, 0.0, h["dFN"] + h["dFAM"]])
    p = np.array([h["x_cp"], 0.025, 0.0])
    F_hand, M_hand = f, np.cross(p, f)
    P_hand = -f @ (np.cross(Omega, p) - np.array(V_inf))
    start = {f"{n}[{i + 1}]": v for n, vec in (("Omega", Omega), ("dOmega", dOmega), ("V_inf", V_inf))
             for i, v in enumerate(vec)}
    res = fmpy.simulate_fmu(str(fmus_for(rect_wing, "bet")), stop_time=1e-3, step_size=1e-3,
                            start_values={**start, "n_strips": 1})[0]
    F_w = np.array([res[f"F_w[{i}]"] for i in (1, 2, 3)])
    M_w = np.array([res[f"M_w[{i}]"] for i in (1, 2, 3)])
    np.testing.assert_allclose(F_w, F_hand, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(M_w, M_hand, rtol=1e-12, atol=1e-20)
    assert res["P_aero"] == pytest.approx(P_hand, rel=1e-12)
    assert res["P_aero"] == pytest.approx(-np.dot(Omega, M_w) + np.dot(F_w, V_inf), rel=1e-12)


def test_a_reset_bet_reads_its_wing_again_only_where_the_file_changed(tmp_path, hawkmoth_fmus):
    """fmi2Reset makes pythonfmu's slave anew; what the BET makes of its wing (the wing read, its
    blade elements) is kept per process while resources/wing.npz is unchanged. A reset instance
    gives the same loads bit for bit; a wing file replaced in the FMU's folder is read again."""
    fmu = hawkmoth_fmus["bet"]
    folder = fmpy.extract(str(fmu), str(tmp_path / "bet"))
    s, log, vr = logging_slave(fmu, folder)
    Omega, dOmega = (50.0, -20.0, 150.0), (3000.0, 1000.0, -2000.0)
    inputs = [vr[f"{name}[{i + 1}]"] for name in ("Omega", "dOmega") for i in range(3)]
    Q_vrs = [vr["Q[1]"], vr["Q[2]"]]

    def loads_after_reset():
        s.reset()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.setReal(inputs, [*Omega, *dOmega])
        return s.getReal(Q_vrs)

    s.setReal(inputs, [*Omega, *dOmega])
    first = s.getReal(Q_vrs)
    assert loads_after_reset() == first
    wing_file = Path(folder) / "resources" / "wing.npz"
    wing_file.write_bytes(second_wing(tmp_path).read_bytes())
    os.utime(wing_file, ns=(wing_file.stat().st_atime_ns, wing_file.stat().st_mtime_ns + 10 ** 9))
    tapered = WingModel.load(wing_file)
    elements = blade_elements(tapered, 20)
    expected, _ = modal_forces(elements, strip_loads(elements, AeroCoefficients(), Omega, dOmega))
    got = loads_after_reset()
    assert got != first and np.allclose(got, expected, rtol=1e-12, atol=0), (got, expected)
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("case", ["hover", "forward flight", "two-way"])
def test_the_fast_kernel_is_the_equations_of_fmus_bet_equations(hawkmoth_wing, tmp_path, case):
    """Issue 48: the BET's equations read apart from its kernel (fmus/bet_equations.py, strip by
    strip, as the paper writes them); the kernel (every strip at once, its constants, its matrix
    of velocities, Eqs. 19-21 and 24 as one polynomial) gives the same loads to round-off, on two
    wings, at 200 random instants away from stroke reversal."""
    from flapfsi.fmus.bet_equations import strip_loads_one_instant
    rng = np.random.default_rng(48)
    coef = AeroCoefficients(rho=1.1, CLmax=1.9, CDmax=3.2, CD0=0.1)
    for wing in (hawkmoth_wing, WingModel.load(second_wing(tmp_path))):
        el = blade_elements(wing, 12)
        for _ in range(200):
            Omega, dOmega = rng.normal(0, 30, 3), rng.normal(0, 5000, 3)
            V_inf = rng.normal(0, 3, 3) if case == "forward flight" else np.zeros(3)
            elastic = (el.elastic_motion(rng.normal(0, 3e-4, wing.n_modes), rng.normal(0, 0.05, wing.n_modes),
                                         rng.normal(0, 20, wing.n_modes)) if case == "two-way" else None)
            fast = strip_loads(el, coef, tuple(Omega), tuple(dOmega), elastic, tuple(V_inf) if case == "forward flight" else None)
            if fast.reversal.any():
                continue
            paper = strip_loads_one_instant(el.r, el.c, el.dr, el.x_le, coef, Omega, dOmega, V_inf, elastic)
            scale = {k: np.abs(paper[k]).max() for k in paper}
            for key, value in paper.items():
                np.testing.assert_allclose(getattr(fast, key), value, rtol=1e-12, atol=1e-12 * scale[key], err_msg=key)
