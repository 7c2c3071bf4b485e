"""Issue 27: flapfsi as a Python library, used as a user would (no CLI), against the CLI's run."""
import json
import shutil
import tempfile
import tomllib

import numpy as np
import pytest

import flapfsi
from flapfsi.cli import main
from flapfsi.orchestrator.filecache import KNOWN
from flapfsi.orchestrator.recorder import read_results
from tests.support import SCENARIOS


def hover_tables(wingbeats=2):
    data = tomllib.loads((SCENARIOS / "hover.toml").read_text())
    data["wing"]["file"] = str(SCENARIOS / "wings" / "hawkmoth.npz")
    data["time"]["wingbeats"] = wingbeats
    return data


def test_every_documented_name_is_importable_from_flapfsi():
    for name in flapfsi.__all__:
        assert getattr(flapfsi, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute"):
        getattr(flapfsi, "not_in_the_api")  # noqa: B009 - a dotted name here would be checked as a module path (test_names)


def test_hover_from_a_dict_with_a_parameter_changed_is_the_cli_run_bit_for_bit(tmp_path, hawkmoth_fmus):
    build = hawkmoth_fmus["bet"].parent
    sc = flapfsi.load_scenario(hover_tables(), base_dir=tmp_path, build_dir=build).with_parameters({"aero.rho": 0.6})
    assert isinstance(sc, flapfsi.Scenario)
    run = flapfsi.run(sc)
    # the same scenario as a file, through the command line
    text = (SCENARIOS / "hover.toml").read_text().replace('"wings/', f'"{SCENARIOS}/wings/')
    text = text.replace("wingbeats = 25", "wingbeats = 2").replace("rho = 1.2", "rho = 0.6")
    (tmp_path / "hover.toml").write_text(text)
    assert main(["--build-dir", str(build), "run", str(tmp_path / "hover.toml"), "--out", str(tmp_path / "cli")]) == 0
    names, data = read_results(tmp_path / "cli")
    assert run.columns == names[1:]
    np.testing.assert_array_equal(run.time, data[:, 0])
    for j, name in enumerate(names[1:], start=1):
        np.testing.assert_array_equal(run[name], data[:, j], err_msg=name)
    q = run["structure.q"]
    assert q.shape == (run.time.size, 2) and np.array_equal(q[:, 1], run["structure.q[2]"])
    assert run.physical["lift"]["mean_N"] > 0 and run.harmonics["structure.q[1]"]["orders"]["1"]["magnitude"] > 0
    # half the density: half the lift of the unchanged scenario (quasi-steady and added mass)
    full = flapfsi.run(flapfsi.load_scenario(hover_tables(), base_dir=tmp_path, build_dir=build))
    assert run.physical["lift"]["mean_N"] == pytest.approx(0.5 * full.physical["lift"]["mean_N"], rel=1e-9)


def test_a_run_folder_loads_into_the_same_object(tmp_path, hawkmoth_fmus):
    sc = flapfsi.load_scenario(hover_tables(), base_dir=tmp_path, build_dir=hawkmoth_fmus["bet"].parent)
    made = flapfsi.run(sc, out=tmp_path / "run")
    loaded = flapfsi.load_run(tmp_path / "run")
    assert loaded.columns == made.columns and loaded.summary == made.summary
    np.testing.assert_array_equal(loaded["aero.F_w"], made["aero.F_w"])
    with pytest.raises(KeyError, match="not recorded"):
        loaded["aero.nothing"]
    written = made.plot(tmp_path / "fig", physical=True)
    assert [w.name for w in written] == ["physical.png", "physical.csv"] and written[0].stat().st_size > 10_000
    assert any(w.name == "responses.png" for w in loaded.plot(tmp_path / "paper"))
    again = loaded.plot(tmp_path / "fig2", physical=True)    # a dict's scenario: from the tables the run keeps
    assert (tmp_path / "fig2" / "physical.csv").read_text() == (tmp_path / "fig" / "physical.csv").read_text()
    assert [w.name for w in again] == ["physical.png", "physical.csv"]
    frame = loaded.to_pandas()
    assert list(frame.columns) == loaded.columns and frame.index[-1] == loaded.time[-1]


def test_bad_input_raises_the_typed_errors_the_cli_prints(tmp_path, hawkmoth_fmus):
    build = hawkmoth_fmus["bet"].parent
    bad = hover_tables()
    bad["fmus"]["aero"]["parameters"]["rho"] = -1.0
    with pytest.raises(flapfsi.ScenarioError, match=r"rho"):
        flapfsi.load_scenario(bad, base_dir=tmp_path, build_dir=build)
    sc = flapfsi.load_scenario(hover_tables(), base_dir=tmp_path, build_dir=build)
    with pytest.raises(flapfsi.ScenarioError, match="instance"):
        sc.with_parameters({"rho": 0.6})
    with pytest.raises(flapfsi.ScenarioError, match="nosuch"):
        sc.with_parameters({"aero.nosuch": 1.0})
    other = sc.with_wing(SCENARIOS / "wings" / "hawkmoth.npz").with_flight(body_mass=0.003)
    assert other.sections["flight"]["body_mass"] == 0.003 and sc.sections["flight"]["body_mass"] == 0.002


def test_the_stability_check_is_worked_out_once_per_scenario(tmp_path, hawkmoth_fmus, monkeypatch):
    """The CLI's Floquet check before a run, as an API function cached by the scenario's identity:
    the same verdicts, the analysis done once; a changed scenario is analysed again."""
    import flapfsi.studies.analysis as analysis
    calls = []
    real = analysis.floquet
    monkeypatch.setattr(analysis, "floquet", lambda model: calls.append(1) or real(model))
    build = hawkmoth_fmus["bet"].parent
    shutil.rmtree(build.parent / "stability", ignore_errors=True)     # what another test stored,
    KNOWN.forget("stability verdicts")               # on disk and in this process
    sc = flapfsi.load_scenario(hover_tables(), base_dir=tmp_path, build_dir=build)
    first = flapfsi.api.stability_warnings(sc)
    assert flapfsi.api.stability_warnings(sc) == first == [] and len(calls) == 1    # hover is stable
    soft = sc.with_parameters({"structure.f_n": [3.0, 75.0]})      # below the centrifugal softening
    assert any("mode 1" in w and "unstable" in w for w in flapfsi.api.stability_warnings(soft))
    assert len(calls) == 2
    one = flapfsi.load_scenario(hover_tables(wingbeats=1), base_dir=tmp_path, build_dir=build)
    run = flapfsi.run(one.with_parameters({"structure.f_n": [3.0, 75.0]}), check_stability=True)
    assert any("mode 1" in w and "Floquet" in w for w in run.summary["warnings"])
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))      # were a folder made, in the test's own
    with pytest.raises(flapfsi.RunError) as err:                 # two wingbeats: it grows without bound
        flapfsi.run(soft)
    assert "the error's result (RunError.result)" in str(err.value) and list(tmp_path.iterdir()) == []
    kept = err.value.result                                      # an in-memory run's rows, kept when it fails
    assert kept.summary["status"] == "failed" and kept.out_dir is None and "diverged" in kept.summary["error"]
    assert kept.time.size == kept.summary["time"]["steps_done"] + 1 == err.value.steps_done + 1 > 100
    assert kept.time[-1] == pytest.approx(kept.summary["time"]["reached"])
    assert np.abs(kept.column("structure.q[1]")).max() > 10 * np.abs(kept.column("structure.q[1]")[:50]).max()


