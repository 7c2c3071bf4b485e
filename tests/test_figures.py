"""flapfsi plot: the paper's figures of real runs, their plotted numbers checked against the results."""
import json

import numpy as np

from flapfsi.cli import main
from flapfsi.figures import read_table
from flapfsi.orchestrator.recorder import read_results
from tests.support import scenario_copy

SHORT = {"wingbeats = 25": "wingbeats = 3"}


def runs(tmp_path, hawkmoth_fmus):
    build = str(hawkmoth_fmus["bet"].parent)
    out = []
    for name in ("hover", "hover_vacuum"):
        path = scenario_copy(tmp_path, name, **SHORT)
        assert main(["--build-dir", build, "run", str(path), "--out", str(tmp_path / name)]) == 0
        out.append(tmp_path / name)
    return build, out


def last_wingbeat(folder, column):
    names, data = read_results(folder)
    t = data[:, 0]
    rows = t >= t[-1] - 0.04 - 1e-12
    return (t[rows] - (t[-1] - 0.04)) / 0.04, data[rows, names.index(column)]


def test_the_figures_hold_the_runs_numbers(tmp_path, hawkmoth_fmus, capsys):
    build, (air, vacuum) = runs(tmp_path, hawkmoth_fmus)
    assert main(["--build-dir", build, "plot", str(air), str(vacuum), "--out", str(tmp_path / "fig"), "--svg"]) == 0
    printed = capsys.readouterr().out
    for name in ("normal_force", "modal_forces", "force_balance", "responses", "harmonics"):
        for ext in ("png", "svg", "csv"):
            path = tmp_path / "fig" / f"{name}.{ext}"
            assert path.stat().st_size > 0 and str(path) in printed, path
    air_label, vac_label = "hover in air (BET)", "hover in vacuum"
    forces = read_table(tmp_path / "fig" / "modal_forces.csv")
    s, Q2 = last_wingbeat(air, "aero.Q[2]")
    assert s.size == 101
    np.testing.assert_array_equal(forces[f"{air_label}: aero.Q[2]"], Q2)
    t_over_T = forces[f"{air_label}: t/T [aero.Q[2]]"]
    assert (t_over_T[0], t_over_T[-1]) == (0.0, 1.0)
    np.testing.assert_allclose(t_over_T, s, atol=1e-12)
    # no air, no aerodynamic force: vacuum has no Q or F_N line (not a flat zero drawn as a result)
    assert not any(name.startswith(vac_label) for name in forces)
    assert not any(name.startswith(vac_label) for name in read_table(tmp_path / "fig" / "normal_force.csv"))
    assert f"{air_label}: aero.Q[1]" in forces
    balance = read_table(tmp_path / "fig" / "force_balance.csv")
    np.testing.assert_array_equal(balance[f"{vac_label}: structure.Q_inertial[1]"],
                                  last_wingbeat(vacuum, "structure.Q_inertial[1]")[1])
    normal = read_table(tmp_path / "fig" / "normal_force.csv")
    np.testing.assert_array_equal(normal[f"{air_label}: aero.F_N"], last_wingbeat(air, "aero.F_N")[1])
    resp = read_table(tmp_path / "fig" / "responses.csv")
    for k in (1, 2):                         # normalised by the first run's largest |q_k|
        q_air, q_vac = last_wingbeat(air, f"structure.q[{k}]")[1], last_wingbeat(vacuum, f"structure.q[{k}]")[1]
        np.testing.assert_allclose(resp[f"{air_label}: structure.q[{k}]"], q_air / np.abs(q_air).max(), rtol=1e-15)
        np.testing.assert_allclose(resp[f"{vac_label}: structure.q[{k}]"], q_vac / np.abs(q_air).max(), rtol=1e-15)
    assert np.abs(resp[f"{air_label}: structure.q[1]"]).max() == 1.0
    harm = read_table(tmp_path / "fig" / "harmonics.csv")
    summary = json.loads((air / "summary.json").read_text())["harmonics"]
    expected = [summary[f"structure.q[{k}]"]["orders"][n]["magnitude"] for k in (1, 2) for n in ("1", "3")]
    np.testing.assert_array_equal(harm[f"{air_label}: |X_n|"], expected)


def test_a_folder_that_is_no_run_is_refused(tmp_path, hawkmoth_fmus, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["plot", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "empty") in err and "no summary.json: not a run folder" in err
