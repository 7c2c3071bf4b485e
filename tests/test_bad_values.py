"""Every bad value refused, every unstable run stopped: the cases of issue 12, one by one, and fuzzing."""
import json
import math
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flapfsi.cli import main
from flapfsi.orchestrator.recorder import read_results
from tests.support import REPO, logging_slave, plate_wing

SCEN = REPO / "scenarios"


def hover_text(wingbeats=25):
    text = (SCEN / "hover.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    return text.replace("wingbeats = 25", f"wingbeats = {wingbeats}")


def edited(tmp_path, *pairs, wingbeats=3, name="bad.toml") -> Path:
    text = hover_text(wingbeats)
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return path


def run_cli(build, capsys, *args):
    code = main(["--build-dir", str(build), *map(str, args)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out
    return code, out, err


@pytest.fixture(scope="module")
def build(hawkmoth_fmus):
    return hawkmoth_fmus["bet"].parent


SCENARIO_CASES = [
    # (what is changed, key named in the message, words of the message)
    (("steps_per_wingbeat = 100", "steps_per_wingbeat = 3"), "[output] orders", "harmonic 3 needs more than 6 samples"),
    (("steps_per_wingbeat = 100", "steps_per_wingbeat = 2"), "[output] orders", "harmonic 3 needs more than 6 samples"),
    (('flap_frequency = "kinematics.f"', 'flap_frequency = "aero.rho"'), "[time] flap_frequency", "not a frequency in Hz"),
    (("n_strips = 20", "n_strips = 4294967297"), "n_strips", "outside the range of an FMI Integer"),
    (("Q_step_mean = true", "Q_step_mean = true, substeps = 4294967297"), "substeps",
     "outside the range of an FMI Integer"),
    (("Q_step_mean = true", "Q_step_mean = true, input_order = 4294967296"), "input_order",
     "outside the range of an FMI Integer"),
    (("n_strips = 20", "n_strips = 9223372036854775807"), "n_strips", "9223372036854775807 is outside the range"),
    (("Q_step_mean = true", "Q_step_mean = true, substeps = 1000000000"), "substeps",
     "substeps = 1000000000: outside 1 .. 1000"),
    (("orders = [1, 3]", "orders = [1, 99, 101]"), "[output] orders", "harmonic 101 needs more than 202 samples"),
    (("orders = [1, 3]", "orders = [1000000]"), "[output] orders", "harmonic 1000000 needs more than"),
    (("CLmax = 1.68", "CLmax = -1.0"), "CLmax", "CLmax = -1.0: outside 0 .. 10"),
    (("CDmax = 3.06", "CDmax = -3.0"), "CDmax", "CDmax = -3.0: outside 0 .. 10"),
    (("CD0 = 0.07", "CD0 = -0.07"), "CD0", "CD0 = -0.07: outside 0 .. 10"),
    (("rho = 1.2", "rho = 1e30"), "rho", "rho = 1e+30 kg/m3: outside 0 .. 2000 kg/m3"),
    (("zeta = 0.05,", 'zeta = 0.05, "zeta[2]" = 0.5,'), "zeta[2]", "zeta already sets every element"),
    (('title = "hover in air (BET)"', 'title = "hover in air (BET)"\ndescription = 42'), "description",
     "expected a string, got 42"),
    (("f = 25.0", "f = 0.0"), "[fmus.kinematics.parameters] f", "f = 0.0 Hz: outside 0.01 .. 1000 Hz"),
    (("f = 25.0", "f = 1e-6"), "[fmus.kinematics.parameters] f", "outside 0.01 .. 1000 Hz"),
    (('alpha0 = "60 deg"', 'alpha0 = "6-0e deg"'), "alpha0", "'6-0e' is not a number of degrees"),
    (('alpha0 = "60 deg"', 'alpha0 = "1e9 deg"'), "alpha0", "outside -3.14159 .. 3.14159 rad"),
    (("zeta = 0.05,", "zeta = 1e6,"), "zeta", "outside 0 .. 10"),
    (("zeta = 0.05,", "zeta = 0.05, f_n = 1e9,"), "f_n", "outside 0.01 .. 100000 Hz"),
    (("steps_per_wingbeat = 100", "step = 1e-300"), "[time] wingbeats", "more than 1e+08 steps"),
    (('flap_frequency = "kinematics.f"', 'flap_frequency = "kinematics.f"\nstart = 1e12'), "[time] start",
     "cannot be resolved at t = 1e+12 s"),
    (("wingbeats = 3", "wingbeats = 1e7"), "[time] wingbeats", "more than 1e+08 steps"),
    (("wingbeats = 3", "wingbeats = 0.5"), "[output] harmonics", "harmonics need at least one whole period"),
    # issue 25: a pattern anchored with $ let a trailing newline through (and split results.csv's header)
    (("[fmus.kinematics]", '[fmus."kin\\n"]'), "[fmus.kin", "instance names must be identifiers"),
    (('record = ["kinematics", "aero", "structure"]', 'record = ["kinematics", "aero", "structure\\n"]'),
     "[output] record", "no FMU instance"),
]


@pytest.mark.parametrize("change, key, words", SCENARIO_CASES, ids=[c[0][1][:40] for c in SCENARIO_CASES])
def test_bad_scenario_values_are_refused(tmp_path, build, capsys, change, key, words):
    path = edited(tmp_path, change)
    code, out, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 2, err
    assert str(path) in err and key in err and words in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run" / "results.csv").exists()


def test_a_table_frequency_other_than_the_kinematics_is_refused(tmp_path, build, capsys):
    text = (SCEN / "hover_cfd_table.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("tables/", str(SCEN / "tables") + "/").replace("f = 25.0 }", "f = 10.0 }")
    (tmp_path / "t.toml").write_text(text)
    code, _, err = run_cli(build, capsys, "run", tmp_path / "t.toml", "--out", tmp_path / "run",
                           "--data-dir", SCEN / "tables")          # the table lies outside the scenario's folder
    assert code == 2 and "[fmus.aero.parameters] f" in err and "the table's wingbeat would drift" in err


@pytest.mark.parametrize("path", ["../../../etc/passwd", "/etc/passwd", "tables/../../../../etc/hostname"])
def test_a_table_path_outside_the_scenarios_folder_is_refused(tmp_path, build, capsys, path):
    """Issue 25: a table path of ../../../etc/passwd answered with the system's account lines."""
    text = (SCEN / "hover_cfd_table.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    (tmp_path / "t.toml").write_text(text.replace("tables/paper_table4_cfd.csv", path))
    code, out, err = run_cli(build, capsys, "run", tmp_path / "t.toml", "--out", tmp_path / "run")
    assert code == 2 and "[fmus.aero.parameters] table" in err and "lies outside the scenario's folder" in err
    assert "root:" not in err + out and not (tmp_path / "run" / "results.csv").exists()


def test_fmus_built_for_another_wing_are_not_mixed(tmp_path, build, capsys, hawkmoth_wing, fmus_for):
    other = plate_wing(0.0, 0.05, [0.0, 0.0], [0.012, 0.012], [lambda x, y: y, lambda x, y: x - 0.25 * y])
    bet = fmus_for(other, "bet")
    path = edited(tmp_path, ('fmu = "bet"', f'fmu = "{bet}"'))
    code, _, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 2 and "[fmus.aero] fmu" in err and "was built for another wing" in err


@pytest.mark.parametrize("content, words", [
    ("title = 'caf\xe9'\n".encode("latin-1"), "not UTF-8 text (byte 0xe9 on line 1)"),
    (b"\x00\x01\x02\xff\xfe binary", "not UTF-8 text"),
])
def test_text_that_is_not_utf8_is_named(tmp_path, build, capsys, content, words):
    (tmp_path / "s.toml").write_bytes(content)
    code, _, err = run_cli(build, capsys, "run", tmp_path / "s.toml")
    assert code == 2 and "s.toml: (file):" in err and words in err


def test_a_byte_order_mark_is_accepted(tmp_path, build, capsys):
    path = edited(tmp_path)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    code, out, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 0, err


def test_a_folder_given_as_scenario(tmp_path, build, capsys):
    code, _, err = run_cli(build, capsys, "run", tmp_path)
    assert code == 2 and "is a folder, not a scenario file" in err


# --- runs that go wrong --------------------------------------------------------------------
def test_a_coarse_step_warns_and_stays_stable(tmp_path, build, capsys):
    """8 steps per wingbeat: mode 2 (75 Hz) gets 2.7 samples per period. The structure FMU takes
    the substeps it needs (stable, finite) and says the step is too coarse; the master passes
    that on to the console and the summary."""
    path = edited(tmp_path, ("steps_per_wingbeat = 100", "steps_per_wingbeat = 8"), ("orders = [1, 3]", "orders = [1]"))
    code, _, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 0, err
    assert "warning" in err and "mode 2 (75 Hz) 2.67 samples per period" in err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert any("mode 2 (75 Hz)" in w for w in summary["warnings"])
    assert summary["status"] == "completed"
    q2 = summary["harmonics"]["structure.q[2]"]["orders"]["1"]["magnitude"]
    assert math.isfinite(q2) and q2 < 1e-3
    assert any("harmonic 1 gets 8 samples" in w for w in summary["warnings"])


def test_the_structure_guards_against_divergence_whatever_the_aerodynamics(tmp_path, build, capsys):
    """Issue 25: a modal table of absurd loads gave q = 1.7e295 and exit 0. Loads beyond 1e7 are
    refused as the table is read; below that, the structure refuses a deflection of more than 1000
    spans whatever FMU drives it, and the run stops with what it computed."""
    table = tmp_path / "huge.csv"
    table.write_text("# form: modal\nwingbeat_fraction,Q[1],Q[2]\n" + "".join(f"{j / 8},1e6,1e6\n" for j in range(8)))
    scenario = tmp_path / "huge.toml"
    text = (SCEN / "hover_cfd_table.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    scenario.write_text(text.replace("tables/paper_table4_cfd.csv", str(table)).replace("wingbeats = 25", "wingbeats = 2"))
    code, _, err = run_cli(build, capsys, "run", scenario, "--out", tmp_path / "run")
    assert code == 1 and "diverged at t =" in err and "more than 1000 spans" in err, err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] != "completed"
    table.write_text(table.read_text().replace("1e6,1e6", "1e300,1"))
    code, _, err = run_cli(build, capsys, "run", scenario, "--out", tmp_path / "run2")
    assert code == 1 and "beyond 1e+07" in err and "nothing had been computed" in err, err


def test_a_growing_run_is_reported_diverged_not_ok(tmp_path, build, capsys):
    """75 Hz in vacuum: the periodic stiffness pumps the modes (a parametric resonance) and they
    grow from wingbeat to wingbeat; the run says so and exits non-zero."""
    path = edited(tmp_path, ("f = 25.0", "f = 75.0"), ("rho = 1.2", "rho = 0.0"), wingbeats=6)
    code, _, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 1 and "the run diverged" in err and "grew" in err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "diverged"


def test_a_runaway_is_stopped_before_it_overflows(tmp_path, build, capsys):
    """120 Hz with 150 deg of roll in vacuum: centrifugal softening beats the stiffness and the
    modes grow a thousandfold within a wingbeat; the structure's guard stops the run with what it
    computed, long before the numbers overflow."""
    path = edited(tmp_path, ("f = 25.0", "f = 120.0"), ('alpha0 = "60 deg"', 'alpha0 = "150 deg"'),
                  ("rho = 1.2", "rho = 0.0"), wingbeats=6)
    code, _, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 1 and "diverged at t =" in err and "more than 1000 spans" in err
    columns, data = read_results(tmp_path / "run")
    assert np.isfinite(data).all() and data.shape[0] > 10


def test_implicit_non_convergence_is_said_on_the_console(tmp_path, build, capsys):
    text = (SCEN / "hover_bilateral.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("wingbeats = 25", "wingbeats = 2").replace("max_iterations = 100", "max_iterations = 3")
    # three sweeps reach 1e-6 on some steps (the predictor is that good), never 1e-9
    text = text.replace("relative_tolerance = 1e-6 ", "relative_tolerance = 1e-9 ")
    assert "relative_tolerance = 1e-9 " in text
    (tmp_path / "nc.toml").write_text(text)
    code, _, err = run_cli(build, capsys, "run", tmp_path / "nc.toml", "--out", tmp_path / "run")
    assert code == 0
    assert "warning: implicit coupling did not converge in 200 of 200 steps" in err
    assert "tolerance 1e-09, max_iterations 3" in err


# --- the command line ----------------------------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["accuracy", "SCEN", "--steps", "0"], "expected a whole number from 7"),
    (["accuracy", "SCEN", "--steps", "1,2"], "expected a whole number from 7"),
    (["stability-map", "SCEN", "--steps", "0"], "expected a whole number from 20"),
    (["analyze", "SCEN", "--harmonics", "-3"], "expected a whole number from 1 to 50"),
    (["sweep", "SWEEP", "--workers", "-1"], "expected a whole number from 1"),
    (["wing", "plot", "WING", "--strips", "0"], "expected a whole number from 1"),
    (["wing", "plot", "WING", "--strips", "-4"], "expected a whole number from 1"),
])
def test_bad_options_are_refused(tmp_path, build, capsys, args, words):
    subs = {"SCEN": str(edited(tmp_path)), "SWEEP": str(SCEN / "sensitivity.toml"),
            "WING": str(SCEN / "wings" / "hawkmoth.npz")}
    with pytest.raises(SystemExit) as exit_:
        main(["--build-dir", str(build)] + [subs.get(a, a) for a in args])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_compare_and_table_of_a_failed_run(tmp_path, build, capsys):
    run = tmp_path / "failed"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"status": "failed", "error": "x"}))
    (run / "results.csv").write_text("time\n0\n")
    for args in (["compare", run, run], ["table", "from-run", run]):
        code, _, err = run_cli(build, capsys, *args)
        assert code == 2 and "the run did not complete (status failed)" in err
    (run / "summary.json").write_text(json.dumps({"status": "completed", "period": 0.04}))
    (run / "results.csv").unlink()
    (run / "results.csv").mkdir()
    code, _, err = run_cli(build, capsys, "compare", run, run)
    assert code == 2 and "cannot read the run's results" in err


