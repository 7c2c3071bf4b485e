"""steps_per_wingbeat = "auto": the master refines the step until the estimated error of the
harmonics asked for is below the tolerance, and the result meets it against the monolithic solution."""
import json

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import as_complex
from flapfsi.orchestrator.recorder import read_results
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.accuracy import reference_harmonics
from tests.support import scenario_copy

AUTO = 'steps_per_wingbeat = "auto"\ntolerance = 1e-3\ntolerance_on = ["structure.q"]'


@pytest.mark.slow
@pytest.mark.parametrize("wing", ["hawkmoth", "tapered"])
def test_auto_step_meets_the_tolerance_against_the_monolithic_solution(tmp_path, hawkmoth_fmus, capsys, wing):
    path = scenario_copy(tmp_path, "hover", wing, **{"steps_per_wingbeat = 100": AUTO})
    build = hawkmoth_fmus["bet"].parent
    assert main(["--build-dir", str(build), "run", str(path), "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    auto = summary["auto_step"]
    n = auto["steps_per_wingbeat"]
    assert f"step chosen: {n} steps per wingbeat" in out
    assert [t["steps_per_wingbeat"] for t in auto["refinements"]][:3] == [25, 50, 100]
    assert auto["estimated_error"] <= 1e-3 and summary["time"]["steps"] == 25 * n
    names, rows = read_results(tmp_path / "run")
    assert rows.shape[0] == 25 * n + 1 and np.isfinite(rows).all()
    ref = reference_harmonics(load_scenario(path, FlapFsiLibrary(build)))
    for k in range(2):
        X = as_complex(summary["harmonics"][f"structure.q[{k + 1}]"])
        for order in (1, 3):
            assert abs(X[order] - ref[k][order]) / abs(ref[k][order]) <= 1e-3, (k, order)


@pytest.mark.parametrize("change, key, words", [
    ({"steps_per_wingbeat = 100": 'steps_per_wingbeat = "auto"'}, "[time] tolerance", "needs a tolerance"),
    ({"steps_per_wingbeat = 100": AUTO.replace('["structure.q"]', '["structure.dq"]')}, "[time] tolerance_on",
     "'structure.dq' is not in [output] harmonics"),
    ({"steps_per_wingbeat = 100": "steps_per_wingbeat = 100\ntolerance = 1e-3"}, "[time] tolerance",
     'only with steps_per_wingbeat = "auto"'),
    ({"steps_per_wingbeat = 100": 'steps_per_wingbeat = "fine"'}, "[time] steps_per_wingbeat", 'or "auto"'),
    ({"steps_per_wingbeat = 100": AUTO.replace("1e-3", "2.0")}, "[time] tolerance", "below 1"),
    ({"steps_per_wingbeat = 100": AUTO + "\nmax_steps_per_wingbeat = 50"}, "[time] max_steps_per_wingbeat",
     "three refinements"),
])
def test_bad_auto_step_settings_are_refused(tmp_path, hawkmoth_fmus, capsys, change, key, words):
    path = scenario_copy(tmp_path, "hover", **change)
    code = main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "run", str(path), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and str(path) in err and key in err and words in err, err


def test_a_tolerance_out_of_reach_is_an_error_not_a_result(tmp_path, hawkmoth_fmus, capsys):
    path = scenario_copy(tmp_path, "hover", **{"steps_per_wingbeat = 100": AUTO.replace("1e-3", "1e-9")
                                               + "\nmax_steps_per_wingbeat = 100", "wingbeats = 25": "wingbeats = 3"})
    code = main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "run", str(path), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 1 and "tolerance 1e-09 not reached by 100 steps per wingbeat" in err, err
    assert not (tmp_path / "run" / "summary.json").exists()
    assert (tmp_path / "run" / "auto_step" / "steps_100" / "results.csv").exists()
