"""flapfsi wing build/show/check/import/plot, and wing files of any mode count through a scenario."""
import json
import math

import fmpy
import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.fmus.bet import blade_elements
from flapfsi.fmus.kinematics import HarmonicKinematics
from flapfsi.fmus.wing import WingModel
from tests.support import REPO, hand_strip, linear_modes, plate_wing


def write_csv(path, wing, length=1e3, mass=1e6, mode_scale=(1.0, 1.0), header_lines=("# f_n: 59, 75",)):
    cols = ",".join(["x", "y", "dm"] + [f"phi_{k + 1}" for k in range(wing.n_modes)])
    rows = [cols]
    for x, y, dm, phi in zip(wing.x, wing.y, wing.dm, wing.phi):
        scaled = [p / math.sqrt(mass) * s for p, s in zip(phi, mode_scale)]
        rows.append(",".join(f"{v:.17g}" for v in [x * length, y * length, dm * mass] + scaled))
    path.write_text("\n".join(list(header_lines) + rows) + "\n")


def test_import_from_an_fe_export_in_mm_and_mg(tmp_path, hawkmoth_wing, capsys):
    csv = tmp_path / "abaqus.csv"
    write_csv(csv, hawkmoth_wing, mode_scale=(3.0, -0.2))          # not mass-normalised
    out = tmp_path / "imported.npz"
    assert main(["wing", "import", str(csv), "--out", str(out), "--length-unit", "mm",
                 "--mass-unit", "mg"]) == 2
    assert "not mass-normalised" in capsys.readouterr().err
    assert main(["wing", "import", str(csv), "--out", str(out), "--length-unit", "mm",
                 "--mass-unit", "mg", "--normalise", "--zeta", "0.03"]) == 0
    w = WingModel.load(out)
    np.testing.assert_allclose(w.x, hawkmoth_wing.x, rtol=1e-12)
    np.testing.assert_allclose(w.dm, hawkmoth_wing.dm, rtol=1e-12)
    np.testing.assert_allclose(w.phi * [1, -1], hawkmoth_wing.phi, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(w.f_n, [59, 75])
    np.testing.assert_allclose(w.zeta, [0.03, 0.03])
    assert w.area == pytest.approx(hawkmoth_wing.area, rel=5e-3)
    assert w.span == pytest.approx(hawkmoth_wing.span, rel=1e-12)


@pytest.mark.parametrize("lines, message", [
    (["x,y,phi_1", "0,0,1"], "missing column(s) dm"),
    (["x,y,dm,phi_1", "0,0,1e-6,oops"], "row 3: the value is not a number"),
    (["x,y,dm,phi_1", "0,0,1e-6"], "row 3: 3 values, the header has 4"),
])
def test_bad_csv_is_refused(tmp_path, capsys, lines, message):
    csv = tmp_path / "bad.csv"
    csv.write_text("\n".join(["# f_n: 59"] + lines) + "\n")
    assert main(["wing", "import", str(csv), "--out", str(tmp_path / "w.npz")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(csv) in err and "Traceback" not in err


def test_check_show_plot(tmp_path, hawkmoth_wing, capsys):
    assert main(["wing", "check", str(REPO / "scenarios" / "wings" / "hawkmoth.npz")]) == 0
    assert "ok (352 nodes, 2 modes" in capsys.readouterr().out
    arrays = {k: getattr(hawkmoth_wing, k) for k in ("planform_y", "planform_x_le", "planform_x_te",
                                                     "x", "y", "phi", "f_n", "zeta")}
    np.savez(tmp_path / "mg.npz", dm=hawkmoth_wing.dm * 1e6, **arrays)     # masses in mg by mistake
    assert main(["wing", "check", str(tmp_path / "mg.npz")]) == 1
    assert "phi: not mass-normalised" in capsys.readouterr().err
    lengths = {k: v * 1e3 for k, v in arrays.items() if k in ("planform_y", "planform_x_le", "planform_x_te", "x", "y")}
    np.savez(tmp_path / "mm.npz", dm=hawkmoth_wing.dm, **{**arrays, **lengths})   # lengths in mm
    assert main(["wing", "check", str(tmp_path / "mm.npz")]) == 1
    assert "planform_y: span 54 m; wing files are in metres" in capsys.readouterr().err
    keep = {k: v for k, v in arrays.items() if k != "x"}
    np.savez(tmp_path / "far.npz", dm=hawkmoth_wing.dm, x=np.where(hawkmoth_wing.y > 0.04, 0.0, hawkmoth_wing.x), **keep)
    assert main(["wing", "check", str(tmp_path / "far.npz")]) == 1
    err = capsys.readouterr().err
    assert "x, y: 11 nodes share the position (0, 0.0400645) m" in err
    outer = hawkmoth_wing.y < 0.7 * hawkmoth_wing.span          # drop the outer third of the nodes
    sub = {k: (v[outer] if k in ("x", "y") else v) for k, v in arrays.items() if k != "phi"}
    phi = hawkmoth_wing.phi[outer]
    dm = hawkmoth_wing.dm[outer]
    from flapfsi.wings.hawkmoth import mass_normalise
    np.savez(tmp_path / "short.npz", **{**sub, "phi": mass_normalise(phi, dm), "dm": dm})
    assert main(["wing", "check", str(tmp_path / "short.npz")]) == 1
    err = capsys.readouterr().err
    assert "the nodes do not cover the planform: the nearest node to the leading edge at (0, 0.054) m is 0.0174 m away" in err

    assert main(["wing", "show", str(REPO / "scenarios" / "wings" / "hawkmoth.npz")]) == 0
    out = capsys.readouterr().out
    assert "(-0.57, -2.00)" in out and "(-0.42, -0.06)" in out and "I_0" in out and "mass 47 mg" in out

    png = tmp_path / "wing.png"
    assert main(["wing", "plot", str(REPO / "scenarios" / "wings" / "hawkmoth.npz"), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000


def test_wing_build_command(tmp_path, capsys):
    out = tmp_path / "h3.npz"
    assert main(["wing", "build", "--modes", "3", "--mesh", "16x5", "--out", str(out)]) == 0
    w = WingModel.load(out)
    assert w.n_modes == 3 and list(w.f_n[:2]) == [59.0, 75.0]
    with pytest.raises(SystemExit) as exc:
        main(["wing", "build", "--mesh", "0x5", "--out", str(out)])
    assert exc.value.code == 2 and "expected SPANxCHORD cells" in capsys.readouterr().err


def test_analytic_wing_through_a_scenario(tmp_path, hawkmoth_fmus):
    """A wing file written by hand with linear (hence exactly interpolated) modes gives, through
    the hover scenario, the Q_k of strips computed by hand."""
    wing = plate_wing(0.0, 0.05, [0.0, 0.002], [0.02, 0.01],
                      [lambda x, y: y, lambda x, y: x - 0.3 * y, lambda x, y: 1.0 + 0 * x + 3 * y],
                      f_n=[50.0, 70.0, 90.0])
    path = tmp_path / "analytic.npz"
    wing.save(path)
    assert main(["--build-dir", str(tmp_path / "fmus"), "run", str(REPO / "scenarios" / "hover.toml"),
                 "--wing", str(path), "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    md = fmpy.read_model_description(summary["fmus"]["structure"]["file"])
    names = {v.name for v in md.modelVariables}
    assert {"Q[3]", "q[3]", "dq[3]", "ddq[3]", "Q_inertial[3]", "zeta[3]"} <= names and "q[4]" not in names
    data = np.genfromtxt(tmp_path / "run" / "results.csv", delimiter=",", names=True)
    header = (tmp_path / "run" / "results.csv").read_text().splitlines()[0].split(",")
    phi = linear_modes(wing)
    el = blade_elements(wing, 20)
    kin = HarmonicKinematics()
    for row in data[::173]:
        _, Omega, dOmega = kin.state(row[0])
        Q = np.zeros(3)
        for r, x_le, x_te in zip(el.r, el.x_le, el.x_te):
            h = hand_strip(r, el.dr, x_le, x_te, Omega, dOmega)
            Q += (h["dFN"] + h["dFAM"]) * (phi[:, 0] + phi[:, 1] * h["x_cp"] + phi[:, 2] * r)
        got = np.array([row[header.index(f"aero.Q[{k}]")] for k in (1, 2, 3)])
        np.testing.assert_allclose(got, Q, rtol=1e-8, atol=1e-10 * np.abs(Q).max())


def test_import_with_probes_and_show_them(tmp_path, hawkmoth_wing, capsys):
    """Issue 26: probes given with --probes (in the nodes' unit) go into the wing file, wing show
    lists them, and a probe off the planform is refused by name."""
    csv = tmp_path / "fe.csv"
    write_csv(csv, hawkmoth_wing)
    probes = tmp_path / "probes.csv"
    probes.write_text("name,x,y\ntip leading edge,0.5,52\nmid-span trailing edge,10,27\n")
    out = tmp_path / "w.npz"
    assert main(["wing", "import", str(csv), "--out", str(out), "--length-unit", "mm", "--mass-unit", "mg",
                 "--probes", str(probes)]) == 0
    w = WingModel.load(out)
    names, x, y = w.probes()
    assert names == ("tip leading edge", "mid-span trailing edge")
    np.testing.assert_allclose(x, [0.0005, 0.010], rtol=1e-12)
    np.testing.assert_allclose(y, [0.052, 0.027], rtol=1e-12)
    capsys.readouterr()
    assert main(["wing", "show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "W[1] tip leading edge: x = 0.5 mm, y = 52 mm" in shown and "W[2] mid-span trailing edge" in shown
    probes.write_text("name,x,y\noff the wing,40,20\n")
    assert main(["wing", "import", str(csv), "--out", str(tmp_path / "bad.npz"), "--length-unit", "mm",
                 "--mass-unit", "mg", "--probes", str(probes)]) == 2
    assert "probe 1 at (0.04, 0.02) m is off the planform" in capsys.readouterr().err


def test_the_scenarios_wing_is_checked_again_when_its_file_changes(tmp_path, monkeypatch):
    """A sweep loads each case's scenario, whose [wing] check read and validated the wing file
    every time (3.4 ms a case). The check is kept while the file keeps its modification time and
    size: a file replaced by a broken one is refused at once, and a missing one named."""
    import os

    from flapfsi.library import DEFAULT_WING, FlapFsiLibrary

    loads = []
    real_load = WingModel.load.__func__
    monkeypatch.setattr(WingModel, "load", classmethod(lambda cls, path: loads.append(path) or real_load(cls, path)))
    library = FlapFsiLibrary(tmp_path / "build")
    wing = tmp_path / "wing.npz"
    wing.write_bytes(DEFAULT_WING.read_bytes())
    assert library.check_section({"file": "wing.npz"}, tmp_path) == []
    assert library.check_section({"file": "wing.npz"}, tmp_path) == [] and len(loads) == 1
    stat = wing.stat()
    wing.write_bytes(b"not a wing" + bytes(100))
    os.utime(wing, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))
    (key, message), = library.check_section({"file": "wing.npz"}, tmp_path)
    assert key == "file" and "not a readable .npz archive" in message
    wing.unlink()
    (key, message), = library.check_section({"file": "wing.npz"}, tmp_path)
    assert key == "file" and "file not found" in message


def test_a_cached_build_is_found_without_reading_the_default_table(tmp_path, hawkmoth_fmus, monkeypatch):
    """The library's on-demand build for a wing other than build/fmus's (every scenario of a
    user's own wing, every case of a sweep over one) read the paper's table and the wing to
    choose the table FMU's default table on every look-up, found build or not (2.5 ms a
    scenario). Only a build needs it."""
    import shutil

    import flapfsi.library
    from flapfsi.fmus.build import build_key
    from flapfsi.library import DEFAULT_WING, FlapFsiLibrary

    library = FlapFsiLibrary(tmp_path / "build")
    cache = tmp_path / "build" / "cache" / build_key(DEFAULT_WING)
    shutil.copytree(hawkmoth_fmus["bet"].parent, cache)
    read = []
    monkeypatch.setattr(flapfsi.library, "default_table", lambda wing: read.append(wing))
    found = library.resolve({}, tmp_path, {"bet", "structure"})
    assert found == {"bet": cache / hawkmoth_fmus["bet"].name, "structure": cache / hawkmoth_fmus["structure"].name}
    assert read == []