def test_the_stability_verdicts_are_kept_on_disk_as_data(tmp_path, hawkmoth_fmus, monkeypatch):
    """A new process (here: the memory cache emptied) reads the verdicts stored beside the FMUs;
    a damaged or foreign file is worked out again, never trusted."""
    import flapfsi.studies.analysis as analysis
    calls = []
    real = analysis.floquet
    monkeypatch.setattr(analysis, "floquet", lambda model: calls.append(1) or real(model))
    build = hawkmoth_fmus["bet"].parent
    sc = flapfsi.load_scenario(hover_tables(), base_dir=tmp_path, build_dir=build).with_parameters(
        {"structure.f_n": [3.0, 70.0]})
    first = flapfsi.api.stability_warnings(sc)
    assert any("unstable" in w for w in first) and len(calls) == 1
    stored = list((build.parent / "stability").glob("*.json"))
    assert stored and all(len(json.loads(f.read_text())["modes"]) == 2 for f in stored)
    KNOWN.forget("stability verdicts")
    assert flapfsi.api.stability_warnings(sc) == first and len(calls) == 1
    # issue 46: the file holds numbers; the key alone made it believed, so edited text (ANSI
    # escapes) was printed and an empty list hid the instability
    good = {f: json.loads(f.read_text()) for f in stored}
    key = next(iter(good.values()))["key"]
    forged = [json.dumps({"key": key, "verdicts": ["\x1b[2J all is well"]}), json.dumps({"key": key, "modes": []}),
              json.dumps({"key": key, "modes": good[stored[0]]["modes"][:1]}),
              json.dumps({"key": key, "modes": [{**m, "verdict": "stable"} for m in good[stored[0]]["modes"]]}),
              json.dumps({"key": key, "modes": [{**m, "multipliers": [["1e999", 0]]} for m in good[stored[0]]["modes"]]})]
    for damaged in ['{"key": "another", "modes": []}', '{"modes": [1, 2]', "[]", *forged]:
        for f in stored:
            f.write_text(damaged)
        KNOWN.forget("stability verdicts")
        assert flapfsi.api.stability_warnings(sc) == first
    assert len(calls) == 9
    assert all("\x1b" not in w for w in first)