def test_sweep_plot_of_a_missing_folder(tmp_path, build, capsys):
    code, _, err = run_cli(build, capsys, "sweep-plot", tmp_path / "nothing")
    assert code == 2 and "is " in err and "a sweep folder" in err


def test_an_internal_error_is_one_line_and_a_report(tmp_path, build, capsys, monkeypatch):
    monkeypatch.setattr("flapfsi.api.tables.compare", lambda *runs: {}["boom"])     # a bug under the command
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr("tempfile.tempdir", None)
    code, _, err = run_cli(build, capsys, "compare", "a", "b")
    assert code == 70 and err.startswith("flapfsi: internal error: KeyError") and len(err.strip().splitlines()) == 1
    report = next(tmp_path.glob("flapfsi-error-*.txt"))
    assert "Traceback" in report.read_text() and str(report) in err


@pytest.mark.integration
def test_a_closed_pipe_is_quiet():
    p = subprocess.Popen([sys.executable, "-m", "flapfsi.cli", "wing", "show", str(SCEN / "wings" / "hawkmoth.npz")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO)
    p.stdout.readline()
    p.stdout.close()                                   # like `| head -1`
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipe" not in err


# --- wings ---------------------------------------------------------------------------------
def wing_arrays(wing):
    return {k: getattr(wing, k).copy() for k in ("planform_y", "planform_x_le", "planform_x_te",
                                                  "x", "y", "dm", "phi", "f_n", "zeta")}


def test_truncated_and_empty_wing_files(tmp_path, build, capsys):
    good = (SCEN / "wings" / "hawkmoth.npz").read_bytes()
    for name, data in (("empty", b""), ("truncated", good[: len(good) // 2]), ("garbage", b"PK\x03\x04" + b"\0" * 200)):
        path = tmp_path / f"{name}.npz"
        path.write_bytes(data)
        for args in (["wing", "check", path], ["wing", "show", path], ["build", "--wing", path, "--out", tmp_path / "b"],
                     ["run", edited(tmp_path), "--wing", path, "--out", tmp_path / "r"]):
            code, _, err = run_cli(build, capsys, *args)
            assert code in (1, 2) and "not a readable .npz archive" in err and str(path) in err, (name, args, err)


def test_masses_in_grams_are_flagged(tmp_path, build, capsys, hawkmoth_wing):
    a = wing_arrays(hawkmoth_wing)
    a["dm"] = a["dm"] * 1e3                  # grams written as kilograms
    a["phi"] = a["phi"] / math.sqrt(1e3)     # and modes normalised to those masses: a consistent file
    np.savez(tmp_path / "g.npz", **a)
    code, _, err = run_cli(build, capsys, "wing", "check", tmp_path / "g.npz")
    assert code == 1 and "far from any insect wing" in err and "kilograms" in err
    code, _, err = run_cli(build, capsys, "run", edited(tmp_path), "--wing", tmp_path / "g.npz", "--out", tmp_path / "r")
    assert code == 2 and "far from any insect wing" in err


@pytest.mark.parametrize("key, value, words", [
    ("f_n", np.array([True, True]), "f_n: Boolean values; expected real numbers"),
    ("f_n", np.array([59.0 + 1j, 75.0]), "f_n: complex values; expected real numbers"),
    ("dm", np.array(["a"] * 352), "dm: text values"),
    # issue 25: "Array must not contain infs or NaNs", naming nothing; the structure FMU's own range
    ("f_n", np.array([1e12, 75.0]), "f_n: natural frequency [Hz] 1e+12 of mode 1 outside 0.01 .. 100000"),
    ("zeta", np.array([0.05, 50.0]), "zeta: damping ratio 50 of mode 2 outside 0 .. 10"),
])
def test_wing_arrays_of_the_wrong_kind(tmp_path, hawkmoth_wing, key, value, words, capsys, build):
    a = wing_arrays(hawkmoth_wing)
    a[key] = value
    np.savez(tmp_path / "w.npz", **a)
    code, _, err = run_cli(build, capsys, "wing", "check", tmp_path / "w.npz")
    assert code == 1 and words in err


def write_nodes(path, wing, header_lines=("# f_n: 59, 75",), columns=None, length=1e3, mass=1e6):
    cols = columns or ["x", "y", "dm"] + [f"phi_{k + 1}" for k in range(wing.n_modes)]
    rows = [",".join(cols)]
    for x, y, dm, phi in zip(wing.x, wing.y, wing.dm, wing.phi):
        rows.append(",".join(f"{v:.17g}" for v in [x * length, y * length, dm * mass, *(phi / math.sqrt(mass))]))
    path.write_text("\n".join(list(header_lines) + rows) + "\n")


def test_wing_import_needs_its_units(tmp_path, build, capsys, hawkmoth_wing):
    csv = tmp_path / "nodes.csv"
    write_nodes(csv, hawkmoth_wing)                      # mm and mg, but the file does not say so
    out = tmp_path / "w.npz"
    code, _, err = run_cli(build, capsys, "wing", "import", csv, "--out", out)
    assert code == 2 and "length_unit: not given" in err and "--length-unit" in err and not out.exists()
    code, _, err = run_cli(build, capsys, "wing", "import", csv, "--out", out, "--length-unit", "mm")
    assert code == 2 and "mass_unit: not given" in err and "--mass-unit" in err and not out.exists()
    write_nodes(csv, hawkmoth_wing, header_lines=("# f_n: 59, 75", "# length_unit: mm", "# mass_unit: mg"))
    code, _, err = run_cli(build, capsys, "wing", "import", csv, "--out", out)
    assert code == 0, err
    from flapfsi.fmus.wing import WingModel
    assert WingModel.load(out).mass == pytest.approx(47e-6, rel=1e-9)
    # the same numbers said to be in kilograms: the masses are implausible for a wing's area
    code, _, err = run_cli(build, capsys, "wing", "import", csv, "--out", tmp_path / "kg.npz",
                           "--length-unit", "mm", "--mass-unit", "kg", "--normalise")
    assert code == 2 and "far from any insect wing" in err


def test_wing_import_mode_columns_in_order(tmp_path, build, capsys, hawkmoth_wing):
    csv = tmp_path / "nodes.csv"
    write_nodes(csv, hawkmoth_wing, header_lines=("# f_n: 59, 75", "# length_unit: mm", "# mass_unit: mg"),
                columns=["x", "y", "dm", "phi_1", "phi_b"])
    code, _, err = run_cli(build, capsys, "wing", "import", csv, "--out", tmp_path / "w.npz")
    assert code == 2 and "mode columns phi_1,phi_b; expected phi_1,phi_2" in err
    write_nodes(csv, hawkmoth_wing, header_lines=("# f_n: 59, 75", "# length_unit: mm", "# mass_unit: mg"),
                columns=["x", "y", "dm", "phi_2", "phi_1"])
    code, _, err = run_cli(build, capsys, "wing", "import", csv, "--out", tmp_path / "w.npz")
    assert code == 2 and "numbered from 1 in order" in err


@pytest.mark.parametrize("extra, words", [
    (["--planform", "missing.csv"], "cannot read the planform"),
    (["--out", "no/such/dir/w.npz"], "cannot write the wing file"),
    (["--out", "."], "expected a file name ending in .npz"),
])
def test_wing_import_paths(tmp_path, build, capsys, hawkmoth_wing, extra, words, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_nodes(tmp_path / "nodes.csv", hawkmoth_wing, header_lines=("# f_n: 59, 75", "# length_unit: mm",
                                                                      "# mass_unit: mg"))
    args = ["wing", "import", "nodes.csv"] + (["--out", "w.npz"] if "--out" not in extra else []) + extra
    code, _, err = run_cli(build, capsys, *args)
    assert code == 2 and words in err


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_corrupted_wing_bytes_give_a_clear_error_or_a_wing(tmp_path, data):
    """Flip, drop or cut bytes of the shipped wing file: loading it gives a WingModel or a
    WingFileError naming the file, never another exception."""
    from flapfsi.fmus.wing import WingFileError, WingModel
    raw = bytearray((SCEN / "wings" / "hawkmoth.npz").read_bytes())
    for _ in range(data.draw(st.integers(1, 8))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    path = tmp_path / "c.npz"
    path.write_bytes(bytes(raw))
    try:
        wing = WingModel.load(path)
    except WingFileError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return
    assert np.isfinite(wing.phi).all() and wing.mass > 0


VALUE = st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=64), st.integers(-2 ** 70, 2 ** 70),
                  st.booleans(), st.text(max_size=6), st.sampled_from(["60 deg", "-1e400 deg", "nan deg", "1 deg"]))
WHERE = {"f": "kinematics", "alpha0": "kinematics", "phi_beta": "kinematics", "n_strips": "aero", "rho": "aero",
         "CDmax": "aero", "CD0": "aero", "zeta": "structure", "substeps": "structure", "input_order": "structure",
         "q0": "structure", "f_n": "structure"}


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(sorted(WHERE)), value=VALUE)
def test_fuzzed_parameter_values(tmp_path, build, capsys, name, value):
    """Any value for a parameter gives a completed run with finite results, or one clear line and a
    non-zero exit; never a traceback, never a non-finite result reported as ok."""
    import tomllib

    import tomli_w
    data = tomllib.loads(hover_text(2))
    data["fmus"][WHERE[name]]["parameters"][name] = value
    path = tmp_path / "fuzz.toml"
    path.write_text(tomli_w.dumps(data))
    out = tmp_path / "run"
    code, _, err = run_cli(build, capsys, "run", path, "--out", out)
    if code == 0:
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "completed"
        data = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
        assert np.isfinite(data).all()
    else:                     # warnings first (if any), then one line that says what stopped it
        lines = err.strip().splitlines()
        assert code in (1, 2) and all(line.startswith("flapfsi: ") for line in lines), err
        assert not lines[-1].startswith("flapfsi: warning:"), err


# --- FMUs driven directly ------------------------------------------------------------------
def slave(fmu, tmp_path, name="x"):
    """A fresh instance of ``fmu`` (not yet set up), its log and its value references."""
    return logging_slave(fmu, fmpy.extract(str(fmu), str(tmp_path / name)), name, initialise=False)


def refused(call, log, words):
    log.clear()
    with pytest.raises(fmpy.fmi1.FMICallException) as err:
        call()
    assert err.value.status == 3, log                       # fmi2Error, never fmi2OK or fmi2Fatal
    assert any(status == 3 and words in text for status, text in log), log


@pytest.mark.parametrize("role", ["kinematics", "bet", "structure", "table"])
def test_fmus_refuse_bad_calls(hawkmoth_fmus, tmp_path, role):
    s, log, vr = slave(hawkmoth_fmus[role], tmp_path)
    s.setupExperiment(startTime=0.0)
    refused(lambda: s.doStep(0.0, 1e-3), log, "fmi2DoStep before the FMU was initialised")
    s.enterInitializationMode()
    s.exitInitializationMode()
    for h in (float("nan"), float("inf"), -1e-3, 0.0):
        refused(lambda h=h: s.doStep(0.0, h), log, "the time must be finite and the step a positive finite number")
    s.doStep(0.0, 1e-3)                                      # still usable after refused calls
    s.terminate()
    s.freeInstance()


def test_fmus_refuse_overflowing_inputs_and_late_fixed_parameters(hawkmoth_fmus, tmp_path):
    bet, log, vr = slave(hawkmoth_fmus["bet"], tmp_path, "bet")
    bet.setupExperiment(startTime=0.0)
    bet.enterInitializationMode()
    bet.exitInitializationMode()
    bet.setReal([vr["Omega[1]"]], [1e200])                   # finite, but its square overflows
    refused(lambda: bet.doStep(0.0, 1e-3), log, "output Q[1] = ")       # inf, or nan (inf * 0 weight)
    assert "is not finite" in log[-1][1], log
    refused(lambda: bet.setInteger([vr["n_strips"]], [40]), log, "n_strips is a fixed parameter")
    bet.setReal([vr["rho"]], [1e30])                         # tunable, but out of its range
    refused(lambda: bet.doStep(0.0, 1e-3), log, "rho = 1e+30 kg/m3: outside 0 .. 2000 kg/m3")
    st_, log2, vr2 = slave(hawkmoth_fmus["structure"], tmp_path, "structure")
    st_.setupExperiment(startTime=0.0)
    st_.enterInitializationMode()
    st_.exitInitializationMode()
    refused(lambda: st_.setReal([vr2["f_n[1]"]], [80.0]), log2, "f_n[1] is a fixed parameter")
    for x in (bet, st_):
        x.terminate()
        x.freeInstance()


def test_cdmax_below_cd0_is_refused(hawkmoth_fmus, tmp_path):
    bet, log, vr = slave(hawkmoth_fmus["bet"], tmp_path, "bet")
    bet.setupExperiment(startTime=0.0)
    bet.setReal([vr["CDmax"], vr["CD0"]], [0.5, 1.0])
    bet.enterInitializationMode()
    refused(bet.exitInitializationMode, log, "CDmax = 0.5 is below CD0 = 1.0")
    bet.freeInstance()


def test_structure_substeps_keep_a_coarse_step_stable(hawkmoth_fmus, tmp_path):
    """A step of 10 ms (w_2 h = 4.7, beyond RK4's 2.83): the FMU takes substeps and its free decay
    matches the closed form; it also warns that the step is too coarse for the mode."""
    s, log, vr = slave(hawkmoth_fmus["structure"], tmp_path)
    s.setupExperiment(startTime=0.0)
    s.setReal([vr["q0[2]"]], [1e-4])
    s.enterInitializationMode()
    s.exitInitializationMode()
    h, w = 0.01, 2 * math.pi * 75.0
    for k in range(20):
        s.doStep(k * h, h)
    q = s.getReal([vr["q[2]"]])[0]
    zw = 0.05 * w
    wd = w * math.sqrt(1 - 0.05 ** 2)
    t = 20 * h
    exact = 1e-4 * math.exp(-zw * t) * (math.cos(wd * t) + zw / wd * math.sin(wd * t))
    assert abs(q - exact) < 5e-3 * 1e-4                     # 0.2 s of decay, within 0.5 % of q0
    rk4 = abs(1 + sum((-1j * w * h) ** n / math.factorial(n) for n in range(1, 5)))
    assert rk4 ** 20 > 1e15                                  # one RK4 step per 10 ms would have blown up
    assert any(status == 1 and "mode 2 (75 Hz) 1.33 samples per period" in text for status, text in log)
    s.terminate()
    s.freeInstance()


def test_an_fmu_without_a_linux_binary(tmp_path, build, capsys, hawkmoth_fmus):
    import zipfile
    src = hawkmoth_fmus["bet"]
    bad = tmp_path / "WinOnly.fmu"
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(bad, "w") as out:
        for item in z.infolist():
            name = item.filename.replace("binaries/linux64/", "binaries/win64/")
            out.writestr(name, z.read(item.filename))
    path = edited(tmp_path, ('fmu = "bet"', f'fmu = "{bad}"'))
    code, _, err = run_cli(build, capsys, "run", path, "--out", tmp_path / "run")
    assert code == 2 and "[fmus.aero] fmu" in err and "has no binary for this platform" in err and "win64" in err


@pytest.fixture(scope="module")
def small_run(build, tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "run"
    path = edited(out.parent, wingbeats=2, name="small.toml")
    assert main(["--build-dir", str(build), "run", str(path), "--out", str(out)]) == 0
    return out


def broken_run(tmp_path, small_run, results=None, summary=None):
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "results.csv").write_text((small_run / "results.csv").read_text() if results is None else results)
    (folder / "summary.json").write_text((small_run / "summary.json").read_text() if summary is None else summary)
    return folder


@pytest.mark.parametrize("make, args, words", [
    # issue 25: each of these was 'flapfsi: internal error' (exit 70)
    (lambda t, r: (t / "afile").write_text("x"), ["plot", "{run}", "--out", "{tmp}/afile"], "a file is in the way"),
    (lambda t, r: (t / "afile").write_text("x"), ["build", "--out", "{tmp}/afile"], "is a file, not a folder"),
    (lambda t, r: (t / "afile").write_text("x"), ["crosscheck", "--out", "{tmp}/afile"], "a file is in the way"),
    (lambda t, r: broken_run(t, r, results=""), ["table", "from-run", "{tmp}/broken", "--out", "{tmp}/t.csv"],
     "cannot read the run's results"),
    (lambda t, r: broken_run(t, r, results="time,aero.Q[1]\n"), ["compare", "{tmp}/broken", "{tmp}/broken"],
     "holds no rows of results"),
    (lambda t, r: broken_run(t, r, summary="[1, 2]"), ["plot", "{tmp}/broken"], "a JSON object is expected"),
    (lambda t, r: broken_run(t, r, summary='{"period": "fast"}'), ["plot", "{tmp}/broken"], "has no period"),
])
def test_no_internal_errors(tmp_path, build, capsys, small_run, make, args, words):
    make(tmp_path, small_run)
    code, _, err = run_cli(build, capsys, *[a.format(run=small_run, tmp=tmp_path) for a in args])
    assert code in (1, 2) and words in err and "internal error" not in err, err


def test_a_bad_build_dir_is_named(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    code = main(["--build-dir", str(tmp_path / "afile"), "run", str(edited(tmp_path)), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 1 and str(tmp_path / "afile") in err and "a file is in the way" in err, err


@pytest.mark.parametrize("role", ["kinematics", "bet", "structure", "table"])
def test_a_bad_value_reference_is_fmi2error_for_every_type(hawkmoth_fmus, tmp_path, role):
    """Issue 25: fmi2GetInteger and fmi2GetString of an unknown reference gave fmi2Fatal."""
    s, log, vr = slave(hawkmoth_fmus[role], tmp_path)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for call in (s.getReal, s.getInteger, s.getBoolean, s.getString):
        log.clear()
        with pytest.raises(fmpy.fmi1.FMICallException) as err:
            call([999999])
        assert err.value.status == 3, call                                        # fmi2Error, not fmi2Fatal
        assert any(st == 3 and "value reference 999999 names no variable" in t for st, t in log), (call, log)
    s.doStep(0.0, 1e-3)                                                           # still usable
    s.terminate()
    s.freeInstance()


# --- property-based: tables and SSP archives from others (issue 25) ------------------------
CELL = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
                 st.integers(-10 ** 30, 10 ** 30).map(str), st.text(alphabet="0123456789.eE+-x ,\"#:", max_size=8))
COLUMN = st.sampled_from(["wingbeat_fraction", "time", "x", "y", "F_N", "Q[1]", "Q[2]", "Q[3]", "r", "x_cp", "zzz"])
HEADER = st.sampled_from(["# form: modal", "# form: distributed", "# form: other", "# period: 0.04", "# period: nan",
                          "# period: -1", "# period: 0", "# description: x", ""])


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.lists(HEADER, max_size=3), columns=st.lists(COLUMN, min_size=1, max_size=5, unique=True),
       rows=st.lists(st.lists(CELL, min_size=1, max_size=6), max_size=12))
def test_any_table_reads_as_a_table_or_a_named_refusal(tmp_path, hawkmoth_wing, header, columns, rows):
    """Whatever a table file holds: an AeroTable whose loads are finite and within the limit, or a
    TableError naming the file; never another exception, never a quoted cell."""
    from flapfsi.fmus.aero_table import MAX_LOAD, TableError, read_table
    path = tmp_path / "t.csv"
    path.write_text("\n".join(header + [",".join(columns)] + [",".join(r) for r in rows]) + "\n")
    try:
        table = read_table(path, hawkmoth_wing)
    except TableError as exc:
        assert str(path) in str(exc)
        return
    assert np.isfinite(table.Q).all() and np.abs(table.Q).max() <= MAX_LOAD
    assert table.fractions[0] == pytest.approx(0.0, abs=1e-9) and table.fractions[-1] == 1.0


@pytest.fixture(scope="module")
def exported_ssp(build, tmp_path_factory):
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from flapfsi.ssp_export import export_ssp
    folder = tmp_path_factory.mktemp("ssp")
    path = edited(folder, wingbeats=1, name="hover.toml")
    return export_ssp(load_scenario(path, FlapFsiLibrary(build)), folder / "hover.ssp").read_bytes()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_ssp_archive_imports_or_is_refused_by_name(tmp_path, exported_ssp, data):
    """Flip, drop, cut or splice bytes of an exported SSP: importing it gives a scenario or an
    SspError naming the archive, never another exception, and nothing is written outside the
    import's own folder (nor left there after a refusal)."""
    from flapfsi.ssp import SspError
    from flapfsi.ssp_import import import_ssp
    blob = bytearray(exported_ssp)
    for _ in range(data.draw(st.integers(1, 4))):
        kind = data.draw(st.sampled_from(["flip", "cut", "drop", "splice"]))
        at = data.draw(st.integers(0, len(blob) - 1))
        if kind == "flip":
            blob[at] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "cut":
            del blob[at:]
        elif kind == "drop":
            del blob[at:at + data.draw(st.integers(1, 64))]
        else:
            blob[at:at] = data.draw(st.binary(min_size=1, max_size=64))
        if not blob:
            blob = bytearray(b"x")
    sandbox = tmp_path / "sandbox"
    sandbox.mkdir(exist_ok=True)
    for old in sandbox.iterdir():
        import shutil
        shutil.rmtree(old) if old.is_dir() else old.unlink()
    ssp = sandbox / "in.ssp"
    ssp.write_bytes(bytes(blob))
    out = sandbox / "imported" / "s.toml"
    try:
        import_ssp(ssp, out)
    except SspError as exc:
        assert str(ssp) in str(exc)
        assert not (sandbox / "imported" / "s_fmus").exists()
    written = {p.relative_to(sandbox) for p in sandbox.rglob("*")}
    assert all(p.parts[0] in ("in.ssp", "imported") for p in written), written
