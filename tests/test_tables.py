"""The table aerodynamics FMU: round trips from BET, analytic loads, the swap, bad tables."""
import hashlib
import json
import math
import tomllib
from pathlib import Path

import fmpy
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from flapfsi.cli import main
from flapfsi.fmus.aero_table import TableError, read_table
from flapfsi.fmus.spline import PeriodicCubicSpline
from flapfsi.tables import compare, import_cfd
from tests.support import REPO, logging_slave, plate_wing

SCEN = REPO / "scenarios"


def run(build, scenario, out, *extra):
    assert main(["--build-dir", str(build), "run", str(scenario), "--out", str(out), *extra]) == 0
    return json.loads((out / "summary.json").read_text())


def table_scenario(tmp_path, table):
    text = (SCEN / "hover_cfd_table.toml").read_text().replace("tables/paper_table4_cfd.csv", str(table))
    text = text.replace("wings/", str(SCEN / "wings") + "/")
    path = tmp_path / "replay.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def bet_run(hawkmoth_fmus, tmp_path_factory):
    """Hover at 102 steps per wingbeat: a frozen table holds the run's samples, and at 100 two of
    them fall on stroke reversal, where the sampled Q follows the at-rest rule, not the limit
    (docs/tables.md); the run itself, integrating step means, does not see them."""
    out = tmp_path_factory.mktemp("bet")
    text = (SCEN / "hover.toml").read_text().replace("steps_per_wingbeat = 100", "steps_per_wingbeat = 102")
    scenario = out.parent / f"{out.name}.toml"
    scenario.write_text(text.replace("wings/", str(SCEN / "wings") + "/"))
    run(hawkmoth_fmus["bet"].parent, scenario, out)
    return out


@pytest.mark.parametrize("form", ["modal", "distributed"])
def test_bet_run_frozen_and_replayed(bet_run, hawkmoth_fmus, tmp_path, form):
    build = hawkmoth_fmus["bet"].parent
    table = tmp_path / f"{form}.csv"
    assert main(["--build-dir", str(build), "table", "from-run", str(bet_run), "--form", form,
                 "--out", str(table)]) == 0
    replay = run(build, table_scenario(tmp_path, table), tmp_path / "run")
    bet = json.loads((bet_run / "summary.json").read_text())
    for var in ("aero.Q[1]", "aero.Q[2]", "structure.q[1]", "structure.q[2]"):
        for n in ("1", "3"):
            a, b = bet["harmonics"][var]["orders"][n], replay["harmonics"][var]["orders"][n]
            za = a["magnitude"] * np.exp(1j * a["phase"])
            zb = b["magnitude"] * np.exp(1j * b["phase"])
            assert abs(zb - za) / abs(za) < 5e-3, (var, n)


def test_distributed_table_of_an_analytic_load(tmp_path, fmus_for):
    """Uniform pressure p(t) = P cos(2 pi f t) on a rectangular wing with linear modes:
    Q_k = p(t) * integral of phi_k over the wing, exactly (summing into strips keeps the centroid)."""
    wing = plate_wing(0.0, 0.05, [0.0, 0.0], [0.012, 0.012], [lambda x, y: y, lambda x, y: x - 0.25 * y])
    A = np.column_stack([np.ones_like(wing.x), wing.x, wing.y])
    c, *_ = np.linalg.lstsq(A, wing.phi, rcond=None)          # phi_k = c0 + c1 x + c2 y exactly
    area, xm, ym = 0.05 * 0.012, 0.006, 0.025
    integral = c[0] * area + c[1] * xm * area + c[2] * ym * area
    P = 3.0
    nx, ny, nt = 12, 50, 40
    xe = (np.arange(nx) + 0.5) * 0.012 / nx
    ye = (np.arange(ny) + 0.5) * 0.05 / ny
    rows = ["wingbeat_fraction,x,y,F_N"]
    for j in range(nt):
        p = P * math.cos(2 * math.pi * j / nt)
        rows += [f"{j / nt},{x},{y},{p * area / (nx * ny)}" for y in ye for x in xe]
    cfd = tmp_path / "cfd.csv"
    cfd.write_text("\n".join(rows) + "\n")
    table = import_cfd(cfd, tmp_path / "strips.csv", wing, n_strips=10, chordwise=2)
    t = read_table(table, wing)
    expected = P * np.cos(2 * math.pi * t.fractions)[:, None] * integral[None, :]
    np.testing.assert_allclose(t.Q, expected, rtol=1e-10, atol=1e-12 * P * np.abs(integral).max())
    # and through the FMU, between the instants too (periodic spline of a pure cosine)
    res = fmpy.simulate_fmu(str(fmus_for(wing, "table")), stop_time=0.04, step_size=1e-4, output_interval=1e-4,
                            start_values={"table": str(table), "f": 25.0})
    ref = P * np.cos(2 * math.pi * 25.0 * res["time"])[:, None] * integral[None, :]
    got = np.column_stack([res["Q[1]"], res["Q[2]"]])
    assert np.abs(got - ref).max() < 2e-4 * P * np.abs(integral).max()


