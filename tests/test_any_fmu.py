"""The master for FMUs nobody here wrote (issue 47): what it runs and what it refuses as such."""
import zipfile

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
