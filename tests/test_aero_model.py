"""The example aerodynamic model (fmus/aero_example.py: the BET with CLmax doubled), added in three
files, runs through every tool that takes the built-in BET: ``run``, ``reference``, ``accuracy``, ``report``
and ``ssp export``, and its loads are the BET's with the coefficient doubled by hand."""
import zipfile

import numpy as np
import pytest

import flapfsi
from flapfsi.cli import main
from flapfsi.fmus.aero_registry import AERO_MODELS
from tests.support import scenario_copy


@pytest.fixture()
def doubled(tmp_path):
    """hover.toml on 3 wingbeats, its aerodynamic FMU the example model."""
    path = scenario_copy(tmp_path, "hover", **{'fmu = "bet"': 'fmu = "bet_doubled_lift"',
                                              "wingbeats = 25": "wingbeats = 3"})
    return flapfsi.load_scenario(path, build_dir=tmp_path / "build")


def test_the_example_model_is_the_bet_with_its_lift_coefficient_doubled_bit_for_bit(doubled, tmp_path):
    """Against the plain BET FMU given CLmax = 2 x 1.68 (an independent route to the same loads)."""
    assert AERO_MODELS["bet_doubled_lift"].coefficients({"CLmax": 1.68}).CLmax == 3.36
    ours = flapfsi.run(doubled, tmp_path / "doubled")
    by_hand = flapfsi.run(_plain_bet(tmp_path, 3.36), tmp_path / "plain")
    for name in ("aero.Q", "aero.F_N", "structure.q", "aero.P_aero"):
        np.testing.assert_array_equal(ours[name], by_hand[name])
    plain = flapfsi.run(_plain_bet(tmp_path, 1.68), tmp_path / "bet")
    assert not np.allclose(ours["aero.Q"], plain["aero.Q"], rtol=1e-3)      # the model is not the BET
    assert ours.summary["fmus"]["aero"]["model"] == "BetLoadDoubledLift"


def _plain_bet(tmp_path, CLmax: float):
    path = scenario_copy(tmp_path, "hover", **{"wingbeats = 25": "wingbeats = 3", "CLmax = 1.68": f"CLmax = {CLmax}"})
    return flapfsi.load_scenario(path, build_dir=tmp_path / "build")


def test_reference_and_accuracy_take_the_example_model(doubled, tmp_path):
    """The monolithic solution evaluates the same model (no FMI): the co-simulated harmonics agree
    with it as the BET's do (docs/accuracy.md: 100 steps a wingbeat, below 1 %)."""
    run = flapfsi.run(doubled, tmp_path / "run")
    reference = flapfsi.reference(doubled, tmp_path / "reference")
    for k in (1, 2):
        ours, theirs = run.harmonic(f"aero.Q[{k}]", 1), reference.harmonic(f"aero.Q[{k}]", 1)
        assert abs(ours - theirs) < 1e-2 * abs(theirs), (k, ours, theirs)
    plain = flapfsi.reference(_plain_bet(tmp_path, 3.36), tmp_path / "plain")
    np.testing.assert_array_equal(reference["aero.Q"], plain["aero.Q"])
    study = flapfsi.accuracy(doubled, steps=(25, 50), input_orders=(2,), out=tmp_path / "accuracy")
    coarse, fine = study.rows
    assert fine["relative"] < coarse["relative"] < 0.1, study.rows           # converges on the model's reference


def test_ssp_export_carries_the_example_models_fmu(doubled, tmp_path):
    out = tmp_path / "doubled.ssp"
    assert main(["--build-dir", str(tmp_path / "build"), "ssp", "export", str(doubled.file), "--out", str(out)]) == 0
    with zipfile.ZipFile(out) as z:
        assert any(n.endswith("BetLoadDoubledLift.fmu") for n in z.namelist()), z.namelist()


def test_a_role_is_declared_by_the_library_or_the_scenario_never_guessed(tmp_path):
    """Issue 48: roles were guessed three ways (outputs, built-in names, literals); the built-in
    FMUs declare theirs, a scenario declares one for an FMU of other origin."""
    from pythonfmu.builder import FmuBuilder

    from flapfsi.orchestrator.scenario import ScenarioError
    from flapfsi.system import roles_of
    from tests.support import TOY_FMUS
    hover = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml")
    assert roles_of(hover) == {"kinematics": "kinematics", "aero": "aero", "structure": "structure"}
    fmu = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_decay.py", dest=tmp_path)
    path = tmp_path / "s.toml"
    path.write_text(f'[fmus.d]\nfmu = "{fmu}"\n[time]\nstop = 0.5\nstep = 0.125\n')
    assert roles_of(flapfsi.load_scenario(path)) == {}                   # a foreign FMU: no role guessed
    path.write_text(path.read_text().replace("[time]", 'role = "structure"\n[time]'))
    assert roles_of(flapfsi.load_scenario(path)) == {"structure": "d"}
    path.write_text(path.read_text().replace('role = "structure"', 'role = "wing"'))
    with pytest.raises(ScenarioError, match=r"\[fmus.d\] role: 'wing': expected one of kinematics, aero, structure"):
        flapfsi.load_scenario(path)


