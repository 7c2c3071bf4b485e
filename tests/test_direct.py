"""The direct solution of benchmarks/limit.py solves the same physics as the co-simulation: it agrees
with the monolithic reference, on two wings, in air and in vacuum."""
import pytest

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import as_complex, harmonics
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.accuracy import reference_harmonics
from flapfsi.studies.direct import solve_direct
from flapfsi.studies.reference import one_way_model
from tests.support import scenario_copy


@pytest.mark.parametrize("wing", ["hawkmoth", "tapered"])
@pytest.mark.parametrize("name", ["hover", "hover_vacuum"])
def test_the_direct_solution_is_the_monolithic_one(tmp_path, hawkmoth_fmus, name, wing):
    sc = load_scenario(scenario_copy(tmp_path, name, wing, **{"wingbeats = 25": "wingbeats = 10"}),
                       FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    sol = solve_direct(one_way_model(sc), sc.start, sc.step, sc.n_steps)
    ref = reference_harmonics(sc)
    for k in range(2):
        X = as_complex(harmonics(sol["time"], sol["q"][:, k], sc.period, (1, 3)))
        for n in (1, 3):                                   # measured <= 4e-5 (hawkmoth, 25 wingbeats)
            assert abs(X[n] - ref[k][n]) / abs(ref[k][n]) < 2e-4, (k, n)


def test_the_direct_solution_refuses_what_it_does_not_solve(tmp_path, hawkmoth_fmus):
    sc = load_scenario(scenario_copy(tmp_path, "forward_flight"), FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    with pytest.raises(ValueError, match="one-way hover"):
        solve_direct(one_way_model(sc), sc.start, sc.step, 10)
