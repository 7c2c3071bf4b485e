"""What a new user meets first, from the user's side: a run drawn from its folder, the API's
edges, the peaks reported, the docs' words (issue 45)."""
import json
import math
from pathlib import Path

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


def test_the_animation_draws_the_scenarios_vertical_upwards_and_says_when_the_wing_leaves_the_linear_range(
        hover_run, tmp_path, capsys):
    from flapfsi.animation import display_frame
    for up, label in (([-1.0, 0.0, 0.0], "-X"), ([0.0, 0.0, 2.0], "Z"), ([0.0, 1.0, 1.0], "Y")):
        view, names = display_frame(up)
        np.testing.assert_allclose(view @ view.T, np.eye(3), atol=1e-15)      # a rotation
        assert np.linalg.det(view) == pytest.approx(1.0)
        np.testing.assert_allclose(view[2], np.asarray(up) / np.linalg.norm(up))      # up is drawn upwards
        assert names[2] == label
    np.testing.assert_array_equal(display_frame(None)[0][2], [0.0, 0.0, 1.0])
    build, _, folder = hover_run
    assert main(["--build-dir", build, "animate", str(folder), "--frames", "2", "--out", str(tmp_path / "w.gif")]) == 0
    err = capsys.readouterr().err
    assert "% of its span" in err and "linear modal model" in err
    pct = float(err.split("deflects up to ")[1].split(" %")[0])
    from flapfsi.fmus.wing import WingModel
    from tests.support import SCENARIOS
    wing = WingModel.load(SCENARIOS / "wings" / "hawkmoth.npz")
    run = flapfsi.load_run(folder)
    last = run.time >= run.time[-1] - 0.04 - 1e-12
    W = run["structure.q"][last] @ wing.phi.T                # Eq. 7 at every node over the last wingbeat
    assert pct == pytest.approx(100 * np.abs(W).max() / 0.054, abs=0.5)
    assert pct > 40                                          # hover's 3rd wingbeat: 25 mm of a 54 mm span


def test_signed_peaks_are_reported_as_maximum_and_minimum_and_the_tip_over_its_whole_chord(hover_run):
    """Hover's twist reaches +-29.26 deg (the sign of "the" peak flipped with run length or rho),
    and the tip's leading-edge corner deflects more than the trailing-edge node once called "the
    tip": the summary gives both extremes, over the whole tip chord, from Eq. 7 written here."""
    from flapfsi.fmus.wing import WingModel
    from tests.support import SCENARIOS
    _, _, folder = hover_run
    run = flapfsi.load_run(folder)
    d = run.physical["deformation"]
    wing = WingModel.load(SCENARIOS / "wings" / "hawkmoth.npz")
    last = run.time >= run.time[-1] - 0.04 - 1e-12
    q = run["structure.q"][last]
    x = np.linspace(0.0, float(wing.x_te(0.054)), 101)                 # the tip chord, finely
    W = q @ wing.modes_at(x, np.full(x.size, 0.054)).T
    assert d["tip_max_deflection_mm"] == pytest.approx(1e3 * W.max(), rel=1e-3)
    assert d["tip_min_deflection_mm"] == pytest.approx(1e3 * W.min(), rel=1e-3)
    assert d["tip_max_deflection_mm"] > 0 > d["tip_min_deflection_mm"]
    y = 0.9 * 0.054
    edges = q @ wing.modes_at([float(wing.x_le(y)), float(wing.x_te(y))], [y, y]).T
    twist = np.degrees(np.arctan((edges[:, 1] - edges[:, 0]) / float(wing.chord(y))))
    assert d["twist_max_deg"] == pytest.approx(twist.max(), rel=1e-9)
    assert d["twist_min_deg"] == pytest.approx(twist.min(), rel=1e-9)
    assert d["twist_max_deg"] > 5 and d["twist_min_deg"] < -5          # both signs, of tens of degrees
    for section, names in (("lift", ("max_N", "min_N")), ("power", ("aero_max_W", "aero_min_W"))):
        assert all(name in run.physical[section] for name in names)
    assert not any("peak" in key and "magnitude" not in key and "node_mean" not in key
                   for section in run.physical.values() if isinstance(section, dict) for key in section)


def test_run_takes_a_scenario_file_or_its_tables_and_refuses_anything_else_by_name(hover_run, tmp_path):
    build, path, folder = hover_run
    from_path = flapfsi.run(str(path))                   # a path, as fmpy.simulate_fmu takes a file name
    assert from_path.folder is None and from_path.summary["status"] == "completed"
    np.testing.assert_array_equal(from_path["structure.q"], flapfsi.load_run(folder)["structure.q"])
    import tomllib
    tables = tomllib.loads(path.read_text())
    from_dict = flapfsi.run(tables, tmp_path / "d")
    np.testing.assert_array_equal(from_dict["structure.q"], from_path["structure.q"])
    for bad in (None, 3, ["hover.toml"]):
        with pytest.raises(TypeError, match="flapfsi.load_scenario"):
            flapfsi.run(bad)