def test_swap_changes_only_the_aerodynamic_block(hawkmoth_fmus, bet_run, tmp_path):
    a = tomllib.loads((SCEN / "hover.toml").read_text())
    b = tomllib.loads((SCEN / "hover_cfd_table.toml").read_text())
    for d in (a, b):
        d.pop("title")
        d["fmus"].pop("aero")
    assert a == b
    cfd = run(hawkmoth_fmus["bet"].parent, SCEN / "hover_cfd_table.toml", tmp_path / "cfd")
    bet = json.loads((bet_run / "summary.json").read_text())
    digest = lambda p: hashlib.sha256(open(p, "rb").read()).hexdigest()
    for inst in ("kinematics", "structure"):
        assert digest(bet["fmus"][inst]["file"]) == digest(cfd["fmus"][inst]["file"])
    assert bet["fmus"]["aero"]["model"] == "BetLoad" and cfd["fmus"]["aero"]["model"] == "TableLoad"
    # the table FMU gives back Table 4's CFD harmonics
    h = cfd["harmonics"]
    assert h["aero.Q[1]"]["orders"]["1"]["magnitude"] == pytest.approx(2.84, rel=1e-3)
    assert h["aero.Q[2]"]["orders"]["3"]["magnitude"] == pytest.approx(0.35, rel=1e-3)
    assert h["aero.Q[1]"]["orders"]["1"]["phase"] == pytest.approx(-0.04, abs=1e-3)
    text = compare(bet_run, tmp_path / "cfd")
    qa = bet["harmonics"]["aero.Q[1]"]["orders"]["1"]["magnitude"]
    assert f"{100 * (qa - 2.84) / 2.84:.3g}" in text.splitlines()[7]


def bad_table(tmp_path, body, header="# form: modal"):
    p = tmp_path / "bad.csv"
    p.write_text(header + "\n" + body + "\n")
    return p