@pytest.mark.slow
def test_the_report_takes_the_example_model(tmp_path):
    """``flapfsi report`` on scenarios whose hover uses the example model: its BET rows and its
    harmonic balance are the example model's, equal to the plain BET given CLmax = 3.36 (by hand)."""
    import json
    import shutil

    from flapfsi.orchestrator.harmonics import as_complex
    from flapfsi.studies.report import analyze
    from tests.support import REPO
    mine = tmp_path / "mine"
    shutil.copytree(REPO / "scenarios", mine, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    for path in mine.glob("*.toml"):       # 3 wingbeats each: what is compared is the model, not the steady state
        path.write_text(path.read_text().replace("wingbeats = 25", "wingbeats = 3"))
    hover = mine / "hover.toml"
    hover.write_text(hover.read_text().replace('fmu = "bet"\n', 'fmu = "bet_doubled_lift"\n'))
    build = tmp_path / "build"
    assert main(["--build-dir", str(build), "report", "--out", str(tmp_path / "rep"), "--scenarios", str(mine)]) == 0
    report = json.loads((tmp_path / "rep" / "report.json").read_text())
    rows = {r["quantity"]: r["ours"] for r in report["rows"]}
    assert "hover: BetLoadDoubledLift; hover_vacuum: BetLoad;" in (tmp_path / "rep" / "report.html").read_text()
    by_hand = _plain_bet(tmp_path, 3.36)
    run = flapfsi.run(by_hand, tmp_path / "plain")
    for k in (1, 2):
        Q = as_complex(run.summary["harmonics"][f"aero.Q[{k}]"])[1]
        assert rows[f"Table 4, BET: |Q_{k}| at w"] == abs(Q)
    bet = flapfsi.run(_plain_bet(tmp_path, 1.68), tmp_path / "bet")
    assert abs(rows["Table 4, BET: |Q_1| at w"] / abs(bet.harmonic("aero.Q[1]", 1)) - 1) > 0.2
    analysis = json.loads((tmp_path / "rep" / "runs" / "hover_analysis.json").read_text())["analysis"]
    ours = analyze(by_hand)
    for mode in ("1", "2"):
        assert analysis["modes"][mode]["harmonic_balance"] == ours["modes"][mode]["harmonic_balance"]


def test_every_aerodynamic_fmu_is_served_by_the_one_aerodynamic_slave(tmp_path):
    """Issue 48: BET, the example model, the table (CFD, frozen runs, UVLM tables) and the spanwise
    BET are models of one protocol served by one slave (fmus/slaves/aero_load.py); the table's FMU
    is declared from its model as the BET's is from its own."""
    import shutil

    from flapfsi.fmus.aero_models import BetModel, TableModel
    from flapfsi.fmus.build import ROLES
    from flapfsi.fmus.slaves.aero_load import AeroLoad
    from flapfsi.library import DEFAULT_WING
    shutil.copy(DEFAULT_WING, tmp_path / "wing.npz")
    aero = {name: role for name, role in ROLES.items() if role.role == "aero"}
    assert set(aero) == {"bet", "bet_spanwise", "table", "bet_doubled_lift"}
    assert all(issubclass(role.slave_class(), AeroLoad) for role in aero.values())
    assert {name: role.slave_class().MODEL for name, role in aero.items()} == {
        "bet": "bet", "bet_spanwise": "bet", "table": "table", "bet_doubled_lift": "bet_doubled_lift"}
    for name, model in (("table", TableModel), ("bet", BetModel)):
        cls = aero[name].slave_class()
        assert cls.description == model.description
        params = [p.name for p in model.fmu_parameters]
        slave = cls(instance_name="a", resources=str(tmp_path))
        declared = [v.name for v in slave.vars.values()]
        inputs = [v.name.split("[")[0] for v in slave.vars.values() if v.causality.name == "input"]
        assert declared[:len(params)] == params and list(dict.fromkeys(inputs)) == list(model.inputs)
        assert ("F_w[1]" in declared) == model.strips and ("F_w" in cls.FEEDTHROUGH) == model.strips