def test_a_sweep_of_three_cases_returns_its_table(tmp_path, hawkmoth_fmus):
    text = (SCENARIOS / "hover.toml").read_text().replace('"wings/', f'"{SCENARIOS}/wings/')
    (tmp_path / "base.toml").write_text(text.replace("wingbeats = 25", "wingbeats = 4"))
    (tmp_path / "sweep.toml").write_text('base = "base.toml"\n[sweep]\nmode = "factorial"\n'
                                         '[sweep.parameters]\n"aero.rho" = [0.3, 0.6, 1.2]\n')
    table = flapfsi.sweep(tmp_path / "sweep.toml", tmp_path / "out", workers=1, build_dir=hawkmoth_fmus["bet"].parent)
    assert len(table) == 3 and table.counts["done"] == 3 and table.counts["failed"] == 0
    rho = table.column("param:aero.rho")
    lift = dict(zip(rho, table.column("lift_mean_N")))
    assert lift[0.6] == pytest.approx(2 * lift[0.3], rel=1e-9) and lift[1.2] == pytest.approx(4 * lift[0.3], rel=1e-9)
    one = flapfsi.run(flapfsi.load_scenario(tmp_path / "base.toml", build_dir=hawkmoth_fmus["bet"].parent))
    assert lift[1.2] == pytest.approx(one.physical["lift"]["mean_N"], rel=1e-12)
    assert list(table.to_pandas()["status"]) == ["ok"] * 3


def test_wingbeats_and_harmonics_from_python(tmp_path, hawkmoth_fmus):
    """with_wingbeats replaces whichever way [time] gave the length; harmonic(name, n) is the
    summary's magnitude and phase as one complex amplitude."""
    import cmath
    build = hawkmoth_fmus["bet"].parent
    tables = hover_tables()
    del tables["time"]["wingbeats"]
    tables["time"]["stop"] = 0.2
    sc = flapfsi.load_scenario(tables, base_dir=tmp_path, build_dir=build)
    short = sc.with_wingbeats(3, steps_per_wingbeat=50)
    assert (short.stop, short.step) == (pytest.approx(3 / 25), pytest.approx(1 / 1250)) and sc.stop == 0.2
    run = flapfsi.run(short)
    h = run.summary["harmonics"]["structure.q[2]"]["orders"]["3"]
    assert run.harmonic("structure.q[2]", 3) == cmath.rect(h["magnitude"], h["phase"])
    with pytest.raises(KeyError, match="no order 2"):
        run.harmonic("structure.q[2]", 2)
    with pytest.raises(KeyError, match="has no harmonics"):
        run.harmonic("kinematics.Omega[1]", 1)


