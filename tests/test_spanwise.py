"""The spanwise load (paper Fig. 8): the spanwise BET FMU's per-strip outputs by hand, its force
centre r_F, the same Q as the plain BET, and flapfsi plot --spanwise."""
import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.figures import read_table
from flapfsi.fmus.bet import blade_elements, spanwise_force_centre
from flapfsi.fmus.wing import WingModel
from flapfsi.orchestrator.recorder import read_results
from tests.support import REPO, hand_strip, scenario_copy

ONE = {"wingbeats = 25": "wingbeats = 1"}


def test_the_force_centre_of_two_strips_by_hand():
    # |dF| weights: (0.01*1 + 0.03*3 + 0.01*2 + 0.03*2) / (1 + 3 + 2 + 2)
    assert spanwise_force_centre([0.01, 0.03], [[1.0, 3.0], [-2.0, -2.0]]) == pytest.approx(0.0225, rel=1e-15)
    assert spanwise_force_centre([0.01, 0.03], [0.0, 0.0]) is None         # no force: no centre


@pytest.fixture(scope="module")
def spanwise_run(hawkmoth_fmus, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("spanwise")
    build = str(hawkmoth_fmus["bet"].parent)
    for name in ("hover_spanwise", "hover"):
        assert main(["--build-dir", build, "run", str(scenario_copy(tmp, name, **ONE)), "--out", str(tmp / name)]) == 0
    return build, tmp


def test_strips_by_hand_and_the_force_centre(spanwise_run):
    _, tmp = spanwise_run
    names, data = read_results(tmp / "hover_spanwise")
    col = lambda n: data[:, names.index(n)]                                           # noqa: E731
    el = blade_elements(WingModel.load(REPO / "scenarios" / "wings" / "hawkmoth.npz"), 20)
    for row in (13, 60):                                                 # mid-downstroke, upstroke
        Omega = [col(f"kinematics.Omega[{i}]")[row] for i in (1, 2, 3)]
        dOmega = [col(f"kinematics.dOmega[{i}]")[row] for i in (1, 2, 3)]
        for i in (0, 19):
            hand = hand_strip(el.r[i], el.dr, el.x_le[i], el.x_te[i], Omega, dOmega)
            assert col(f"aero.dF_N[{i + 1}]")[row] == pytest.approx(hand["dFN"], rel=1e-12)
            assert col(f"aero.x_cp[{i + 1}]")[row] == pytest.approx(hand["x_cp"], rel=1e-12)
            assert col(f"aero.r[{i + 1}]")[row] == pytest.approx(el.r[i], rel=1e-15)
    dF = np.column_stack([col(f"aero.dF_N[{i}]") for i in range(1, 21)])
    r = np.column_stack([col(f"aero.r[{i}]") for i in range(1, 21)])[0]
    moving = np.abs(dF).sum(axis=1) > 0
    np.testing.assert_allclose(col("aero.r_F")[moving], (np.abs(dF[moving]) @ r) / np.abs(dF[moving]).sum(axis=1),
                               rtol=1e-12)
    # BET's quasi-steady dF_N scales as r^2 c(r) at every instant: its force centre does not move
    assert np.ptp(col("aero.r_F")[moving]) < 1e-12 * col("aero.r_F").max()


def test_the_spanwise_bet_is_the_bet(spanwise_run):
    _, tmp = spanwise_run
    a_names, a = read_results(tmp / "hover_spanwise")
    b_names, b = read_results(tmp / "hover")
    for name in ("aero.Q[1]", "aero.Q[2]", "aero.Q_mean[2]", "aero.F_N", "structure.q[1]", "structure.q[2]"):
        np.testing.assert_array_equal(a[:, a_names.index(name)], b[:, b_names.index(name)], err_msg=name)


def test_plot_spanwise(spanwise_run, capsys):
    build, tmp = spanwise_run
    assert main(["--build-dir", build, "plot", "--spanwise", str(tmp / "hover_spanwise"), "--out", str(tmp / "f")]) == 0
    assert (tmp / "f" / "spanwise.png").stat().st_size > 0
    table = read_table(tmp / "f" / "spanwise.csv")
    names, data = read_results(tmp / "hover_spanwise")
    last = data[-101:]
    dF = last[:, [names.index(f"aero.dF_N[{i}]") for i in range(1, 21)]]
    np.testing.assert_array_equal(table["r [m]"], last[-1, [names.index(f"aero.r[{i}]") for i in range(1, 21)]])
    np.testing.assert_array_equal(table["dF_N [N] at t/T = 0.2500"], dF[25])
    assert table["r_F [m] (time-averaged)"][0] == pytest.approx(spanwise_force_centre(table["r [m]"], dF), rel=1e-14)
    assert main(["--build-dir", build, "plot", "--spanwise", str(tmp / "hover"), "--out", str(tmp / "g")]) == 2
    assert "no spanwise load recorded" in capsys.readouterr().err


def test_another_strip_count_is_refused(tmp_path, hawkmoth_fmus, capsys):
    path = scenario_copy(tmp_path, "hover_spanwise", **ONE, **{"n_strips = 20": "n_strips = 12"})
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "run", str(path), "--out", str(tmp_path / "r")]) != 0
    assert "this FMU outputs the spanwise load of exactly 20 strips" in capsys.readouterr().err
