"""The monolithic reference integrates from one branch switch of the strip loads to the next
(flapfsi.studies.monolithic.branch_switches): the switches against closed forms and dense sampling,
and the mid-chord pulse of a stroke reversal against an integration that resolves it by brute force.
Two-way, where the elastic twist decides when a strip's angle of attack crosses a kink of Eq. 26,
each strip is held on its quadrant's branch between crossings located by events: the held branch
against the plain formula, and the reference against brute force across crossings."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flapfsi.fmus import bet
from flapfsi.fmus.aero_models import BetModel
from flapfsi.fmus.bet import AeroCoefficients, blade_elements, modal_forces, strip_loads
from flapfsi.fmus.kinematics import HarmonicKinematics, TableKinematics, air_velocity
from flapfsi.fmus.modal import ModalParameters, modal_acceleration
from flapfsi.fmus.spline import PeriodicCubicSpline
from flapfsi.fmus.wing import WingModel
from flapfsi.library import DEFAULT_WING
from flapfsi.studies.monolithic import branch_switches, solve_one_way
from tests.support import second_wing

HOVER = HarmonicKinematics()            # Table 3: alpha0 60 deg, beta0 45 deg, phi_beta 90 deg, 25 Hz


@pytest.fixture(params=["hawkmoth", "tapered"])
def wing(request, tmp_path):
    return WingModel.load(DEFAULT_WING if request.param == "hawkmoth" else second_wing(tmp_path))


def side(elements, kinematics, t, U=None):
    """Each strip's piece of Eq. 26: its side (s_cp against mid-chord: -1, 0 in the reversal band,
    1) and, off the band, the sign of A, where Ahat = min(|A|, pi - |A|) has its kinks."""
    angles, Omega, dOmega = kinematics.state(t)
    V_inf = None if U is None else air_velocity(angles, U)
    loads = strip_loads(elements, AeroCoefficients(), Omega, dOmega, None, V_inf)
    s = np.sign(loads.s_cp - 0.5)
    return np.where(s == 0, 0, 3 * s + np.sign(loads.A))


def test_hover_reversals_are_bands_around_the_closed_form_instants(wing):
    """Hover (gamma = 0): Omega_z = dalpha sin(beta) touches zero at omega t = pi/2 + k pi without
    changing sign, and Omega_y = dbeta = -+beta0 omega there. V_x = r Omega_z and the speed scale
    r |Omega|, so every strip is in the reversal band while alpha0 beta0 omega^3 dt^2 <= REVERSAL
    beta0 omega: dt = sqrt(REVERSAL / alpha0) / omega (1.97e-7 s), to relative O((omega dt)^2)."""
    elements = blade_elements(wing, 20)
    omega = 2 * math.pi * HOVER.f
    half = math.sqrt(bet.REVERSAL / HOVER.alpha0) / omega
    found = branch_switches(BetModel(None, AeroCoefficients(), elements=elements), HOVER, None, 0.0, 2 / HOVER.f)
    centres = [(math.pi / 2 + k * math.pi) / omega for k in range(4)]
    expected = sorted([c - half for c in centres] + [c + half for c in centres])
    assert len(found) == 8
    assert np.abs(np.array(found) - expected).max() < 1e-6 * half
    for t in found:            # the first instant of the new branch, to the float
        assert not np.array_equal(side(elements, HOVER, t), side(elements, HOVER, math.nextafter(t, 0.0)))


def test_forward_flight_switches_are_every_change_of_side(wing):
    """J = 0.25 with U_X > 0: each strip's V_x changes sign at its own instant, and so does its V_z
    (A through 0 or pi). Every change of a strip's side or of the sign of its A on a grid 25 times
    finer than the search's has a switch between those grid points, and no switch lies where
    nothing changes."""
    elements = blade_elements(wing, 12)
    U = (1.35, 0.0, 0.0)
    t1 = 1 / HOVER.f
    found = np.array(branch_switches(BetModel(None, AeroCoefficients(), elements=elements), HOVER, U, 0.0, t1))
    grid = np.linspace(0.0, t1, 10_001)
    sides = np.array([side(elements, HOVER, t, U) for t in grid])
    changed = np.nonzero((sides[1:] != sides[:-1]).any(axis=1))[0]
    assert changed.size > 2 * elements.n_strips           # the outer strips, both ways, and their bands
    for i in changed:
        assert ((found > grid[i]) & (found <= grid[i + 1])).any(), grid[i]
    for t in found:
        assert not np.array_equal(side(elements, HOVER, t, U), side(elements, HOVER, math.nextafter(t, 0.0), U))


def test_the_forward_flight_reference_converges_across_the_kinks_of_its_angles(wing):
    """Forward flight: each strip's V_z changes sign (A through 0 or pi, a kink of Ahat) at its own
    instant, apart from V_x. Integrated across those kinks, the reference at rtol = 1e-10 was
    2.3e-9 (hawkmoth) and 2.6e-9 (tapered) of the largest |q_k| from its own solution at 1e-12
    over three wingbeats; restarted at them, as at the other switches, 4.8e-11 and 5e-10 (the
    tapered wing's error in proportion to rtol: 4.6e-11 at 1e-11)."""
    t = np.linspace(0.0, 3 / HOVER.f, 301)
    U = (-1.35, 0.0, -0.5)
    coarse, fine = (solve_one_way(wing, HOVER, AeroCoefficients(), t, U=U, rtol=rtol)["q"] for rtol in (1e-10, 1e-12))
    assert np.abs(coarse - fine).max() < 1e-9 * np.abs(fine).max()


def test_a_kinematics_tables_knots_are_switches():
    s = np.linspace(0.0, 1.0, 9)
    angles = np.column_stack([np.sin(2 * np.pi * s), 0.5 * np.cos(2 * np.pi * s), 0.0 * s])
    kinematics = TableKinematics(f=20.0, spline=PeriodicCubicSpline(s, angles))
    elements = blade_elements(WingModel.load(DEFAULT_WING), 10)
    found = branch_switches(BetModel(None, AeroCoefficients(), elements=elements), kinematics, None, 0.0, 0.1)
    knots = [k / 8 / 20.0 for k in range(1, 16)]             # two wingbeats of 8 intervals
    assert all(np.isclose(found, k, rtol=0, atol=1e-15).any() for k in knots)


def test_the_reversal_pulse_is_integrated_not_stepped_over(wing):
    """Across one reversal band (0.39 us) the reference agrees with DOP853 whose steps are limited
    to a twentieth of the band (so no stage can miss it), started from the same state; the band's
    effect is far larger than that agreement, so a reference that stepped over it would fail."""
    coef, params = AeroCoefficients(), ModalParameters.from_wing(wing)
    elements, n = blade_elements(wing, 20), params.n_modes
    omega = 2 * math.pi * HOVER.f
    centre, half = (math.pi / 2) / omega, math.sqrt(bet.REVERSAL / HOVER.alpha0) / omega
    before = solve_one_way(wing, HOVER, coef, np.array([0.0, centre - 1e-5]))
    q0, dq0 = before["q"][-1], before["dq"][-1]
    window = np.array([centre - 1e-5, centre + 1e-5])
    across = solve_one_way(wing, HOVER, coef, window, q0=q0, dq0=dq0)

    def rhs(t, x):
        _, Omega, dOmega = HOVER.state(t)
        Q, _ = modal_forces(elements, strip_loads(elements, coef, Omega, dOmega))
        return np.concatenate([x[n:], modal_acceleration(params, x[:n], x[n:], Omega, dOmega, Q)])

    x0 = np.concatenate([q0, dq0])
    brute = solve_ivp(rhs, tuple(window), x0, method="DOP853", rtol=1e-12, atol=1e-16, max_step=half / 10).y[:, -1]
    got = np.concatenate([across["q"][-1], across["dq"][-1]])
    reversal, bet.REVERSAL = bet.REVERSAL, 0.0
    try:
        no_band = solve_one_way(wing, HOVER, coef, window, q0=q0, dq0=dq0)
    finally:
        bet.REVERSAL = reversal
    without = np.concatenate([no_band["q"][-1], no_band["dq"][-1]])
    scale = np.abs(got - x0)
    assert np.all(np.abs(got - brute) <= 1e-7 * scale + 1e-15)
    assert np.abs(without - got).max() > 1e3 * np.abs(got - brute).max()



def test_a_held_quadrant_is_the_plain_centre_inside_it_and_its_line_beyond():
    """Eq. 26's Ahat = min(|A|, pi - |A|) is linear on each quadrant of A: held on its quadrant,
    the centre of pressure equals the plain one inside it and continues that line beyond either
    edge (mirrored about the edge, where the plain one turns back), across A = +-pi too."""
    A = np.linspace(-math.pi, math.pi, 4001)[:-1]
    Vx = np.where(np.abs(A) < math.pi / 2, 1.0, -1.0)
    quadrant = bet.angle_quadrant(A)
    np.testing.assert_array_equal(np.bincount(quadrant), [1000] * 4)
    np.testing.assert_allclose(bet._centre(A, Vx, quadrant)[0], bet._centre(A, Vx)[0], rtol=0, atol=1e-15)
    assert (bet.quadrant_margin(A, quadrant) >= 0).all()

    def s_front(a, k=None):
        return bet._centre(np.array([a]), np.ones(1), None if k is None else np.array([k]))[0][0]

    d = 0.1
    for k in range(4):
        lo = -math.pi + k * math.pi / 2
        for edge, outside in ((lo, lo - d), (lo + math.pi / 2, lo + math.pi / 2 + d)):
            outside = (outside + math.pi) % (2 * math.pi) - math.pi
            assert bet.quadrant_margin(np.array([outside]), np.array([k]))[0] == pytest.approx(-d, rel=1e-12)
            assert s_front(outside, k) == pytest.approx(2 * s_front(edge) - s_front(outside), rel=1e-12, abs=1e-15)
            assert s_front(outside, k) != pytest.approx(s_front(outside))


def test_the_two_way_reference_across_quadrant_edges_agrees_with_brute_force(wing):
    """Two-way hover: the elastic twist moves each strip's angle of attack across a quadrant's edge
    (Eq. 26's kink) at instants that depend on the state. The reference holds each strip on its
    quadrant and restarts at each crossing, located by an event; across a stretch of 0.2 ms where
    strips cross, it agrees with DOP853 on the plain loads whose steps are limited to 1e-7
    s (no kink inside a step goes unresolved), started from the same state."""
    coef, params = AeroCoefficients(), ModalParameters.from_wing(wing)
    elements, n = blade_elements(wing, 20), params.n_modes
    t = np.linspace(0.0, 0.4 / HOVER.f, 401)
    ref = solve_one_way(wing, HOVER, coef, t, two_way=True)

    def angles(ti, q, dq):
        _, Omega, dOmega = HOVER.state(ti)
        return strip_loads(elements, coef, Omega, dOmega, elements.elastic_motion(q, dq, np.zeros(n))).A

    quadrants = np.array([bet.angle_quadrant(angles(*v)) for v in zip(t, ref["q"], ref["dq"])])
    changes = np.nonzero((quadrants[1:] != quadrants[:-1]).any(axis=1))[0]
    first = int(changes[changes > 100][0])           # after the start from rest
    i0, i1 = first - 1, first + 4                        # 0.2 ms from just before the first crossing
    crossings = int((quadrants[i0 + 1:i1 + 1] != quadrants[i0:i1]).sum())
    assert crossings >= 2
    window = t[[i0, i1]]
    assert not branch_switches(BetModel(None, coef, elements=elements), HOVER, None, *window)      # no rigid switch in it
    x0 = np.concatenate([ref["q"][i0], ref["dq"][i0]])
    across = solve_one_way(wing, HOVER, coef, window, q0=x0[:n], dq0=x0[n:], two_way=True)

    brute = solve_ivp(two_way_rhs(elements, coef, params), tuple(window), x0, method="DOP853", rtol=1e-12,
                      atol=1e-16, max_step=1e-7).y[:, -1]
    got = np.concatenate([across["q"][-1], across["dq"][-1]])
    # measured 9e-11 (hawkmoth) and 1.6e-9 (tapered) of the change over the window; a strip held
    # on the wrong side's branch after its crossing, 1e-3 to 0.3
    assert np.all(np.abs(got - brute) <= 3e-9 * np.abs(got - x0))


def two_way_rhs(elements, coef, params):
    """Eq. 18 with the two-way BET on the plain loads, its added mass solved for (hover)."""
    n = params.n_modes

    def rhs(t, x):
        q, dq = x[:n], x[n:]
        _, Omega, dOmega = HOVER.state(t)
        loads = strip_loads(elements, coef, Omega, dOmega, elements.elastic_motion(q, dq, np.zeros(n)))
        Q0, _ = modal_forces(elements, loads)
        Ma = elements.added_mass_matrix(coef, loads)
        ddq = np.linalg.solve(np.eye(n) + Ma, modal_acceleration(params, q, dq, Omega, dOmega, Q0))
        return np.concatenate([dq, ddq])
    return rhs


def test_a_two_way_reference_from_rest_at_a_stroke_reversal(wing):
    """From rest exactly at a stroke reversal no twist moves the angles of attack off the quadrant
    edge they touch there (round-off picks their side): the reference integrates the plain loads
    across that moment instead of chattering between the quadrants, and agrees with brute force
    over the next 0.1 ms."""
    coef, params = AeroCoefficients(), ModalParameters.from_wing(wing)
    elements, n = blade_elements(wing, 20), params.n_modes
    t0 = 0.25 / HOVER.f
    window = np.array([t0, t0 + 1e-4])
    got = solve_one_way(wing, HOVER, coef, window, two_way=True)
    got = np.concatenate([got["q"][-1], got["dq"][-1]])
    brute = solve_ivp(two_way_rhs(elements, coef, params), tuple(window), np.zeros(2 * n), method="DOP853",
                      rtol=1e-12, atol=1e-20, max_step=1e-7).y[:, -1]
    assert np.all(np.abs(got) > 0)
    # measured up to 1.1e-8 of |q_2| on the tapered wing, 1.3e-17 in absolute terms (atol 1e-14 of the reference)
    assert np.all(np.abs(got - brute) <= 3e-8 * np.abs(got) + 1e-16), np.abs(got - brute) / np.abs(got)


def test_switches_bisected_at_once_are_those_of_the_loads_the_solve_evaluates(wing):
    """The brackets are halved all at once with vectorised loads, then each switch is checked with
    the loads of one instant, which the solve evaluates. Should the two ever differ by round-off
    (here: vectorised loads made to lag by 3 ulps), the switch is sought with the latter alone,
    and comes out where it does without the lag."""
    from flapfsi.studies.monolithic import _bisected, _sampled_branches, loads_at
    model = BetModel(wing, AeroCoefficients(), 12)
    U = (1.35, 0.0, 0.0)

    def rigid(t):
        return loads_at(model, HOVER, np.asarray(U), t)[3]

    def honest(ts):
        return _sampled_branches(model, HOVER, np.asarray(U), ts)

    def lagging(ts):
        for _ in range(3):
            ts = np.nextafter(ts, -np.inf)
        return honest(ts)

    ts = np.linspace(0.0, 1 / HOVER.f, 401)
    b = honest(ts)[1]
    expected, found = (set(_bisected(rigid, sampled, ts[:-1], b[:-1], ts[1:], b[1:])) for sampled in (honest, lagging))
    assert len(expected) > 2 * model.n_strips and found == expected