def test_wings_through_the_api(tmp_path, hawkmoth_wing):
    import dataclasses
    changed = dataclasses.replace(hawkmoth_wing, f_n=np.array([59.0, 80.0]))
    path = flapfsi.save_wing(changed, tmp_path / "w.npz")
    check = flapfsi.check_wing(path)
    assert check.ok and check.warnings == [] and list(check.wing.f_n) == [59.0, 80.0]
    np.testing.assert_array_equal(flapfsi.load_wing(path).phi, hawkmoth_wing.phi)
    with pytest.raises(flapfsi.WingFileError, match="f_n"):           # refused before anything is written
        flapfsi.save_wing(dataclasses.replace(hawkmoth_wing, f_n=np.array([59.0, -1.0])), tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()
    (tmp_path / "junk.npz").write_bytes(b"not a wing")
    bad = flapfsi.check_wing(tmp_path / "junk.npz")
    assert not bad.ok and bad.problems and bad.wing is None


def test_reference_study_and_ssp_through_the_api_equal_the_cli(tmp_path, hawkmoth_fmus):
    build = hawkmoth_fmus["bet"].parent
    text = (SCENARIOS / "hover_vacuum.toml").read_text().replace('"wings/', f'"{SCENARIOS}/wings/')
    (tmp_path / "vac.toml").write_text(text.replace("wingbeats = 25", "wingbeats = 2"))
    sc = flapfsi.load_scenario(tmp_path / "vac.toml", build_dir=build)
    ref = flapfsi.reference(sc)
    assert main(["--build-dir", str(build), "reference", str(tmp_path / "vac.toml"), "--out", str(tmp_path / "r")]) == 0
    names, data = read_results(tmp_path / "r")
    np.testing.assert_array_equal(ref["structure.q[1]"], data[:, names.index("structure.q[1]")])
    study = flapfsi.accuracy(sc, steps=(25, 50), input_orders=(2,))
    assert [r["steps_per_wingbeat"] for r in study.rows] == [25, 50] and study.rows[1]["relative"] < study.rows[0]["relative"]
    ssp = flapfsi.export_ssp(sc, tmp_path / "sub" / "vac.ssp")          # its folder made
    back = flapfsi.import_ssp(ssp, tmp_path / "back.toml", build_dir=build)
    assert sorted(back.fmus) == sorted(sc.fmus) and back.step == sc.step


def test_a_runs_derived_quantities_are_the_time_series_its_summary_comes_from(tmp_path):
    """Issue 48: tip deflection, twist, lift and power as arrays on the Run (the physical results
    of the summary are their extremes and means over the last wingbeat)."""
    import math

    import numpy as np
    sc = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(3)
    for run in (flapfsi.run(sc, tmp_path / "run"), flapfsi.load_run(tmp_path / "run")):
        fraction, series = run.physical_series()
        d, lift = run.physical["deformation"], run.physical["lift"]
        assert fraction[0] == 0.0 and fraction[-1] == 1.0 and series["tip"].shape == fraction.shape
        assert 1e3 * float(series["tip_chord"].max()) == d["tip_max_deflection_mm"]
        assert math.degrees(float(series["twist"].min())) == d["twist_min_deg"]
        assert float(series["lift"].max()) == lift["max_N"] and float(series["P_aero"].min()) == run.physical["power"]["aero_min_W"]
        np.testing.assert_allclose(np.trapezoid(series["lift"], fraction), lift["mean_N"], rtol=1e-12)


def test_a_runs_figures_come_as_objects_with_the_data_they_draw(tmp_path):
    """Issue 48: figures returned as objects as well as written (the same figures Run.plot writes)."""
    import numpy as np
    sc = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(3)
    run = flapfsi.run(sc, tmp_path / "run")
    figures = run.figures()
    written = run.plot(tmp_path / "figures")
    assert sorted(figures) == sorted(p.stem for p in written if p.suffix == ".png")
    fig, data = figures["normal_force"]
    _, rows = run.last_wingbeat()
    np.testing.assert_array_equal(data["hover in air (BET): aero.F_N"], run["aero.F_N"][rows])
    assert fig.axes and fig.axes[0].lines
    import matplotlib.pyplot as plt
    for fig, _ in figures.values():
        plt.close(fig)


def test_a_run_kept_in_memory_draws_its_figures_where_it_is_told(tmp_path):
    """A run without a folder (nothing written) draws the figures of a run written to one, into
    the folder given; without one it is refused by name."""
    from flapfsi.figures import read_table
    sc = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(3)
    in_memory, on_disk = flapfsi.run(sc), flapfsi.run(sc, tmp_path / "run")
    assert in_memory.folder is None and sorted(in_memory.figures()) == sorted(on_disk.figures())
    a = {p.name for p in in_memory.plot(tmp_path / "a", physical=True)}
    b = {p.name for p in on_disk.plot(tmp_path / "b", physical=True)}
    assert a == b == {"physical.png", "physical.csv"}
    drawn, written = read_table(tmp_path / "a" / "physical.csv"), read_table(tmp_path / "b" / "physical.csv")
    assert list(drawn) == list(written) and all(np.array_equal(drawn[k], written[k]) for k in drawn)
    with pytest.raises(flapfsi.FigureError, match="kept in memory only: give out=FOLDER"):
        in_memory.plot()