@pytest.mark.parametrize("header, body, row, column, message", [
    ("# form: modal", "wingbeat_fraction,Q[1]\n0,1\n0.5,2\n0.75,1", None, "Q[2]", "missing column for mode 2"),
    ("# form: modal", "wingbeat_fraction,Q[1],Q[2]\n0,1,1\n0.25,nan,1\n0.5,2,1\n0.75,1,0", 4, "Q[1]", "is not finite"),
    ("# form: modal", "wingbeat_fraction,Q[1],Q[2]\n0,1,1\n0.5,2,1\n0.4,1,1\n0.75,1,0", 5, "wingbeat_fraction", "not increasing"),
    ("# form: modal", "wingbeat_fraction,Q[1],Q[2]\n0,1,1\n0.5,2,1\n1.5,1,1", 5, "wingbeat_fraction", "not one wingbeat"),
    ("# form: modal", "wingbeat_fraction,Q[1],Q[2]\n0,1,1\n0.3,2,1\n0.6,2,1\n1,3,1", 6, "Q[1]", "must repeat the first"),
    ("# form: modal", "time,Q[1],Q[2]\n0,1,1\n0.01,2,1\n0.02,1,1\n0.03,0,1", None, "time", "needs a '# period: T'"),
    ("# form: distributed", "wingbeat_fraction,x,y,F_N\n0,0.005,0.01,1\n0.3,0.005,0.09,1\n0.6,0.005,0.01,1",
     4, "y", "outside the wing's planform"),
    # issue 25: a period that is no number of seconds, loads no wing meets, contents never quoted
    ("# form: modal\n# period: nan", "time,Q[1],Q[2]\n0,1,1\n0.01,2,1\n0.02,1,1", 2, None, "'# period:' must be a positive"),
    ("# form: modal\n# period: 0", "time,Q[1],Q[2]\n0,1,1\n0.01,2,1\n0.02,1,1", 2, None, "'# period:' must be a positive"),
    ("# form: modal", "wingbeat_fraction,Q[1],Q[2]\n0,1,1\n0.25,1e300,1\n0.5,2,1\n0.75,1,0", 4, "Q[1]", "beyond 1e+07"),
    ("# form: distributed", "wingbeat_fraction,x,y,F_N\n0,0.005,0.01,1\n0.3,0.005,0.02,1e9\n0.6,0.005,0.01,1",
     4, "F_N", "beyond 1e+07 N"),
    ("# form: modal", "wingbeat_fraction,root:x:0:0:root,Q[2]\n0,s3cret,1\n0.5,2,1\n0.75,1,0", 3, 2, "not a number"),
])
def test_malformed_tables_are_refused(tmp_path, hawkmoth_wing, hawkmoth_fmus, capsys, header, body, row, column, message):
    path = bad_table(tmp_path, body, header)
    with pytest.raises(TableError) as err:
        read_table(path, hawkmoth_wing)
    assert err.value.row == row and err.value.column == column and message in str(err.value)
    assert str(path) in str(err.value) and "s3cret" not in str(err.value) and "root:" not in str(err.value)
    assert main(["table", "check", str(path)]) == 2
    assert message in capsys.readouterr().err
    # the FMU refuses it when it initialises, with fmi2Error and the same message
    s, log, vr = logging_slave(hawkmoth_fmus["table"], fmpy.extract(str(hawkmoth_fmus["table"]), str(tmp_path / "u")),
                               "table", initialise=False)
    s.setupExperiment(startTime=0.0)
    s.setString([vr["table"]], [str(path)])
    s.enterInitializationMode()
    with pytest.raises(fmpy.fmi1.FMICallException) as err:
        s.exitInitializationMode()
    assert err.value.status == 3                                  # fmi2Error
    assert any(status == 3 and message in text for status, text in log), log
    s.freeInstance()


def test_periodic_spline_matches_scipy():
    x = np.sort(np.r_[0, np.random.default_rng(4).uniform(0, 1, 25), 1])
    y = np.column_stack([np.sin(2 * np.pi * x) + 0.2, np.cos(4 * np.pi * x)])
    y[-1] = y[0]
    t = np.linspace(-1.3, 2.2, 777)
    np.testing.assert_allclose(PeriodicCubicSpline(x, y)(t), CubicSpline(x, y, bc_type="periodic")(np.mod(t, 1)),
                               atol=1e-13)


def test_paper_table_header_says_what_it_is(hawkmoth_wing):
    text = (SCEN / "tables" / "paper_table4_cfd.csv").read_text()
    assert "Table 4" in text and "What it is not" in text and "phase origin" in text
    t = read_table(SCEN / "tables" / "paper_table4_cfd.csv", hawkmoth_wing)
    assert t.form == "modal" and t.F_N is None and t.n_modes == 2


