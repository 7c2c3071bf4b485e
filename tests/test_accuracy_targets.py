"""Co-simulation against the monolithic solution at the default 100 steps per wingbeat, on two
independently made wings, one-way and two-way, hover and forward flight (docs/accuracy.md).

The BET hands the structure the mean of Q over each step (``aero.Q_mean``, its inputs' polynomial
at Gauss points, split where a strip's V_x changes sign); the structure reads the means back
(``Q_step_mean``). Targets: 0.5 % in magnitude and 0.01 rad in phase of every q_k at w and 3w."""
import pytest

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.accuracy import convergence_study
from tests.support import scenario_copy

WINGS = ("hawkmoth", "tapered")


def study(tmp_path, hawkmoth_fmus, name, wing, steps, **replace):
    path = scenario_copy(tmp_path, name, wing, **replace)
    rows = convergence_study(load_scenario(path, FlapFsiLibrary(hawkmoth_fmus["bet"].parent)),
                             steps=steps, input_orders=(2,))
    print(name, wing, [(r["steps_per_wingbeat"], f"{r['relative']:.3e}", r.get("observed_order")) for r in rows])
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("wing", WINGS)
def test_one_way_hover(tmp_path, hawkmoth_fmus, wing):
    """Within the targets at 100 steps (measured 1.7e-4 hawkmoth), at an observed order above 2."""
    rows = study(tmp_path, hawkmoth_fmus, "hover", wing, (25, 50, 100))
    assert rows[2]["magnitude_pct"] < 0.5 and rows[2]["phase_rad"] < 0.01
    assert rows[2]["relative"] < 1e-3
    assert all(r["observed_order"] > 2.0 for r in rows[1:])


@pytest.mark.slow
def test_two_way_hover_on_the_second_wing(tmp_path, hawkmoth_fmus):
    """Implicit two-way coupling against the monolithic two-way solution over the same 6
    wingbeats from rest (2.5e-4 measured); the hawkmoth wing's is tests/test_two_way.py (25
    wingbeats: 7.8e-4, docs/accuracy.md)."""
    rows = study(tmp_path, hawkmoth_fmus, "hover_bilateral", "tapered", (100,), **{"wingbeats = 25": "wingbeats = 6"})
    assert rows[0]["magnitude_pct"] < 0.5 and rows[0]["phase_rad"] < 0.01
    assert rows[0]["relative"] < 2e-3


@pytest.mark.slow
@pytest.mark.parametrize("wing", WINGS)
def test_forward_flight_across_the_centre_of_pressure_jump(tmp_path, hawkmoth_fmus, wing):
    """J = 0.25 with U_X > 0: the outer strips' V_x changes sign twice a wingbeat, and x_cp jumps
    from one edge to the other inside a step. Sampled Q does not converge there (1.6e-3, 3.9e-3,
    2.3e-3 at 100, 200, 400 steps, hawkmoth); step means split at the jump are above second order
    (1.9e-4, 3.3e-5, 6.6e-6; docs/accuracy.md). (The shipped forward_flight.toml, U_X < 0, keeps
    V_x > 0.)"""
    rows = study(tmp_path, hawkmoth_fmus, "forward_flight", wing, (50, 100, 200),
                 **{"U = [-1.35, 0.0, -0.5]": "U = [1.35, 0.0, 0.0]", "wingbeats = 25": "wingbeats = 6"})
    assert rows[1]["magnitude_pct"] < 0.5 and rows[1]["phase_rad"] < 0.01
    assert rows[1]["relative"] < 1e-3          # 2.1e-4 hawkmoth, 5.9e-4 tapered (its transient, 6 wingbeats)
    assert all(r["observed_order"] > 2.0 for r in rows[1:])
