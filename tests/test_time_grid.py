"""The time step is one value object (orchestrator.scenario.TimeGrid): a scenario at another step
is checked by the very rules of the scenario file's [time] table."""
import pytest

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.scenario import ScenarioError, load_scenario
from tests.support import scenario_copy


@pytest.fixture()
def load(hawkmoth_fmus, tmp_path):
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    return lambda **replace: load_scenario(scenario_copy(tmp_path, "hover", **replace), library)


def test_with_steps_is_the_grid_the_file_would_give(load):
    sc = load()
    for n in (25, 60, 400):
        assert sc.with_steps(n).time == load(**{"steps_per_wingbeat = 100": f"steps_per_wingbeat = {n}"}).time
    assert sc.with_steps(60).parameters is sc.parameters and sc.time.n_steps == 2500     # the copy's own grid


@pytest.mark.parametrize("steps, key, words", [
    (0, "[time] steps_per_wingbeat", "expected a positive value"),
    (2.5, "[time] steps_per_wingbeat", "expected an integer"),
    (10 ** 9, "[time] steps_per_wingbeat", "at most"),
    (5, "[output] orders", "alias"),                  # harmonic 3 of hover.toml needs more than 6 samples
])
def test_with_steps_refuses_what_the_file_would(load, steps, key, words):
    with pytest.raises(ScenarioError) as err:
        load().with_steps(steps)
    assert err.value.key == key and words in str(err.value)
    per = repr(steps) if not isinstance(steps, int) else str(steps)
    with pytest.raises(ScenarioError) as from_file:
        load(**{"steps_per_wingbeat = 100": f"steps_per_wingbeat = {per}"})
    assert from_file.value.key == key


def test_a_coarse_grid_warns_as_the_file_does(load):
    coarse = load().with_steps(25)                   # harmonic 3 at 8.3 samples a period
    assert coarse.warnings == load(**{"steps_per_wingbeat = 100": "steps_per_wingbeat = 25"}).warnings != []
    assert load().with_steps(25).with_steps(100).warnings == []


def test_truncated_keeps_the_step(load):
    sc = load()
    short = sc.time.truncated(100)
    assert (short.start, short.step, short.n_steps) == (sc.start, sc.step, 100)
    assert short.stop == pytest.approx(sc.start + 100 * sc.step, rel=1e-15)
    with pytest.raises(ScenarioError):
        sc.time.truncated(0)