def cfd_export(path, wing, instants, points=40, scale=1.0):
    """One wingbeat of ``points`` element forces per instant on the wing, coordinates times ``scale``."""
    rng = np.random.default_rng(7)
    y = wing.y_root + (0.05 + 0.9 * rng.random(points)) * wing.span
    x = wing.x_le(y) + (0.1 + 0.8 * rng.random(points)) * wing.chord(y)
    lines = ["wingbeat_fraction,x,y,F_N"]
    for j in range(instants):
        f = 1e-3 * math.cos(2 * math.pi * j / instants)
        lines += [f"{j / instants},{scale * a},{scale * b},{f}" for a, b in zip(x, y)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_an_export_in_millimetres_is_refused_with_its_unit(tmp_path, hawkmoth_wing):
    """Issue 25: coordinates in mm were clipped into the tip strip (|Q_1| 452 -> 692), exit 0."""
    export = cfd_export(tmp_path / "mm.csv", hawkmoth_wing, 8, scale=1e3)
    with pytest.raises(TableError) as err:
        import_cfd(export, tmp_path / "t.csv", hawkmoth_wing)
    assert "320 of 320 elements lie outside the wing's planform" in str(err.value)
    assert "looks like millimetres" in str(err.value)
    assert not (tmp_path / "t.csv").exists()
    import_cfd(cfd_export(tmp_path / "m.csv", hawkmoth_wing, 8), tmp_path / "t.csv", hawkmoth_wing)   # in metres: fine


def test_a_long_export_costs_its_rows_not_rows_times_instants(tmp_path, hawkmoth_wing):
    """Issue 25: 10^6 instants ran for more than 300 s. Now one pass over the rows (the same
    strips by hand as the old per-instant loop), and too many instants refused before writing."""
    export = cfd_export(tmp_path / "e.csv", hawkmoth_wing, 2000, points=5)
    table = read_table(import_cfd(export, tmp_path / "t.csv", hawkmoth_wing, n_strips=4), hawkmoth_wing)
    assert table.fractions.size == 2001
    # F_N of each instant is the sum of its elements
    np.testing.assert_allclose(table.F_N[:-1], 5e-3 * np.cos(2 * math.pi * np.arange(2000) / 2000), rtol=1e-12, atol=1e-18)
    too_many = tmp_path / "many.csv"
    too_many.write_text("wingbeat_fraction,x,y,F_N\n" + "".join(f"{j / 200_000},0.005,0.02,1e-3\n" for j in range(200_000)))
    with pytest.raises(TableError, match="200,000 instants x 20 strip segments"):
        import_cfd(too_many, tmp_path / "t2.csv", hawkmoth_wing)


def test_files_that_are_not_tables_are_refused_before_they_are_read(tmp_path, hawkmoth_wing):
    """Issue 25: /dev/zero read until memory ran out; a folder; a file beyond the size limit."""
    from flapfsi.fmus.aero_table import MAX_TABLE_BYTES
    for path in (Path("/dev/zero"), tmp_path):
        with pytest.raises(TableError, match="not a regular file"):
            read_table(path, hawkmoth_wing)
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:
        fh.truncate(MAX_TABLE_BYTES + 1)            # sparse: no disk used
    with pytest.raises(TableError, match="larger than a table may be"):
        read_table(big, hawkmoth_wing)


def test_the_table_model_is_the_table_fmus_loads(tmp_path):
    """Issue 48: the table is an implementation of the aerodynamic protocol (fmus.aero_models
    TableModel); the table FMU's Q is that model's at the step's end, its Q_mean the model's
    Gauss mean over the step."""
    import numpy as np

    import flapfsi
    from flapfsi.fmus.aero_models import TableModel
    from flapfsi.fmus.aero_table import read_table
    from flapfsi.fmus.sampled import GAUSS_FRACTIONS, GAUSS_WEIGHTS
    sc = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover_cfd_table.toml").with_wingbeats(2)
    run = flapfsi.run(sc, tmp_path / "run")
    wing = flapfsi.load_wing(flapfsi.SCENARIOS / "wings" / "hawkmoth.npz")
    model = TableModel(read_table(flapfsi.SCENARIOS / "tables" / "paper_table4_cfd.csv", wing), 25.0)
    h = sc.step
    t = sc.start + sc.step * np.arange(sc.n_steps)           # each step's start, as the master passes it
    np.testing.assert_array_equal(run["aero.Q"][0], model.loads(t=sc.start).Q)
    np.testing.assert_array_equal(run["aero.Q"][1:], np.array([model.loads(t=ti + h).Q for ti in t]))
    means = np.array([GAUSS_WEIGHTS @ model.loads(t=ti + h * GAUSS_FRACTIONS).Q for ti in t])
    np.testing.assert_array_equal(run["aero.Q_mean"][1:], means)
    with pytest.raises(ValueError, match="function of time"):
        model.loads(np.zeros(3), np.zeros(3))
