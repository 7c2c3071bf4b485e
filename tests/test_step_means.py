"""The step means of docs/coupling.md: polynomials of sampled inputs, means read back by the
structure, and the BET's mean over a step in which a strip's centre of pressure jumps."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from flapfsi.fmus.bet import AeroCoefficients, blade_elements, modal_forces, step_mean_forces, strip_loads
from flapfsi.fmus.kinematics import HarmonicKinematics, air_velocity
from flapfsi.fmus.sampled import GAUSS_FRACTIONS, CellMeans, SampleHistory, lagrange_derivative_weights
from flapfsi.fmus.wing import WingModel
from tests.support import REPO


def test_derivative_weights_differentiate_a_cubic_exactly():
    nodes, points = np.array([-2.0, -1.0, 0.0, 1.0]), np.array([0.0, 0.3, 1.0])
    f = lambda t: 2 - t + 0.5 * t ** 2 - 0.25 * t ** 3          # noqa: E731
    df = lambda t: -1 + t - 0.75 * t ** 2                       # noqa: E731
    np.testing.assert_allclose(lagrange_derivative_weights(nodes, points) @ f(nodes), df(points), rtol=1e-13)


@pytest.mark.parametrize("at_end", [True, False], ids=["gauss-seidel", "jacobi"])
def test_cell_means_give_back_a_quadratic_signal(at_end):
    """Means of Q(t) = a + b t + c t^2 over steps of 0.1: the structure's reconstruction over the
    next step is Q itself, whether it already has that step's mean (Gauss-Seidel) or not."""
    Q = lambda t: np.array([1.0 + 2.0 * t - 3.0 * t * t, -0.5 * t * t])          # noqa: E731
    mean = lambda a, b: np.array([quad(lambda s, k=k: Q(s)[k], a, b)[0] for k in range(2)]) / (b - a)  # noqa: E731
    h, cells = 0.1, CellMeans(2, 2)
    cells.start(0.0, Q(0.0))
    for n in range(1, 6):
        cells.add(n * h, mean((n - 1) * h, n * h))
    t = 5 * h - (h if at_end else 0.0)            # the step [t, t + h]; its mean is known iff at_end
    fractions = np.linspace(0.0, 1.0, 7)
    np.testing.assert_allclose(cells.at(t, h, fractions), np.array([Q(t + h * f) for f in fractions]), atol=1e-12)


def test_a_sample_history_repeats_a_sample_at_the_same_time():
    hist = SampleHistory(2, 1)
    for t, v in ((0.0, 1.0), (0.1, 2.0), (0.1, 3.0), (0.2, 4.0), (0.3, 5.0)):
        hist.add(t, [v])
    assert hist.times == [0.1, 0.2, 0.3] and hist.rows[:, 0].tolist() == [3.0, 4.0, 5.0]


