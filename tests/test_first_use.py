"""What a new user meets first, from the user's side: a run drawn from its folder, the API's
edges, the peaks reported, the docs' words (issue 45)."""
import json

import numpy as np
import pytest

import flapfsi
from flapfsi.cli import main
from tests.support import scenario_copy

SHORT = {"wingbeats = 25": "wingbeats = 3"}


@pytest.fixture(scope="module")
def hover_run(tmp_path_factory, hawkmoth_fmus):
    """``flapfsi run`` of a short hover, as a user runs it: (build folder, scenario, run folder)."""
    tmp = tmp_path_factory.mktemp("first_use")
    build = str(hawkmoth_fmus["bet"].parent)
    path = scenario_copy(tmp, "hover", **SHORT)
    assert main(["--build-dir", build, "run", str(path), "--out", str(tmp / "hover")]) == 0
    return build, path, tmp / "hover"


def test_a_saved_run_is_animated_and_drawn_from_its_folder(hover_run, tmp_path, capsys):
    build, _, folder = hover_run
    assert main(["--build-dir", build, "animate", str(folder), "--frames", "3", "--out", str(tmp_path / "w.gif")]) == 0
    assert (tmp_path / "w.gif").stat().st_size > 0
    assert main(["--build-dir", build, "plot", "--physical", str(folder), "--out", str(tmp_path / "fig")]) == 0
    assert (tmp_path / "fig" / "physical.png").stat().st_size > 0
    written = flapfsi.load_run(folder).plot(tmp_path / "api", physical=True)
    assert {p.name for p in written} == {"physical.png", "physical.csv"}


def test_a_run_made_with_another_wing_or_from_python_is_drawn_as_it_was_run(hover_run, tmp_path):
    """The summary keeps the tables the run had: ``--wing`` and ``with_parameters`` survive."""
    build, path, _ = hover_run
    sc = flapfsi.load_scenario(path, build_dir=build).with_parameters({"aero.rho": 0.6})
    run = flapfsi.run(sc, tmp_path / "half_air")
    again = flapfsi.load_run(tmp_path / "half_air")
    assert again.summary["tables"]["fmus"]["aero"]["parameters"]["rho"] == 0.6
    written = again.plot(tmp_path / "fig", physical=True)
    assert any(p.suffix == ".png" for p in written)
    from flapfsi.figures import load_run, physical_series
    _, series = physical_series(load_run(tmp_path / "half_air"))
    _, same = physical_series(load_run(tmp_path / "half_air"), run.scenario)
    for name in same:
        np.testing.assert_array_equal(series[name], same[name])


def test_a_run_whose_wing_changed_since_is_refused_with_the_reason(hover_run, tmp_path, capsys):
    import shutil
    build, path, folder = hover_run
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    summary = json.loads((copy / "summary.json").read_text())
    summary["tables"]["wing"]["file"] = str(tmp_path / "gone.npz")
    (copy / "summary.json").write_text(json.dumps(summary))
    assert main(["--build-dir", build, "plot", "--physical", str(copy), "--out", str(tmp_path / "fig")]) == 2
    err = capsys.readouterr().err
    assert "gone.npz" in err and "Traceback" not in err