def test_load_run_of_what_is_no_run_raises_the_documented_output_error(tmp_path):
    with pytest.raises(flapfsi.OutputError, match="no summary.json: not a run folder"):
        flapfsi.load_run(tmp_path / "nope")
    (tmp_path / "list").mkdir()
    (tmp_path / "list" / "summary.json").write_text("[1, 2]")
    (tmp_path / "list" / "results.csv").write_text("time\n0\n")
    with pytest.raises(flapfsi.OutputError, match="a JSON object is expected"):
        flapfsi.load_run(tmp_path / "list")
    (tmp_path / "list" / "summary.json").write_text("{no json")
    with pytest.raises(flapfsi.OutputError, match="not a readable run"):
        flapfsi.load_run(tmp_path / "list")
    from flapfsi.figures import FigureError
    assert flapfsi.FigureError is FigureError and "FigureError" in flapfsi.__all__
    from tests.support import REPO
    assert ".. autoexception:: FigureError" in (REPO / "docs" / "api.md").read_text()


def test_a_scenario_reads_back_its_parameters_prints_short_and_completes_only_what_users_call(hover_run):
    import math
    build, path, _ = hover_run
    sc = flapfsi.load_scenario(path, build_dir=build)
    assert sc["aero.rho"] == 1.2 and sc["kinematics.alpha0"] == pytest.approx(math.radians(60), rel=1e-15)
    assert sc.with_parameters({"aero.rho": 0.6})["aero.rho"] == 0.6
    assert sc["structure.zeta[2]"] == 0.05 and sc.parameters_of("aero")["n_strips"] == 20
    with pytest.raises(KeyError, match="its parameters: .*rho"):
        sc["aero.rhoo"]
    with pytest.raises(TypeError):
        sc.with_parameters(rho=0.6)                      # no name of the form instance.param is an identifier
    text = repr(sc)
    assert len(text) < 300 and "hover in air (BET)" in text and "300 steps" in text
    public = [n for n in dir(sc) if not n.startswith("_")]
    assert "with_parameters" in public and not {"loaded_with", "library_table", "fmu_refs"} & set(public)


def test_a_misspelt_parameter_is_told_apart_from_inputs_and_a_change_from_python_is_not_blamed_on_the_file(hover_run):
    build, path, _ = hover_run
    sc = flapfsi.load_scenario(path, build_dir=build)
    with pytest.raises(flapfsi.ScenarioError) as err:
        sc.with_parameters({"aero.rhoo": 1.0})
    text = str(err.value)
    assert "as changed in Python (aero.rhoo=1.0)" in text and "did you mean rho?" in text
    params, inputs = text.split("its parameters: ")[1].split("; its inputs")
    assert "rho" in params and "Omega" not in params and "Omega" in inputs
    bad = path.with_name("typo.toml")
    bad.write_text(path.read_text().replace("rho = 1.2", "rhoo = 1.2"))
    with pytest.raises(flapfsi.ScenarioError) as err:
        flapfsi.load_scenario(bad, build_dir=build)
    assert str(err.value).startswith(f"{bad}: [fmus.aero.parameters] rhoo") and "Python" not in str(err.value)


def test_a_sweep_given_as_a_dict_returns_numbers_and_its_base_cases_values(hover_run, tmp_path):
    import math
    build, path, _ = hover_run
    table = flapfsi.sweep({"base": path.name, "sweep": {"mode": "one-at-a-time",
                                                        "parameters": {"kinematics.alpha0": ["50 deg", "70 deg"]}}},
                          tmp_path / "out", workers=1, build_dir=build, base_dir=path.parent)
    assert table.counts["done"] == 3 and (tmp_path / "out" / "sweep.toml").is_file()
    alpha0 = table.column("param:kinematics.alpha0")          # base case first: hover's own 60 deg
    np.testing.assert_allclose(alpha0, [math.radians(60), math.radians(50), math.radians(70)], rtol=1e-15)
    lift = table.column("lift_mean_N")
    one = flapfsi.run(flapfsi.load_scenario(path, build_dir=build).with_parameters({"kinematics.alpha0": "50 deg"}))
    assert lift[1] == pytest.approx(one.physical["lift"]["mean_N"], rel=1e-12)
    assert "case-0000" in repr(table.rows[0]["case"]) and "3 done" in repr(table)
    from tests.support import REPO
    docs = (REPO / "docs" / "sweeps.md").read_text()
    assert "its id," not in docs and "`case`" in docs and "Dask pays" in docs


