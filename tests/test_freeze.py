"""``flapfsi table from-run``: a frozen table is what the run computed. Frozen from a forward-flight
run and a two-way run, in both forms, and replayed through the table FMU, its Q is the run's Q;
where the recorded results cannot reproduce the run, the command refuses and writes nothing."""
import json

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.fmus.bet import AeroCoefficients, blade_elements, modal_forces, strip_loads
from flapfsi.orchestrator.recorder import read_results
from tests.support import REPO, scenario_copy

SCEN = REPO / "scenarios"
SHORT = {"wingbeats = 25": "wingbeats = 3"}


def run(build, scenario, out):
    assert main(["--build-dir", str(build), "run", str(scenario), "--out", str(out)]) == 0
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def runs(hawkmoth_fmus, tmp_path_factory):
    """Three wingbeats of forward flight and of implicit two-way hover (recording the BET's
    inputs, as the shipped scenario does)."""
    build = hawkmoth_fmus["bet"].parent
    tmp = tmp_path_factory.mktemp("freeze")
    out = {}
    for name in ("forward_flight", "hover_bilateral"):
        out[name] = tmp / name
        run(build, scenario_copy(tmp, name, **SHORT), out[name])
    return out


def replay_scenario(tmp_path, table):
    text = (SCEN / "hover_cfd_table.toml").read_text().replace("tables/paper_table4_cfd.csv", str(table))
    path = tmp_path / "replay.toml"
    path.write_text(text.replace("wings/", str(SCEN / "wings") + "/").replace("wingbeats = 25", "wingbeats = 3"))
    return path


def last_wingbeat_Q(folder):
    """The rows a table is frozen from: the last wingbeat's 100 steps (its start is the end of
    the wingbeat before, which a run not yet periodic does not repeat)."""
    names, data = read_results(folder)
    rows = slice(data.shape[0] - 100, data.shape[0])
    return data[rows, 0], np.column_stack([data[rows, names.index(f"aero.Q[{k}]")] for k in (1, 2)])


@pytest.mark.parametrize("name", ["forward_flight", "hover_bilateral"])
@pytest.mark.parametrize("form", ["modal", "distributed"])
def test_a_frozen_run_replays_its_own_modal_forces(runs, hawkmoth_fmus, tmp_path, name, form):
    build = hawkmoth_fmus["bet"].parent
    table = tmp_path / f"{form}.csv"
    assert main(["--build-dir", str(build), "table", "from-run", str(runs[name]), "--form", form,
                 "--out", str(table)]) == 0
    run(build, replay_scenario(tmp_path, table), tmp_path / "replay")
    t_run, Q_run = last_wingbeat_Q(runs[name])
    t_rep, Q_rep = last_wingbeat_Q(tmp_path / "replay")
    assert np.array_equal(t_run, t_rep)
    scale = np.abs(Q_run).max(axis=0)
    assert np.all(np.abs(Q_rep - Q_run) <= 1e-9 * scale), np.abs(Q_rep - Q_run).max(axis=0) / scale


def test_forward_flight_is_frozen_with_its_air_speed_not_as_hover(runs, hawkmoth_fmus, tmp_path):
    """The observed bug: the distributed table of a forward-flight run held the hover loads
    (|Q_1| at w 4.97 instead of 4.30, Q_2 at 2w 0 instead of 0.31)."""
    table = tmp_path / "ff.csv"
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "table", "from-run", str(runs["forward_flight"]),
                 "--form", "distributed", "--out", str(table)]) == 0
    summary = run(hawkmoth_fmus["bet"].parent, replay_scenario(tmp_path, table), tmp_path / "replay")
    frozen = json.loads((runs["forward_flight"] / "summary.json").read_text())["harmonics"]["aero.Q[1]"]["orders"]["1"]
    replayed = summary["harmonics"]["aero.Q[1]"]["orders"]["1"]
    assert replayed["magnitude"] == pytest.approx(frozen["magnitude"], rel=1e-9)
    assert abs(replayed["magnitude"] - 4.97) > 0.3