def test_the_bet_step_mean_across_a_centre_of_pressure_jump():
    """Forward flight at J = 0.25 (U_X > 0): in the step chosen, outer strips' V_x changes sign. The BET's
    mean over the step (exact inputs here) against adaptive quadrature split at each strip's root;
    the same two Gauss points without the split are far off."""
    wing = WingModel.load(REPO / "scenarios" / "wings" / "hawkmoth.npz")
    el, coef, kin, U = blade_elements(wing, 20), AeroCoefficients(), HarmonicKinematics(), np.array([1.35, 0.0, 0.0])

    def inputs_at(t):
        angles, Omega, dOmega = kin.state(t)
        return np.concatenate([Omega, dOmega, air_velocity(angles, U)])

    def Vx(t):
        u = inputs_at(t)
        return el.r * u[2] + u[6]

    h = 4e-4
    starts = np.arange(0.0, 0.04, h)
    t0 = next(t for t in starts if np.any(np.sign(Vx(t)) != np.sign(Vx(t + h))))
    crossing = np.sign(Vx(t0)) != np.sign(Vx(t0 + h))
    assert 0 < crossing.sum() < el.n_strips
    exact = lambda f: np.array([inputs_at(t0 + h * x) for x in np.ravel(f)])   # noqa: E731
    Q_mean, F_mean = step_mean_forces(el, coef, exact)

    def strip_Q(t, i, k):
        u = inputs_at(t)
        loads = strip_loads(el, coef, u[0:3], u[3:6], None, u[6:9])
        return (loads.dF_N + loads.dF_AM)[i] * el.load_shapes(loads)[i, k]

    roots = {}
    for i in np.flatnonzero(crossing):
        roots[i] = brentq(lambda t, i=i: Vx(t)[i], t0, t0 + h, xtol=1e-16)
    ref = np.array([sum(quad(strip_Q, t0, t0 + h, args=(i, k), points=[roots[i]] if i in roots else None,
                             epsabs=0, epsrel=1e-11)[0] for i in range(el.n_strips)) / h for k in range(2)])
    np.testing.assert_allclose(Q_mean, ref, rtol=3e-6)            # Gauss on each side: O(h^4)
    plain = sum(0.5 * modal_forces(el, strip_loads(el, coef, u[0:3], u[3:6], None, u[6:9]))[0]
                for u in (inputs_at(t0 + h * g) for g in GAUSS_FRACTIONS))
    assert np.abs(plain - ref).max() > 100 * np.abs(Q_mean - ref).max()   # 3.8e-3 against 1.6e-6
    assert math.isfinite(F_mean)


@pytest.mark.parametrize("now", [0.0, 1.0])
@pytest.mark.parametrize("J, two_way", [(0.0, False), (0.25, False), (0.25, True)],
                         ids=["hover", "forward-split", "forward-two-way"])
def test_the_step_means_latest_instant_is_strip_loads_at_that_instant(now, J, two_way):
    """The BET FMU's F_w, M_w, P_aero come from the step mean's own evaluation at ``now``: every
    strip quantity equals strip_loads of the inputs at that instant (hover; forward flight in a
    step where outer strips' V_x changes sign; two-way with elastic motion)."""
    wing = WingModel.load(REPO / "scenarios" / "wings" / "hawkmoth.npz")
    el, coef, kin = blade_elements(wing, 20), AeroCoefficients(), HarmonicKinematics()
    U = np.array([5.4 * J, 0.0, 0.0])
    qs = [np.array([1e-4, -2e-5]), np.array([0.3, 0.1]), np.array([400.0, -90.0])]

    def inputs_at(t):
        angles, Omega, dOmega = kin.state(t)
        elastic = [v * math.cos(700.0 * t) for v in qs] if two_way else []
        return np.concatenate([Omega, dOmega, air_velocity(angles, U), *elastic])

    h = 4e-4
    t0 = next(t for t in np.arange(0.0, 0.04, h)
              if J == 0.0 or np.any(np.sign(el.r * inputs_at(t)[2] + inputs_at(t)[6])
                                    != np.sign(el.r * inputs_at(t + h)[2] + inputs_at(t + h)[6])))
    exact = lambda f: np.array([inputs_at(t0 + h * x) for x in np.ravel(f)])   # noqa: E731
    *_, Q, F_N, loads_now = step_mean_forces(el, coef, exact, two_way, now=now, instant=True)
    u = inputs_at(t0 + h * now)
    elastic = el.elastic_motion(*(u[9 + 2 * i:11 + 2 * i] for i in range(3))) if two_way else None
    ref = strip_loads(el, coef, u[0:3], u[3:6], elastic, u[6:9])
    got = loads_now()
    for name in ("A", "V2", "dL", "dD", "dF_N", "dF_A", "dF_AM", "s_cp", "x_cp", "s_front"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-12, atol=1e-15, err_msg=name)
    np.testing.assert_array_equal(got.reversal, ref.reversal)
    Q_ref, F_ref = modal_forces(el, ref)
    np.testing.assert_allclose(Q, Q_ref, rtol=1e-12)
    assert F_N == pytest.approx(F_ref, rel=1e-12)
