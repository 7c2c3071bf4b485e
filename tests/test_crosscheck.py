"""The FMI cross-check files: made by `flapfsi crosscheck`, and verified the way an importer would."""
import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv

from flapfsi.cli import main


@pytest.fixture(scope="module")
def crosscheck(tmp_path_factory):
    out = tmp_path_factory.mktemp("xc")
    assert main(["crosscheck", "--out", str(out)]) == 0
    base = out / "fmus" / "2.0" / "cs" / "linux64" / "flapfsi"
    (version,) = list(base.iterdir())
    return {role: version / model for role, model in (("kinematics", "KinematicsDriver"), ("bet", "BetLoad"),
                                                      ("structure", "ModalStructure"))}


def read_opt(path):
    return {k.strip(): float(v) for k, v in (line.split(",") for line in path.read_text().splitlines())}


@pytest.mark.parametrize("role, model, has_inputs", [("kinematics", "KinematicsDriver", False),
                                                     ("bet", "BetLoad", True),
                                                     ("structure", "ModalStructure", True)])
def test_reference_results_reproduce(crosscheck, role, model, has_inputs):
    folder = crosscheck[role]
    assert folder.parts[-6:-1] == ("2.0", "cs", "linux64", "flapfsi", folder.parts[-2])
    assert {p.name for p in folder.iterdir()} >= {f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt",
                                                 "ReadMe.md"} | ({f"{model}_in.csv"} if has_inputs else set())
    assert (folder / f"{model}_in.csv").exists() == has_inputs
    opt = read_opt(folder / f"{model}_ref.opt")
    assert opt == {"StartTime": 0.0, "StopTime": 0.08, "StepSize": 4e-4, "RelTol": 1e-6}
    ref = read_csv(str(folder / f"{model}_ref.csv"))
    signal = read_csv(str(folder / f"{model}_in.csv")) if has_inputs else None
    res = fmpy.simulate_fmu(str(folder / f"{model}.fmu"), start_time=opt["StartTime"],
                            stop_time=opt["StopTime"], step_size=opt["StepSize"],
                            output_interval=opt["StepSize"], input=signal,
                            output=list(ref.dtype.names[1:]))
    assert res.size == ref.size == 201
    for name in ref.dtype.names:
        np.testing.assert_allclose(res[name], ref[name], rtol=opt["RelTol"], atol=1e-12, err_msg=name)
    assert any(np.abs(ref[n]).max() > 0 for n in ref.dtype.names[1:])


def test_inputs_are_the_upstream_references(crosscheck):
    kin = read_csv(str(crosscheck["kinematics"] / "KinematicsDriver_ref.csv"))
    bet = read_csv(str(crosscheck["bet"] / "BetLoad_ref.csv"))
    structure_in = read_csv(str(crosscheck["structure"] / "ModalStructure_in.csv"))
    np.testing.assert_array_equal(structure_in["Omega[1]"], kin["Omega[1]"])
    np.testing.assert_array_equal(structure_in["Q[2]"], bet["Q[2]"])