def test_the_chordwise_point_loads_are_the_bets_own_projection(hawkmoth_wing):
    """Eq. 16 of the strips' point loads along their chords, with the wing's interpolation of the
    modes, is the BET's Q (its chordwise polynomial); their resultant and centre are the strip's."""
    el = blade_elements(hawkmoth_wing, 20)
    for Omega, dOmega in (([300.0, 10.0, -200.0], [1e4, 2e3, -3e3]), ([0.0, 40.0, 0.0], [5e3, 0.0, 1e3])):
        loads = strip_loads(el, AeroCoefficients(), Omega, dOmega)
        Q, F_N = modal_forces(el, loads)
        x, y, F = el.chordwise_point_loads(loads)
        np.testing.assert_allclose(hawkmoth_wing.modal_forces_at(x.ravel(), y.ravel(), F.ravel()), Q,
                                   rtol=1e-12, atol=1e-12 * np.abs(Q).max())
        np.testing.assert_allclose(F.sum(axis=1), loads.dF_N + loads.dF_AM, rtol=1e-12, atol=1e-18)
        point = (F * x).sum(axis=1) / F.sum(axis=1)
        np.testing.assert_allclose(point, loads.x_cp, rtol=0, atol=1e-12 * hawkmoth_wing.span)


def test_an_implicit_run_without_the_bets_inputs_is_refused(hawkmoth_fmus, tmp_path, capsys):
    build = hawkmoth_fmus["bet"].parent
    scenario = scenario_copy(tmp_path, "hover_bilateral", **SHORT, **{
        'record = ["kinematics", "aero", "structure", "aero.q", "aero.dq", "aero.ddq"]':
        'record = ["kinematics", "aero", "structure"]'})
    run(build, scenario, tmp_path / "run")
    table = tmp_path / "t.csv"
    assert main(["--build-dir", str(build), "table", "from-run", str(tmp_path / "run"), "--form", "distributed",
                 "--out", str(table)]) == 2
    err = capsys.readouterr().err
    assert "aero.q[1]" in err and "implicit loop" in err and "record aero.q" in err
    assert not table.exists() and not list(tmp_path.glob("t.csv*"))
    assert main(["--build-dir", str(build), "table", "from-run", str(tmp_path / "run"), "--form", "modal",
                 "--out", str(table)]) == 0


def test_a_run_whose_results_its_scenario_no_longer_gives_is_refused(hawkmoth_fmus, tmp_path, capsys):
    """The run's modal forces edited after the run (1 % more): the loads recomputed from its
    scenario are not the run's, and the command says so instead of writing another run's table.
    A change to the scenario file since does not matter: the run keeps the tables it ran."""
    build = hawkmoth_fmus["bet"].parent
    scenario = scenario_copy(tmp_path, "forward_flight", **SHORT)
    run(build, scenario, tmp_path / "run")
    scenario.write_text(scenario.read_text().replace("rho = 1.2", "rho = 0.6"))
    table = tmp_path / "t.csv"
    assert main(["--build-dir", str(build), "table", "from-run", str(tmp_path / "run"), "--form", "distributed",
                 "--out", str(table)]) == 0
    table.unlink()
    results = tmp_path / "run" / "results.csv"
    names = results.read_text().splitlines()[0].split(",")
    data = np.loadtxt(results, delimiter=",", skiprows=1)
    data[:, names.index("aero.Q[1]")] *= 1.01
    np.savetxt(results, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    assert main(["--build-dir", str(build), "table", "from-run", str(tmp_path / "run"), "--form", "distributed",
                 "--out", str(table)]) == 2
    assert "differ from the run's" in capsys.readouterr().err
    assert not table.exists() and not list(tmp_path.glob("t.csv*"))
