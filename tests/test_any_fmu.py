"""The master for FMUs nobody here wrote (issue 47): what it runs and what it refuses as such."""
import zipfile

import pytest

from flapfsi.cli import main

FMI3_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="three" instantiationToken="{1234}">
  <CoSimulation modelIdentifier="three"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="y" valueReference="1" causality="output" variability="continuous"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="1"/></ModelStructure>
</fmiModelDescription>"""


def test_an_fmi_3_fmu_is_refused_as_fmi_3(tmp_path, capsys):
    """It was refused as having "no binary for this platform (binaries/linux64/...)"."""
    fmu = tmp_path / "three.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", FMI3_DESCRIPTION)
        z.writestr("binaries/x86_64-linux/three.so", b"")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[fmus.three]\nfmu = "three.fmu"\n[time]\nstop = 1.0\nstep = 0.1\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "FMI 3.0 is not supported" in err and "no binary" not in err, err


def test_a_state_outputs_start_value_is_set_as_fmpy_sets_it(tmp_path, capsys):
    """``Dahlquist x = 1.5`` was refused as "not a parameter"; FMI 2 lets a master set an output
    or state with initial exact or approx before initialization, as fmpy's start_values do."""
    import fmpy
    import numpy as np
    from pythonfmu.builder import FmuBuilder

    from flapfsi.orchestrator.recorder import read_results
    from tests.support import TOY_FMUS
    fmu = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_decay.py", dest=tmp_path)
    scenario = tmp_path / "decay.toml"
    scenario.write_text(f'[fmus.d]\nfmu = "{fmu}"\nparameters = {{ k = -0.5, x = 1.5 }}\n'
                        f'[time]\nstop = 1.0\nstep = 0.1\n[output]\nrecord = ["d.x"]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    names, ours = read_results(tmp_path / "run")
    theirs = fmpy.simulate_fmu(str(fmu), start_values={"k": -0.5, "x": 1.5}, stop_time=1.0, step_size=0.1,
                               output_interval=0.1, output=["x"])
    np.testing.assert_array_equal(ours[:, names.index("d.x")], theirs["x"])       # a difference of exactly 0
    assert ours[0, names.index("d.x")] == 1.5 and ours[-1, 0] == 1.0
    scenario.write_text(scenario.read_text().replace("x = 1.5", "rate = 2.0"))
    assert main(["run", str(scenario), "--out", str(tmp_path / "run2")]) == 2
    err = capsys.readouterr().err
    assert "rate of d" in err and "causality = 'output'" in err and "initial = 'calculated'" in err, err


def test_a_period_in_seconds_drives_the_grid_and_the_harmonics_and_growth_is_said_generically(tmp_path, capsys):
    """Periodic analysis needed a frequency parameter in Hz; a growing solution was said to be an
    unstable wing mode. ``[time] period`` gives the period itself."""
    import json

    from pythonfmu.builder import FmuBuilder

    from tests.support import TOY_FMUS
    fmu = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_decay.py", dest=tmp_path)
    scenario = tmp_path / "p.toml"
    scenario.write_text(f'[fmus.d]\nfmu = "{fmu}"\nparameters = {{ k = 0.0, x = 2.5 }}\n'
                        f'[time]\nperiod = 0.5\nwingbeats = 4\nsteps_per_wingbeat = 10\n'
                        f'[output]\nharmonics = ["d.x"]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["period"] == 0.5 and summary["time"]["stop"] == 2.0 and summary["time"]["steps"] == 40
    h = summary["harmonics"]["d.x"]
    assert h["mean"] == pytest.approx(2.5, rel=1e-15) and h["orders"]["1"]["magnitude"] < 1e-15
    scenario.write_text(scenario.read_text().replace("k = 0.0", "k = 2.0"))
    assert main(["run", str(scenario), "--out", str(tmp_path / "grows")]) == 1
    err = capsys.readouterr().err
    assert "over the last period d.x grew" in err and "an unstable system" in err and "wing mode" not in err
    scenario.write_text(scenario.read_text().replace("period = 0.5", 'period = 0.5\nflap_frequency = "d.k"'))
    assert main(["run", str(scenario), "--out", str(tmp_path / "both")]) == 2
    assert "give the period or flap_frequency, not both" in capsys.readouterr().err


def test_a_string_is_a_file_only_where_it_is_declared_one(tmp_path):
    """``String_input = "on/off"`` was refused as "no such file", and a String that happened to
    match a file next to the scenario was replaced by its absolute path. Whether a String names
    a file is the library's declaration (the built-in FMUs' ``table``), not its spelling."""
    from pythonfmu.builder import FmuBuilder

    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from tests.support import TOY_FMUS
    fmu = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_decay.py", dest=tmp_path)
    (tmp_path / "notes.txt").write_text("a file beside the scenario")
    for label in ("on/off", "notes.txt", "../../etc/passwd", "./x"):
        scenario = tmp_path / "s.toml"
        scenario.write_text(f'[fmus.d]\nfmu = "{fmu}"\nparameters = {{ label = "{label}" }}\n'
                            f'[time]\nstop = 0.2\nstep = 0.1\n')
        sc = load_scenario(scenario, FlapFsiLibrary(tmp_path / "build"))
        assert [(v.name, x) for v, x in sc.parameters["d"]] == [("label", label)]


def test_a_scenario_without_time_runs_the_fmus_default_experiment_as_fmpy_does(tmp_path, capsys):
    """A scenario without [time] failed ("give exactly one of stop and wingbeats")."""
    import fmpy
    import numpy as np
    from pythonfmu.builder import FmuBuilder

    from flapfsi.orchestrator.recorder import read_results
    from tests.support import TOY_FMUS
    fmu = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_decay.py", dest=tmp_path)
    scenario = tmp_path / "d.toml"
    scenario.write_text(f'[fmus.d]\nfmu = "{fmu}"\nparameters = {{ k = -0.7 }}\n[output]\nrecord = ["d.x"]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    names, ours = read_results(tmp_path / "run")
    theirs = fmpy.simulate_fmu(str(fmu), start_values={"k": -0.7}, output=["x"])
    assert ours[-1, 0] == 1.5 and ours.shape[0] == 13                      # 1.5 s in steps of 0.125 s
    np.testing.assert_array_equal(ours[:, names.index("d.x")], theirs["x"])
    np.testing.assert_array_equal(ours[:, 0], theirs["time"])
    scenario.write_text(scenario.read_text() + "[time]\nstop = 3.0\nstep = 0.007\n")
    assert main(["run", str(scenario), "--out", str(tmp_path / "uneven")]) == 2
    err = capsys.readouterr().err
    assert "every step here is of one size" in err and "stop = 2.996 (428 steps) or 3.003 (429 steps)" in err, err


ENUMERATION_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="enum" guid="{1}">
  <CoSimulation modelIdentifier="enum"/>
  <TypeDefinitions><SimpleType name="Mode"><Enumeration><Item name="off" value="1"/><Item name="on" value="2"/>
  </Enumeration></SimpleType></TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="mode" valueReference="0" causality="parameter" variability="tunable">
      <Enumeration declaredType="Mode" start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>"""


def test_an_enumeration_parameter_takes_an_items_value_or_name(tmp_path):
    """``Enumeration_input = 2`` was refused as "expected a string for String", and ``"2"`` ended
    in an internal error (KeyError 'Enumeration')."""
    from flapfsi.orchestrator.fmi import FmuInstance, LoadedFmu
    from flapfsi.orchestrator.scenario import ScenarioError, load_scenario
    fmu = tmp_path / "enum.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", ENUMERATION_DESCRIPTION)
        z.writestr("binaries/linux64/enum.so", b"")
    path = tmp_path / "e.toml"
    for given, expected in (('"2"', None), (2, 2), ('"on"', 2), ('"off"', 1), (3, None), ("true", None)):
        path.write_text(f'[fmus.e]\nfmu = "enum.fmu"\nparameters = {{ mode = {given} }}\n[time]\nstop = 1.0\nstep = 0.5\n')
        if expected is None:
            with pytest.raises(ScenarioError, match=r"expected an item of Enumeration mode \(off = 1, on = 2\)"):
                load_scenario(path)
        else:
            assert [(v.name, x) for v, x in load_scenario(path).parameters["e"]] == [("mode", expected)]
    calls = []

    class Slave:                                     # records which setter the master calls
        def __getattr__(self, setter):
            return lambda vrs, values: calls.append((setter, vrs, values))
    instance = FmuInstance.__new__(FmuInstance)      # no binary to instantiate: the setter it calls
    instance.slave, instance.errors_logged, instance.log, instance.time = Slave(), 0, [], None
    instance.set_start(LoadedFmu(fmu).scalars["mode"], 2)
    assert calls == [("setInteger", [0], [2])]        # FMI 2 sets an Enumeration as an Integer


NAMES_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="names" guid="{2}">
  <CoSimulation modelIdentifier="names"/>
  <ModelVariables>
    <ScalarVariable name="out put" valueReference="0" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="in-put" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="body.frame.r" valueReference="2" causality="output" variability="continuous"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/><Unknown index="3"/></Outputs></ModelStructure>
</fmiModelDescription>"""


def test_names_with_spaces_dashes_and_dots_are_written_in_quotes_in_connections(tmp_path):
    """Variable names with spaces or '-' could not appear in connections (instances are named by
    the scenario, as identifiers; quotes work for them too)."""
    from flapfsi.orchestrator.scenario import ScenarioError, load_scenario, reference_parts, written_reference
    fmu = tmp_path / "names.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", NAMES_DESCRIPTION)
        z.writestr("binaries/linux64/names.so", b"")
    path = tmp_path / "n.toml"
    path.write_text('[fmus.first]\nfmu = "names.fmu"\n[fmus.second]\nfmu = "names.fmu"\n'
                    '[time]\nstop = 1.0\nstep = 0.5\n[coupling]\nconnections = ['
                    '\'"first"."out put" -> second.in-put\', \'second.body.frame.r -> first."in-put"\']\n'
                    '[output]\nrecord = [\'first."out put"\']\n')
    sc = load_scenario(path)
    assert [(c.source, c.source_vars[0].name, c.target, c.target_vars[0].name) for c in sc.connections] == [
        ("first", "out put", "second", "in-put"), ("second", "body.frame.r", "first", "in-put")]
    assert [(i, v.name) for i, v in sc.record] == [("first", "out put")]
    for inst, name in (("first fmu", "out put"), ("a", "x->y"), ("a.b", "c"), ("a", "body.r[1]")):
        assert reference_parts(written_reference(inst, name)) == (inst, name)
    path.write_text(path.read_text().replace('\'"first"."out put" -> second.in-put\'', "'a.x -> b.y -> c.z'"))
    with pytest.raises(ScenarioError, match="in double quotes"):
        load_scenario(path)