def test_outputs_read_in_initialization_mode_follow_the_parameters_set(hawkmoth_fmus, tmp_path):
    """libcosim and Ecos read outputs between fmi2EnterInitializationMode and
    fmi2ExitInitializationMode (initial="exact", no <InitialUnknowns>): forward flight's V_inf
    read (0, 0, 0) there, and the structure's q[1] 0 with q0[1] = 1e-4. Read through fmpy, they
    are now what they are after initialization: -R^T U, q0, the BET's Q of the inputs set."""
    import fmpy

    from flapfsi.fmus.kinematics import rotation
    from tests.support import logging_slave

    def slave(role):
        folder = tmp_path / role
        fmpy.extract(str(hawkmoth_fmus[role]), str(folder))
        s, log, vr = logging_slave(hawkmoth_fmus[role], folder, role, initialise=False)
        s.setupExperiment(startTime=0.0)
        return s, vr

    k, vr = slave("kinematics")
    U = [-1.35, 0.0, -0.5]
    k.setReal([vr[f"U[{i}]"] for i in (1, 2, 3)], U)
    k.setReal([vr["alpha0"]], [math.radians(50)])
    k.enterInitializationMode()
    names = [f"V_inf[{i}]" for i in (1, 2, 3)] + ["alpha", "beta", "gamma"] + [f"Omega[{i}]" for i in (1, 2, 3)]
    during = k.getReal([vr[n] for n in names])
    k.exitInitializationMode()
    after = k.getReal([vr[n] for n in names])
    assert during == after
    alpha, beta, gamma = after[3:6]
    np.testing.assert_allclose(after[:3], -rotation([alpha, beta, gamma]).T @ U, rtol=1e-12)
    assert np.linalg.norm(after[:3]) == pytest.approx(math.hypot(1.35, 0.5), rel=1e-12)
    k.terminate()
    k.freeInstance()

    s, vr = slave("structure")
    s.setReal([vr["q0[1]"], vr["dq0[2]"]], [1e-4, 2e-3])
    s.enterInitializationMode()
    assert s.getReal([vr["q[1]"], vr["dq[2]"]]) == [1e-4, 2e-3]
    s.setReal([vr["q0[1]"]], [3e-4])                     # set again in initialization mode: followed
    assert s.getReal([vr["q[1]"]]) == [3e-4]
    s.exitInitializationMode()
    assert s.getReal([vr["q[1]"]]) == [3e-4]
    s.terminate()
    s.freeInstance()

    b, vr = slave("bet")
    Omega = [after[6], after[7], after[8]]
    b.enterInitializationMode()
    b.setReal([vr[f"Omega[{i}]"] for i in (1, 2, 3)], Omega)
    b.setReal([vr[f"V_inf[{i}]"] for i in (1, 2, 3)], after[:3])
    Q_during = b.getReal([vr["Q[1]"], vr["Q[2]"], vr["F_N"]])
    b.exitInitializationMode()
    Q_after = b.getReal([vr["Q[1]"], vr["Q[2]"], vr["F_N"]])
    assert Q_during == Q_after and Q_after[2] != 0.0
    b.terminate()
    b.freeInstance()


def test_running_an_archive_keeps_the_scenarios_own_run_and_names_the_archive(hover_run, tmp_path, monkeypatch, capsys):
    """``flapfsi run hover.ssp`` wrote runs/hover/, replacing the scenario's own run, and its
    summary and errors named a deleted temporary TOML; from another folder every FMU was built
    again under that folder's build/fmus/cache."""
    build, path, _ = hover_run
    ssp = tmp_path / "hover.ssp"
    assert main(["--build-dir", build, "ssp", "export", str(path), "--out", str(ssp)]) == 0
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "hover").mkdir(parents=True)
    (tmp_path / "runs" / "hover" / "mine.txt").write_text("the scenario's own run")
    assert main(["--build-dir", build, "run", str(ssp)]) == 0
    assert (tmp_path / "runs" / "hover" / "mine.txt").read_text() == "the scenario's own run"
    summary = json.loads((tmp_path / "runs" / "hover_ssp" / "summary.json").read_text())
    assert summary["archive"] == str(ssp) and Path(summary["scenario"]).is_file()
    assert str(ssp) in capsys.readouterr().out
    assert main(["--build-dir", build, "plot", "--physical", "runs/hover_ssp"]) == 0   # drawn from the kept scenario
    from flapfsi.library import DEFAULT_BUILD, REPO
    assert DEFAULT_BUILD == REPO / "build" / "fmus"              # a source checkout's, from any folder
    assert main(["run", str(path), "--out", str(tmp_path / "default_build")]) == 0
    assert not (tmp_path / "build").exists()


def test_the_docs_say_how_to_use_omsimulator_and_carry_no_recipe_building_another_projects_sources():
    from tests.support import REPO
    texts = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), REPO / "benchmarks" / "omsimulator_ssp.py"]
    for path in texts:
        text = path.read_text()
        for recipe in ("fetch github:", "cmake -S", "git archive", "build it from source"):
            assert recipe not in text, (path.name, recipe)
    readme = " ".join((REPO / "README.md").read_text().split())
    assert "--omsimulator /path/to/bin/OMSimulator" in readme and "as OpenModelica documents" in readme
