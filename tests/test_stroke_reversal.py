"""Stroke reversal (docs/conventions.md): a strip whose V_x is zero to round-off takes both sides
of Eq. 26, half each; a strip at rest relative to the air loads at mid-chord. So no result depends
on how a host accumulates time."""
import math
import shutil

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from flapfsi.fmus.bet import REVERSAL, AeroCoefficients, blade_elements, modal_forces, strip_loads
from tests.support import plate_wing


@pytest.fixture(scope="module")
def curved_wing():
    """Modes curved along the chord, so that the mean of phi at both sides of Eq. 26 differs from
    phi at mid-chord."""
    return plate_wing(0.0, 0.05, [-0.004, -0.004], [0.012, 0.012],
                      [lambda x, y: y * (1 + 40 * x), lambda x, y: (x - 0.002) ** 2 * 1e3 + 0.3 * y], n_chord=9)


def one_strip(wing, Omega, dOmega, V_inf=None):
    el = blade_elements(wing, 1)
    loads = strip_loads(el, AeroCoefficients(), Omega, dOmega, None, V_inf)
    return el, loads, modal_forces(el, loads)[0]


def test_a_strip_at_reversal_takes_both_sides_half_each(curved_wing):
    """V_x = r Omega_z = 0 exactly, V_z != 0: the mean of phi at x_LE + c Ahat/4 and x_TE - c Ahat/4."""
    el, loads, Q = one_strip(curved_wing, (150.0, 20.0, 0.0), (3000.0, -800.0, 0.0))
    assert loads.reversal[0] and not loads.at_rest[0]
    A_hat = min(abs(loads.A[0]), math.pi - abs(loads.A[0]))
    # the modes along the chord as the BET evaluates them (chord fractions from the leading edge)
    front, back = el.modes_at(np.array([A_hat / 4]))[0], el.modes_at(np.array([1 - A_hat / 4]))[0]
    dF = loads.dF_N[0] + loads.dF_AM[0]
    np.testing.assert_allclose(Q, dF * 0.5 * (front + back), rtol=1e-12)
    mid = el.modes_at(np.array([0.5]))[0]
    assert np.abs(dF * mid - Q).max() > 1e-3 * np.abs(Q).max()       # not the same as mid-chord
    assert loads.x_cp[0] == pytest.approx(el.x_mc[0])                 # reported at mid-chord


def test_a_strip_at_rest_loads_at_mid_chord(curved_wing):
    el, loads, Q = one_strip(curved_wing, (0.0, 0.0, 0.0), (4000.0, 1500.0, 0.0))
    assert loads.at_rest[0] and loads.dF_N[0] == 0.0 and loads.dF_AM[0] != 0.0
    np.testing.assert_allclose(Q, loads.dF_AM[0] * el.modes_at(np.array([0.5]))[0], rtol=1e-12)


def test_away_from_reversal_eq_26_decides(curved_wing):
    """V_x a million times larger than the round-off threshold: one side of Eq. 26, as before."""
    r = 0.025
    Oz = 1e3 * REVERSAL * 150.0                  # V_x = r Oz, far above 1e-9 of r |Omega|
    for sign in (1.0, -1.0):
        el, loads, Q = one_strip(curved_wing, (150.0, 0.0, sign * Oz), (0.0, 0.0, 0.0))
        assert not loads.reversal[0]
        A_hat = min(abs(loads.A[0]), math.pi - abs(loads.A[0]))
        x = el.x_le[0] + el.c[0] * A_hat / 4 if sign > 0 else el.x_te[0] - el.c[0] * A_hat / 4
        assert loads.x_cp[0] == pytest.approx(x, rel=1e-12) and el.r[0] == pytest.approx(r)


def instance(path, name):
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate()
    return s, vr


def release(s) -> None:
    s.terminate()
    s.freeInstance()
    shutil.rmtree(s.unzipDirectory, ignore_errors=True)     # fmpy.extract's folder


def host_loop(fmus, accumulate: bool, U=(0.0, 0.0, 0.0), steps=300, h=4e-4):
    """Kinematics driver -> BET -> structure (Gauss-Seidel, the BET's step mean into the structure)
    in a host that computes time as ``t += h`` or as ``t = n h``; returns ``Q``, ``Q_mean`` and
    ``q`` at every step."""
    k, kv = instance(fmus["kinematics"], "k")
    b, bv = instance(fmus["bet"], "b")
    m, mv = instance(fmus["structure"], "m")
    for s in (k, b, m):
        s.setupExperiment(startTime=0.0)
    k.setReal([kv[f"U[{i}]"] for i in (1, 2, 3)], list(U))
    b.setBoolean([bv["inputs_at_step_end"]], [True])
    m.setBoolean([mv["inputs_at_step_end"], mv["Q_step_mean"]], [True, True])
    names = [f"{x}[{i}]" for x in ("Omega", "dOmega", "V_inf") for i in (1, 2, 3)]
    kin = [kv[x] for x in names]
    motion = [mv[x] for x in names[:6]]
    for s in (k, b, m):
        s.enterInitializationMode()
    b.setReal([bv[x] for x in names], k.getReal(kin))
    m.setReal(motion + [mv["Q[1]"], mv["Q[2]"]], k.getReal(kin)[:6] + b.getReal([bv["Q_mean[1]"], bv["Q_mean[2]"]]))
    for s in (k, b, m):
        s.exitInitializationMode()
    t, out = 0.0, []
    for n in range(steps):
        k.doStep(t, h)
        t_next = t + h if accumulate else (n + 1) * h
        b.setReal([bv[x] for x in names], k.getReal(kin))
        b.doStep(t, t_next - t)
        Q = b.getReal([bv["Q[1]"], bv["Q[2]"], bv["Q_mean[1]"], bv["Q_mean[2]"]])
        m.setReal(motion + [mv["Q[1]"], mv["Q[2]"]], k.getReal(kin)[:6] + Q[2:])
        m.doStep(t, t_next - t)
        out.append(Q + m.getReal([mv["q[1]"], mv["q[2]"]]))
        t = t_next
    for s in (k, b, m):
        release(s)
    return np.array(out)


@pytest.mark.parametrize("U", [(0.0, 0.0, 0.0), (-1.35, 0.0, -0.5)], ids=["hover", "forward flight"])
def test_the_result_does_not_depend_on_how_a_host_counts_time(hawkmoth_fmus, U):
    """100 steps per wingbeat: hover's reversals fall on samples (t = odd multiples of 0.01 s),
    where t += h and t = n h differ in the last bits and V_x is about 1e-14: before the rule the
    centre of pressure jumped edge to edge there, 13 % of |Q| at single samples."""
    a = host_loop(hawkmoth_fmus, True, U)
    b = host_loop(hawkmoth_fmus, False, U)
    assert np.abs(a[:, 2:4]).max() > 0 and np.abs(a[:, 4:]).max() > 1e-6
    for cols, what in ((slice(0, 2), "Q"), (slice(2, 4), "Q_mean"), (slice(4, 6), "q")):
        x, y = a[:, cols], b[:, cols]
        assert np.abs(x - y).max() <= 1e-9 * np.abs(x).max(), what
