"""The master for FMUs nobody here wrote (issue 47): what it runs and what it refuses as such."""
import math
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
    text = scenario.read_text()
    scenario.write_text(text + "[time]\nstop = 3.0\nstep = 0.007\n")
    assert main(["run", str(scenario), "--out", str(tmp_path / "uneven")]) == 2
    err = capsys.readouterr().err
    assert "stop = 2.996 (428 steps) or 3.003 (429 steps)" in err and 'last_step = "shorten"' in err, err
    # ... or, asked for, a shorter last step that ends at stop, as fmpy's: 10 steps of 0.125 s, then 0.05 s
    scenario.write_text(text + '[time]\nstop = 1.3\nstep = 0.125\nlast_step = "shorten"\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "shortened")]) == 0
    names, ours = read_results(tmp_path / "shortened")
    theirs = fmpy.simulate_fmu(str(fmu), start_values={"k": -0.7}, output=["x"], stop_time=1.3, step_size=0.125,
                               output_interval=0.125)
    assert ours.shape[0] == 12 and ours[-1, 0] == 1.3 and ours[-2, 0] == 1.25
    np.testing.assert_array_equal(ours[:, 0], theirs["time"])
    np.testing.assert_array_equal(ours[:, names.index("d.x")], theirs["x"])
    assert ours[-1, names.index("d.x")] == ours[-2, names.index("d.x")] * math.exp(-0.7 * (1.3 - 1.25))
    scenario.write_text(text + '[time]\nperiod = 0.5\nstop = 1.3\nstep = 0.125\nlast_step = "shorten"\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "periodic")]) == 2
    assert "[time] last_step: a periodic run's steps divide its period" in capsys.readouterr().err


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


def _toy(name: str, folder, launcher: bool = True):
    """A toy FMU built with pythonfmu; ``launcher``: with the flapfsi launcher as its binary, which
    gives a pythonfmu slave FMI 2's fmi2Terminated (fmus/native/flapfsi_shim.c)."""
    import tempfile
    from pathlib import Path

    from pythonfmu.builder import FmuBuilder

    from flapfsi.fmus.build import compile_shim, install_shim
    from tests.support import TOY_FMUS
    fmu = Path(FmuBuilder.build_FMU(TOY_FMUS / f"flapfsi_toy_{name}.py", dest=folder))
    if launcher:
        with tempfile.TemporaryDirectory() as tmp:
            shim = compile_shim(Path(tmp) / "shim.so")
            assert shim is not None, "no C compiler: the launcher cannot be built"
            install_shim(fmu, fmu.stem, shim)
    return fmu


def _with_enumerations(fmu, names: tuple[str, ...], items=(("off", 1), ("on", 2), ("auto", 3))):
    """The FMU with the Integer variables ``names`` declared as Enumerations of type Mode (pythonfmu
    writes none; FMI 2 reads and sets an Enumeration as an Integer, so the binary is the same)."""
    import re
    path = fmu.with_name("enumerated.zip")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(path, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                listed = "".join(f'<Item name="{n}" value="{v}"/>' for n, v in items)
                text = text.replace("\t<LogCategories>", f'\t<TypeDefinitions><SimpleType name="Mode"><Enumeration>'
                                    f'{listed}</Enumeration></SimpleType></TypeDefinitions>\n\t<LogCategories>')
                for name in names:
                    text = re.sub(rf'(name="{name}"[^>]*>\s*)<Integer', r'\1<Enumeration declaredType="Mode"', text)
                data = text.encode()
            dst.writestr(item, data)
    path.replace(fmu)
    return fmu


def test_an_fmu_that_ends_the_simulation_completes_early_as_fmpy_ends_it(tmp_path, capsys):
    """Stair to 10 s stopped at 8.8 s as "failed" (fmi2Discard); it had set fmi2Terminated, which
    fmpy honours, ending at 9 s with the last row kept. The counter ends at count 37 (t = 9.25 s)."""
    import json

    import fmpy
    import numpy as np

    from flapfsi.orchestrator.recorder import read_results
    fmu = _toy("counter", tmp_path)
    scenario = tmp_path / "c.toml"
    scenario.write_text(f'[fmus.counter]\nfmu = "{fmu}"\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    assert "ended by counter at t = 9.25 s (fmi2Terminated): count 37 reached limit 37" in capsys.readouterr().out
    names, ours = read_results(tmp_path / "run")
    theirs = fmpy.simulate_fmu(str(fmu), output=["count", "odd"])
    assert names == ["time", "counter.count", "counter.odd"] and ours.shape == (38, 3)
    np.testing.assert_array_equal(ours[:, 0], theirs["time"])
    np.testing.assert_array_equal(ours[:, 1], theirs["count"])
    np.testing.assert_array_equal(ours[:, 2], theirs["odd"].astype(float))
    text = (tmp_path / "run" / "results.csv").read_text().splitlines()
    assert text[1] == "0.0,0,0" and text[-1] == "9.25,37,1"         # Integers as whole numbers, Booleans 0/1
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["time"]["reached"] == 9.25
    assert summary["time"]["steps_done"] == 37 and summary["ended"]["by"] == "counter"
    # a step that fails without ending the simulation stays an error, and says the FMU gave no reason
    scenario.write_text(f'[fmus.counter]\nfmu = "{fmu}"\nparameters = {{ fail_at = 5 }}\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "fails")]) == 1
    err = capsys.readouterr().err
    assert "fmi2DoStep at t = 1.25 s returned fmi2Discard: the FMU logged no reason" in err, err
    assert json.loads((tmp_path / "fails" / "summary.json").read_text())["status"] == "failed"


def test_a_two_fmu_integer_and_boolean_chain_ends_with_its_source(tmp_path):
    """counter.count -> pass.count_in and counter.odd -> pass.flag_in under Gauss-Seidel and
    Jacobi, against a hand-written FMU2Slave loop of either scheme: exactly equal."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from flapfsi.orchestrator.recorder import read_texts
    counter, passthrough = _toy("counter", tmp_path), _toy("passthrough", tmp_path)
    for scheme in ("gauss-seidel", "jacobi"):
        scenario = tmp_path / f"{scheme}.toml"
        scenario.write_text(
            f'[fmus.counter]\nfmu = "{counter}"\nparameters = {{ limit = 9, increment = 2 }}\n'
            f'[fmus.pass]\nfmu = "{passthrough}"\n[time]\nstop = 4.0\nstep = 0.5\n'
            f'[coupling]\nscheme = "{scheme}"\nconnections = ["counter.count -> pass.count_in", '
            f'"counter.odd -> pass.flag_in"]\n[output]\nrecord = ["counter.count", "pass.count_out", "pass.flag_out"]\n')
        assert main(["run", str(scenario), "--out", str(tmp_path / scheme)]) == 0
        names, rows = read_texts(tmp_path / scheme)
        slaves = {}
        for name, fmu in (("counter", counter), ("pass", passthrough)):
            md = read_model_description(str(fmu))
            slaves[name] = (FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), instanceName=name,
                                      modelIdentifier=md.coSimulation.modelIdentifier),
                            {v.name: v.valueReference for v in md.modelVariables})
        (c, cv), (p, pv) = slaves["counter"], slaves["pass"]
        for s, _ in slaves.values():
            s.instantiate()
            s.setupExperiment(startTime=0.0, stopTime=4.0)
        c.setInteger([cv["limit"], cv["increment"]], [9, 2])
        for s, _ in slaves.values():
            s.enterInitializationMode()
        c.exitInitializationMode()
        count, odd = c.getInteger([cv["count"]])[0], c.getBoolean([cv["odd"]])[0]
        p.setInteger([pv["count_in"]], [count])
        p.setBoolean([pv["flag_in"]], [odd])
        p.exitInitializationMode()
        expected, t = [], 0.0
        while True:
            expected.append([repr(t), str(count), str(p.getInteger([pv["count_out"]])[0]),
                             str(int(p.getBoolean([pv["flag_out"]])[0]))])
            if count >= 9:
                break
            before = (count, odd)
            try:
                c.doStep(t, 0.5)
            except Exception:      # fmi2Discard: the counter ended the simulation (fmi2Terminated)
                assert c.getBooleanStatus(3)
            count, odd = c.getInteger([cv["count"]])[0], c.getBoolean([cv["odd"]])[0]
            fed = (count, odd) if scheme == "gauss-seidel" else before
            p.setInteger([pv["count_in"]], [fed[0]])
            p.setBoolean([pv["flag_in"]], [fed[1]])
            p.doStep(t, 0.5)
            t += 0.5
        for s, _ in slaves.values():
            s.terminate()
            s.freeInstance()
        assert names == ["time", "counter.count", "pass.count_out", "pass.flag_out"]
        assert rows == expected and len(rows) == 6, (scheme, rows)       # counts 0, 2, 4, 6, 8, 10: ends at 2.5 s


def test_boolean_string_and_enumeration_values_are_set_passed_on_and_recorded_as_fmpy_reads_them(tmp_path, capsys):
    """Integer, Boolean and String outputs were dropped without a word ("completed", a results.csv
    of time only); an Enumeration input could not be set."""
    import fmpy
    import numpy as np

    from flapfsi.orchestrator.recorder import read_results, read_texts
    fmu = _with_enumerations(_toy("passthrough", tmp_path, launcher=False), ("mode_in", "mode_out"))
    text = 'he said "hi", then\nleft'
    scenario = tmp_path / "p.toml"
    scenario.write_text(f'[fmus.p]\nfmu = "{fmu}"\n[fmus.p.parameters]\nprefix = ">"\ncount_in = -7\n'
                        f'flag_in = true\nmode_in = "auto"\ntext_in = {text!r}\n'.replace("'", '"""')
                        + '[time]\nstop = 1.0\nstep = 0.25\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    names, rows = read_texts(tmp_path / "run")
    assert names == ["time", "p.count_out", "p.flag_out", "p.text_out", "p.mode_out"]     # every output, any type
    assert all(r[1:] == ["-7", "1", ">" + text, "3"] for r in rows) and len(rows) == 5
    raw = (tmp_path / "run" / "results.csv").read_text().splitlines()
    assert raw[1] == '0.0,-7,1,">he said ""hi"", then\\nleft",3'                  # one line a row, RFC 4180 quotes
    names, data = read_results(tmp_path / "run")
    assert np.isnan(data[:, 3]).all()
    theirs = fmpy.simulate_fmu(str(fmu), start_values={"count_in": -7, "flag_in": True, "mode_in": 3},
                               stop_time=1.0, step_size=0.25, output_interval=0.25,
                               output=["count_out", "flag_out", "mode_out"])
    np.testing.assert_array_equal(data[:, 0], theirs["time"])
    for column, name in ((1, "count_out"), (2, "flag_out"), (4, "mode_out")):
        np.testing.assert_array_equal(data[:, column], theirs[name].astype(float))
    # a connection joins outputs and inputs of one type only
    scenario.write_text(f'[fmus.a]\nfmu = "{fmu}"\n[fmus.b]\nfmu = "{fmu}"\n[time]\nstop = 1.0\nstep = 0.25\n'
                        '[coupling]\nconnections = ["a.count_out -> b.flag_in"]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "mixed")]) == 2
    assert "a.count_out is Integer, b.flag_in is Boolean: an output feeds an input of the same type only" in \
        capsys.readouterr().err
    scenario.write_text(scenario.read_text().replace("a.count_out -> b.flag_in", "a.mode_out -> b.count_in"))
    assert main(["run", str(scenario), "--out", str(tmp_path / "mixed")]) == 2
    assert "a.mode_out is Enumeration, b.count_in is Integer" in capsys.readouterr().err
    scenario.write_text(scenario.read_text().replace('"a.mode_out -> b.count_in"', '"a.mode_out -> b.mode_in", '
                        '"a.text_out -> b.text_in"') + '[fmus.a.parameters]\nmode_in = 2\ntext_in = "x"\n'
                        '[output]\nrecord = ["b.mode_out", "b.text_out"]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "chain")]) == 0
    assert read_texts(tmp_path / "chain")[1][-1] == ["1.0", "2", "x"]
    scenario.write_text(scenario.read_text().replace('record = ["b.mode_out", "b.text_out"]\n',
                                                     'record = ["b.mode_out"]\nharmonics = ["b.mode_out"]\n'))
    assert main(["run", str(scenario), "--out", str(tmp_path / "h")]) == 2
    assert "'b.mode_out' is Enumeration; harmonics are of Real variables" in capsys.readouterr().err


def test_the_first_row_of_a_feedback_loop_is_consistent(tmp_path):
    """With a feedback loop the t = 0 row showed an input set from a zeroed buffer, before its
    source was initialised. Here accumulator.u = added.F and added.a = accumulator.x: at t = 0,
    u = F = -Ma x0 with x0 the accumulator's start value."""
    import numpy as np

    from flapfsi.orchestrator.recorder import read_results
    acc, added = _toy("accumulator", tmp_path, launcher=False), _toy("added_mass", tmp_path, launcher=False)
    Ma = np.array([[1.3, 0.1], [0.1, 1.2]])
    x0 = np.array([0.75, -1.5])
    for scheme in ("gauss-seidel", "jacobi"):          # (the toys cannot save a state: no implicit scheme)
        scenario = tmp_path / f"{scheme}.toml"
        scenario.write_text(
            f'[fmus.acc]\nfmu = "{acc}"\nparameters = {{ x = [0.75, -1.5] }}\n[fmus.added]\nfmu = "{added}"\n'
            f'[time]\nstop = 0.5\nstep = 0.125\n[coupling]\nscheme = "{scheme}"\nconnections = '
            f'["acc.x[1] -> added.a1", "acc.x[2] -> added.a2", "added.F1 -> acc.u[1]", "added.F2 -> acc.u[2]"]\n'
            f'[output]\nrecord = ["acc.u", "acc.x", "added.a1", "added.a2", "added.F1", "added.F2"]\n')
        assert main(["run", str(scenario), "--out", str(tmp_path / scheme)]) == 0
        names, data = read_results(tmp_path / scheme)
        first = dict(zip(names, data[0]))
        F = -Ma @ x0
        assert [first["acc.x[1]"], first["acc.x[2]"]] == list(x0) == [first["added.a1"], first["added.a2"]]
        np.testing.assert_allclose([first["added.F1"], first["added.F2"]], F, rtol=1e-15)
        assert [first["acc.u[1]"], first["acc.u[2]"]] == [first["added.F1"], first["added.F2"]], (scheme, first)


def test_an_fmu_that_ends_inside_a_step_ends_the_run_at_its_last_whole_step(tmp_path, capsys):
    """An FMU whose fmi2LastSuccessfulTime is the step's start: alone, the run ends on its last
    row as fmpy's does; with a partner (stepped to the step's end already), at the last step
    both finished."""
    import json

    import fmpy
    import numpy as np

    from flapfsi.orchestrator.recorder import read_results
    counter, passthrough = _toy("counter", tmp_path), _toy("passthrough", tmp_path)
    scenario = tmp_path / "c.toml"
    scenario.write_text(f'[fmus.counter]\nfmu = "{counter}"\nparameters = {{ limit = 5, end_inside = true }}\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "alone")]) == 0
    names, ours = read_results(tmp_path / "alone")
    theirs = fmpy.simulate_fmu(str(counter), output=["count", "odd"], start_values={"limit": 5, "end_inside": True})
    np.testing.assert_array_equal(ours[:, 0], np.unique(theirs["time"]))      # fmpy repeats the row of t = 1 s
    assert ours[-1].tolist() == [1.0, 4.0, 0.0]
    capsys.readouterr()
    scenario.write_text(scenario.read_text() + f'[fmus.pass]\nfmu = "{passthrough}"\n[coupling]\nscheme = "jacobi"\n'
                        'connections = ["counter.count -> pass.count_in"]\n[output]\nrecord = ["pass.count_out"]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "pair")]) == 0
    assert "ended by counter at t = 1 s (fmi2Terminated): count 4 would reach limit 5; the last whole step ends " \
           "at t = 1 s" in capsys.readouterr().out
    names, ours = read_results(tmp_path / "pair")
    assert ours[:, 1].tolist() == [0, 0, 1, 2, 3] and ours[-1, 0] == 1.0          # Jacobi: a step behind
    summary = json.loads((tmp_path / "pair" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["ended"]["inside_step"] is True
    assert summary["time"]["reached"] == 1.0 and summary["time"]["steps_done"] == 4


def test_a_string_that_names_a_file_by_chance_stays_out_of_an_ssp_archive(tmp_path):
    """A String that is an absolute path to a file was packed into the SSP archive whatever its
    FMU meant by it; only the Strings the library declares file-valued travel as files."""
    from pythonfmu.builder import FmuBuilder

    from tests.support import TOY_FMUS
    fmu = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_decay.py", dest=tmp_path)
    secret = tmp_path / "secret.txt"
    secret.write_text("not for the archive")
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[fmus.d]\nfmu = "{fmu}"\nparameters = {{ label = "{secret}" }}\n[time]\nstop = 0.5\nstep = 0.125\n')
    assert main(["ssp", "export", str(scenario), "--out", str(tmp_path / "s.ssp")]) == 0
    with zipfile.ZipFile(tmp_path / "s.ssp") as z:
        assert not any("secret" in n for n in z.namelist()), z.namelist()
        assert str(secret) in z.read("SystemStructure.ssd").decode() + "".join(
            z.read(n).decode() for n in z.namelist() if n.endswith(".ssv"))
