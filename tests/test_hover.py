"""The hover scenarios end to end, checked against the monolithic solution of the same equations."""
import json

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.fmus.bet import AeroCoefficients
from flapfsi.fmus.kinematics import HarmonicKinematics
from flapfsi.orchestrator.harmonics import harmonics
from flapfsi.studies.monolithic import solve_one_way
from tests.support import REPO


@pytest.fixture(scope="module")
def hover_runs(tmp_path_factory, hawkmoth_fmus):
    build = hawkmoth_fmus["bet"].parent
    out = {}
    for name in ("hover", "hover_vacuum"):
        run = tmp_path_factory.mktemp(name)
        assert main(["--build-dir", str(build), "run", str(REPO / "scenarios" / f"{name}.toml"),
                     "--out", str(run)]) == 0
        out[name] = run
    return out


@pytest.mark.parametrize("name, rho", [("hover", 1.2), ("hover_vacuum", 0.0)])
def test_hover_matches_monolithic_solution(hover_runs, hawkmoth_wing, name, rho):
    summary = json.loads((hover_runs[name] / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["time"]["steps"] == 2500
    assert summary["period"] == pytest.approx(0.04)
    t = 4e-4 * np.arange(2501)
    ref = solve_one_way(hawkmoth_wing, HarmonicKinematics(), AeroCoefficients(rho=rho), t,
                        zeta=[0.05, 0.05])
    for var, key in (("q", "structure.q"), ("Q_inertial", "structure.Q_inertial"), ("Q", "aero.Q")):
        # The structure integrates the BET's step means: q within 0.5 % and 0.01 rad in air too
        # (0.017 %, 9e-5 rad measured; docs/accuracy.md). Q, F_N are the samples, as in the reference.
        rel, phase = 5e-3, 0.01
        for k in range(2):
            h_ref = harmonics(t, ref[var][:, k], 0.04)
            h = summary["harmonics"][f"{key}[{k + 1}]"]
            for n in ("1", "3"):
                m_ref, m = h_ref["orders"][n]["magnitude"], h["orders"][n]["magnitude"]
                if var == "Q" and rho == 0.0:
                    assert m == 0.0
                    continue
                assert m == pytest.approx(m_ref, rel=rel), (key, k, n)
                dphase = np.angle(np.exp(1j * (h["orders"][n]["phase"] - h_ref["orders"][n]["phase"])))
                assert abs(dphase) < phase, (key, k, n)


def test_results_file_layout(hover_runs):
    lines = (hover_runs["hover"] / "results.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "time" and len(lines) == 2502
    for col in ("kinematics.Omega[1]", "kinematics.alpha", "aero.Q[2]", "aero.F_N", "structure.q[1]",
                "structure.ddq[2]", "structure.Q_inertial[1]"):
        assert col in header
    data = np.loadtxt(hover_runs["hover"] / "results.csv", delimiter=",", skiprows=1)
    assert data[-1, 0] == pytest.approx(1.0) and np.isfinite(data).all()


def test_air_and_vacuum_differ_as_in_the_paper(hover_runs):
    """Sec. 3.4: in air the torsion mode responds mainly at 3w (Q_2's 3w harmonic near f_2 = 75 Hz);
    in vacuum only the inertial-elastic forcing remains."""
    air = json.loads((hover_runs["hover"] / "summary.json").read_text())["harmonics"]
    vac = json.loads((hover_runs["hover_vacuum"] / "summary.json").read_text())["harmonics"]
    q2_air, q2_vac = air["structure.q[2]"]["orders"], vac["structure.q[2]"]["orders"]
    assert q2_air["3"]["magnitude"] > q2_air["1"]["magnitude"]
    assert q2_vac["1"]["magnitude"] > q2_vac["3"]["magnitude"]
    # the inertial forces do not depend on the air
    for n in ("1", "3"):
        assert (air["structure.Q_inertial[1]"]["orders"][n]["magnitude"]
                == pytest.approx(vac["structure.Q_inertial[1]"]["orders"][n]["magnitude"], rel=1e-12))


def test_run_prints_the_summary_table(hover_runs, hawkmoth_fmus, capsys, tmp_path):
    build = hawkmoth_fmus["bet"].parent
    assert main(["--build-dir", str(build), "run", str(REPO / "scenarios" / "hover.toml"),
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for text in ("wall time", "|X1|", "phase 3", "aero.Q[1]", "structure.Q_inertial[2]", "structure.q[2]"):
        assert text in out


def test_wing_override_and_build_command(tmp_path, hawkmoth_wing, hawkmoth_fmus, capsys):
    """``flapfsi build --wing`` and ``flapfsi run --wing``: the FMUs carry the other wing."""
    stiffer = tmp_path / "stiffer.npz"
    arrays = {k: getattr(hawkmoth_wing, k) for k in ("planform_y", "planform_x_le", "planform_x_te",
                                                     "x", "y", "dm", "phi", "zeta")}
    np.savez(stiffer, f_n=np.array([90.0, 120.0]), **arrays)
    assert main(["build", "--wing", str(stiffer), "--out", str(tmp_path / "fmus")]) == 0
    assert {p.name for p in (tmp_path / "fmus").glob("*.fmu")} == {
        "KinematicsDriver.fmu", "BetLoad.fmu", "BetLoadSpanwise.fmu", "ModalStructure.fmu", "TableLoad.fmu",
        "BetLoadDoubledLift.fmu"}
    assert main(["--build-dir", str(tmp_path / "fmus"), "run", str(REPO / "scenarios" / "hover.toml"),
                 "--wing", str(stiffer), "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert str(tmp_path / "fmus") in summary["fmus"]["structure"]["file"]
    t = 4e-4 * np.arange(2501)
    from flapfsi.fmus.wing import WingModel
    ref = solve_one_way(WingModel.load(stiffer), HarmonicKinematics(), AeroCoefficients(), t)
    m_ref = harmonics(t, ref["q"][:, 0], 0.04)["orders"]["1"]["magnitude"]
    assert summary["harmonics"]["structure.q[1]"]["orders"]["1"]["magnitude"] == pytest.approx(m_ref, rel=5e-3)


def test_bad_wing_file_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, planform_y=np.array([0.0, 0.05]))
    assert main(["run", str(REPO / "scenarios" / "hover.toml"), "--wing", str(bad),
                 "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "[wing] file" in err and "phi: missing" in err and "Traceback" not in err


def test_a_wing_archive_of_a_zip_version_no_reader_has_is_refused(tmp_path, capsys):
    """A wing file whose central directory asks for zip 6.4 (found by the fuzzed wing bytes of
    tests/test_bad_values.py) ended in 'flapfsi: internal error' (NotImplementedError)."""
    import struct
    import zipfile
    bad = tmp_path / "v64.npz"
    data = bytearray((REPO / "scenarios" / "wings" / "hawkmoth.npz").read_bytes())
    with zipfile.ZipFile(REPO / "scenarios" / "wings" / "hawkmoth.npz") as z:
        struct.pack_into("<H", data, z.start_dir + 6, 64)        # the first entry's version needed to extract
    bad.write_bytes(bytes(data))
    assert main(["run", str(REPO / "scenarios" / "hover.toml"), "--wing", str(bad),
                 "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: not a readable .npz archive (zip file version 6.4)" in err and "internal error" not in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("old, new, message", [
    ("rho = 1.2", "rho = -1.0", "rho = -1.0 kg/m3: outside 0 .. 2000 kg/m3"),
    ("n_strips = 20", "n_strips = 0", "n_strips = 0: outside 1 .. 2000"),
    ("zeta = 0.05", "zeta = [0.05, -0.1]", "zeta[2] = -0.1: outside 0 .. 10"),
    ("f = 25.0", "f = -25.0", "f = -25.0 Hz: outside 0.01 .. 1000 Hz"),
])
def test_bad_fmu_parameters_stop_the_run_cleanly(tmp_path, hawkmoth_fmus, capsys, old, new, message):
    text = (REPO / "scenarios" / "hover.toml").read_text()
    assert old in text
    text = text.replace(old, new).replace("wings/", str(REPO / "scenarios" / "wings") + "/")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code = main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "run", str(path),
                 "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code in (1, 2) and message in err and "Traceback" not in err
