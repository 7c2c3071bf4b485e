"""Issue 26: forces, lift, power, deflection, twist and the energy balance of a run's last
wingbeat (flapfsi.physical), against references written here: scipy's rotations, the BET's
scaling with density and frequency, and Eq. 18's energy balance."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import harmonics, last_period_window
from flapfsi.orchestrator.master import Master
from flapfsi.orchestrator.scenario import ScenarioError, load_scenario
from flapfsi.physical import for_scenario
from tests.support import scenario_copy


def run(tmp_path, hawkmoth_fmus, name="hover", tag="run", **replace):
    path = scenario_copy(tmp_path, name, **replace)
    sc = load_scenario(path, FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    result = Master(sc, sections=[for_scenario(sc)]).run(tmp_path / tag)
    return sc, result


def test_force_in_xyz_is_R_F_w_with_all_three_angles(tmp_path, hawkmoth_fmus):
    """F = R F_w, R = R_X(alpha) R_y(beta) R_z(gamma): scipy's intrinsic 'XYZ' rotation of the
    recorded angles, over the recorded last wingbeat, with a non-zero yaw."""
    sc, result = run(tmp_path, hawkmoth_fmus, **{"gamma0 = 0.0": 'gamma0 = "20 deg"', "phi_gamma = 0.0": 'phi_gamma = "30 deg"',
                                                 "wingbeats = 25": "wingbeats = 2"})
    t = result.time
    w = last_period_window(t, sc.period)
    angles = np.column_stack([result.column(f"kinematics.{a}")[w] for a in ("alpha", "beta", "gamma")])
    assert np.ptp(angles[:, 2]) > 0.6                        # the yaw does move
    F_w = np.column_stack([result.column(f"aero.F_w[{i}]")[w] for i in (1, 2, 3)])
    F = np.einsum("nij,nj->ni", Rotation.from_euler("XYZ", angles).as_matrix(), F_w)
    force = result.summary["physical"]["force"]
    for j in range(3):
        assert force["mean_N"][j] == pytest.approx(harmonics(t[w], F[:, j], sc.period, ())["mean"], rel=1e-12, abs=1e-15)
        assert force["max_N"][j] == pytest.approx(F[:, j].max(), rel=1e-12)
        assert force["min_N"][j] == pytest.approx(F[:, j].min(), rel=1e-12)
    assert force["peak_magnitude_N"] == pytest.approx(np.linalg.norm(F, axis=1).max(), rel=1e-12)


def test_weight_support_scales_with_density_and_with_frequency_squared(tmp_path, hawkmoth_fmus):
    """Quasi-steady and added-mass loads are both proportional to rho and to the square of the
    velocities (f^2 at fixed amplitudes): half the density halves the weight support, twice the
    frequency quadruples it, sampled at the same phases of the wingbeat."""
    short = {"wingbeats = 25": "wingbeats = 8"}   # the modes start from rest: 2 would still grow
    support = {}
    for tag, extra in {"base": {}, "half_rho": {"rho = 1.2": "rho = 0.6"},
                       "double_f": {"f = 25.0": "f = 50.0"}}.items():
        _, result = run(tmp_path, hawkmoth_fmus, tag=tag, **short, **extra)
        support[tag] = result.summary["physical"]["lift"]["weight_support"]
    assert 0.5 < support["base"] < 2.0                      # of the order of the moth's weight
    assert support["half_rho"] == pytest.approx(0.5 * support["base"], rel=1e-9)
    assert support["double_f"] == pytest.approx(4.0 * support["base"], rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hover", "hover_bilateral"])
def test_the_energy_balance_closes_to_the_integration_error(tmp_path, hawkmoth_fmus, name):
    """Eq. 18 times dq over a periodic wingbeat: the mean power of the forcing into the modes
    equals the mean structural dissipation, to an error that falls with the step: first order
    one-way (measured 0.43 %, 0.22 %, 0.11 % at 100, 200, 400 steps a wingbeat), 0.048 % and
    0.016 % two-way (implicit coupling, order 1.6)."""
    diffs = []
    for steps in (100, 200):
        _, result = run(tmp_path, hawkmoth_fmus, name, tag=f"s{steps}",
                        **{"steps_per_wingbeat = 100": f"steps_per_wingbeat = {steps}"})
        e = result.summary["physical"]["energy"]
        assert e["dissipation_mean_W"] > 1e-3               # milliwatts: the balance is not 0 = 0
        # signed: (forcing - dissipated) / dissipated
        assert e["relative_difference"] == pytest.approx((e["forcing_power_mean_W"] - e["dissipation_mean_W"])
                                                         / e["dissipation_mean_W"], rel=1e-12)
        diffs.append(abs(e["relative_difference"]))
    assert diffs[0] < 0.01
    assert 1.8 < diffs[0] / diffs[1] < 4.5


@pytest.mark.parametrize("table, key", [
    ("up = [0, 0]", "up"), ('up = "down"', "up"), ("up = [0, 0, 0]", "up"), ("body_mass = -1", "body_mass"),
    ("body_mass = 2000", "body_mass"), ("weight = 2", "weight"), ("body_mass_source = 3", "body_mass_source")])
def test_a_bad_flight_table_is_refused_naming_its_key(tmp_path, hawkmoth_fmus, table, key):
    block = 'up = [-1.0, 0.0, 0.0]\nbody_mass = 0.002\nbody_mass_source = "Manduca'
    path = scenario_copy(tmp_path, "hover", **{block: table + '\n# "Manduca'})
    with pytest.raises(ScenarioError) as err:
        load_scenario(path, FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    assert f"[flight] {key}" in str(err.value)


def test_the_twist_of_a_pure_torsion_mode_is_its_chordwise_slope():
    """W = A (x - x0)(y - y0) q twists the section at y by atan(A (y - y0) q), whatever its chord;
    the tip deflects by W there. A is read from the mass-normalised mode at one node."""
    from flapfsi.physical import Deformation
    from tests.support import plate_wing
    x0, y0 = 0.004, 0.002
    wing = plate_wing(y0, 0.052, [-0.003, 0.0], [0.017, 0.008], [lambda x, y: (x - x0) * (y - y0)])
    i = int(np.argmax(np.abs(wing.phi[:, 0])))
    A = wing.phi[i, 0] / ((wing.x[i] - x0) * (wing.y[i] - y0))
    d = Deformation(wing)
    q = np.array([[0.0], [1e-4], [-3e-4], [2e-3]])
    tip_chord, twist = d(q)
    y = d.twist_station
    assert y == pytest.approx(y0 + 0.9 * 0.05)
    np.testing.assert_allclose(twist, np.arctan(A * (y - y0) * q[:, 0]), rtol=1e-9, atol=1e-15)
    assert np.ptp(np.degrees(twist)) > 10                     # a real twist, not the small-angle limit
    x_tip, y_tip = d.tip_chord[:, 0], d.tip_chord[:, 1]                 # leading to trailing edge at the tip
    assert x_tip[0] == pytest.approx(0.0) and x_tip[-1] == pytest.approx(0.008) and np.all(y_tip == 0.052)
    np.testing.assert_allclose(tip_chord, A * np.outer(q[:, 0], (x_tip - x0) * (y_tip - y0)), rtol=1e-9, atol=1e-15)


@pytest.fixture(scope="module")
def air_and_vacuum(tmp_path_factory, hawkmoth_fmus):
    tmp = tmp_path_factory.mktemp("physical")
    short = {"wingbeats = 25": "wingbeats = 4"}
    return [run(tmp, hawkmoth_fmus, name, tag=name, **short) for name in ("hover", "hover_vacuum")]


def test_the_physical_figure_overlays_runs_and_holds_what_the_summary_says(air_and_vacuum, tmp_path):
    from flapfsi.figures import plot_physical, read_table
    (sc, air), (_, vacuum) = air_and_vacuum
    written = plot_physical([air.out_dir, vacuum.out_dir], tmp_path)
    assert [p.name for p in written] == ["physical.png", "physical.csv"]
    assert written[0].stat().st_size > 20_000
    table = read_table(written[1])
    tip_air = table["hover in air (BET): tip [mm]"]
    d = air.summary["physical"]["deformation"]
    assert np.abs(tip_air).max() == pytest.approx(max(d["tip_max_deflection_mm"], -d["tip_min_deflection_mm"]),
                                                  rel=1e-12)
    assert not np.any(table["hover in vacuum: lift [mN]"])                   # no air, no lift
    assert np.any(table["hover in vacuum: tip [mm]"])                         # but the wing still bends
    # the inertial power is the kinematics' and the wing's: the same in air and in vacuum
    np.testing.assert_allclose(table["hover in vacuum: P_inertial [mW]"], table["hover in air (BET): P_inertial [mW]"],
                               rtol=1e-12)


def test_a_figure_of_a_run_is_drawn_from_its_own_tables_and_refused_if_they_were_edited(air_and_vacuum, tmp_path):
    import json
    import shutil

    from flapfsi.figures import FigureError, plot_physical
    (sc, air), _ = air_and_vacuum
    copy = tmp_path / "copy"
    shutil.copytree(air.out_dir, copy)
    original = sc.file.read_text()
    try:                                  # the file changed after the run: the run keeps what it ran
        sc.file.write_text(original.replace("rho = 1.2", "rho = 0.6"))
        plot_physical([copy], tmp_path / "fig")
    finally:
        sc.file.write_text(original)
    plot_physical([air.out_dir], tmp_path / "fig_air")
    assert (tmp_path / "fig" / "physical.csv").read_text() == (tmp_path / "fig_air" / "physical.csv").read_text()
    summary = json.loads((copy / "summary.json").read_text())
    summary["tables"]["fmus"]["aero"]["parameters"]["rho"] = 0.6       # edited by hand: not what was run
    (copy / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(FigureError, match="changed since this run"):
        plot_physical([copy], tmp_path / "fig2")


def test_the_animation_is_a_gif_whose_frames_show_the_wing_moving(air_and_vacuum, tmp_path):
    from PIL import Image

    from flapfsi.animation import animate, ffmpeg
    (_, air), _ = air_and_vacuum
    gif = animate(air.out_dir, tmp_path / "wing.gif", scale=2.0, frames=4)
    with Image.open(gif) as im:
        assert im.n_frames == 4
        frames = []
        for k in (0, 2):
            im.seek(k)
            frames.append(np.asarray(im.convert("L"), dtype=float))
    assert frames[0].std() > 5                                 # not a blank frame
    assert np.count_nonzero(np.abs(frames[0] - frames[1]) > 30) > 1000   # the wing moved between them
    assert not list(tmp_path.glob("*.part*"))
    assert ffmpeg() is not None                                # imageio-ffmpeg is a test dependency
    mp4 = animate(air.out_dir, tmp_path / "wing.mp4", frames=4)
    assert mp4.read_bytes()[4:8] == b"ftyp"                    # an ISO media file


def test_the_animation_refuses_what_it_cannot_write(air_and_vacuum, tmp_path):
    from flapfsi.animation import animate
    from flapfsi.figures import FigureError
    (_, air), _ = air_and_vacuum
    for kwargs, message in (({"out": tmp_path / "wing.avi"}, "gif or .mp4"), ({"out": tmp_path / "w.gif", "scale": -1}, "scale"),
                            ({"out": tmp_path / "w.gif", "frames": 1}, "frames")):
        out = kwargs.pop("out")
        with pytest.raises(FigureError, match=message):
            animate(air.out_dir, out, **kwargs)


@pytest.mark.parametrize("wing", ["hawkmoth", "tapered"])
def test_a_sweep_case_reports_the_physical_results_of_its_run(tmp_path, hawkmoth_fmus, wing):
    """Before issue 26 a sweep's "mean_lift" was the Z part of R (0, 0, F_N): -1e-17 N for hover,
    whose lift is along -X. A case now adds the physical results of flapfsi.physical, of the wing
    its FMUs carry (the worker has no [wing]) and the base scenario's [flight]."""
    from flapfsi.orchestrator.sweep import package_scenario, run_case
    from flapfsi.sweeps import WingMetrics
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    path = scenario_copy(tmp_path, "hover", wing, **{"wingbeats = 25": "wingbeats = 4"})
    package = package_scenario(path, {}, library, path)
    row = run_case(package, "case-0001", WingMetrics({"up": [-1.0, 0.0, 0.0], "body_mass": 0.002}))
    sc = load_scenario(path, library)
    ph = Master(sc, sections=[for_scenario(sc)]).run(tmp_path / "run").summary["physical"]
    assert row["lift_mean_N"] == pytest.approx(ph["lift"]["mean_N"], rel=1e-12)
    assert row["lift_mean_N"] > 1e-3                                     # millinewtons, upwards
    assert row["weight_support"] == pytest.approx(ph["lift"]["weight_support"], rel=1e-12)
    for key in ("tip_max_deflection_mm", "tip_min_deflection_mm", "twist_max_deg", "twist_min_deg"):
        assert row[key] == pytest.approx(ph["deformation"][key], rel=1e-12)
    assert row["force_mean_X_N"] == pytest.approx(ph["force"]["mean_N"][0], rel=1e-12)


def test_the_wing_an_fmu_carries_is_read_once_per_content(tmp_path, hawkmoth_fmus):
    """Each case of a sweep runs FMU files unpacked anew; reading the carried wing and building
    its thin-plate spline again was a third of a case's cost beyond its stepping (11 of 34 ms).
    The wing is kept by the digest of its wing.npz: the same bytes anywhere give the same wing,
    other bytes (another wing in an FMU of the same name) their own."""
    import dataclasses
    import shutil
    import types
    import zipfile

    from flapfsi.fmus.wing import WingModel
    from flapfsi.library import DEFAULT_WING
    from flapfsi.system import carried_wing

    fmu = hawkmoth_fmus["structure"]
    first, second = tmp_path / "a" / fmu.name, tmp_path / "b" / fmu.name
    for path in (first, second):
        path.parent.mkdir()
        shutil.copy(fmu, path)
    other_wing = WingModel.load(DEFAULT_WING)
    other_wing = dataclasses.replace(other_wing, f_n=1.25 * other_wing.f_n)
    other = tmp_path / "c" / fmu.name
    other.parent.mkdir()
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(other, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = other_wing.to_bytes() if item.filename == "resources/wing.npz" else src.read(item)
            dst.writestr(item.filename, data)

    def wing_of(path):
        return carried_wing(types.SimpleNamespace(fmu_files={"structure": path}), "structure")

    a, b, c = wing_of(first), wing_of(second), wing_of(other)
    assert b is a and c is not a
    shipped = WingModel.load(DEFAULT_WING)
    np.testing.assert_array_equal(a.f_n, shipped.f_n)
    np.testing.assert_array_equal(a.phi, shipped.phi)
    np.testing.assert_array_equal(c.f_n, 1.25 * shipped.f_n)
    np.testing.assert_array_equal(c.phi, shipped.phi)


def test_a_carried_wing_is_kept_by_the_digest_of_the_bytes_it_was_read_from(tmp_path, hawkmoth_fmus, monkeypatch):
    """The digest of an FMU's wing is kept per unchanged file (mtime and size); an FMU rebuilt
    in between with another wing in it, file size and mtime alike, must not leave that wing
    under the old digest, where every later FMU carrying the old wing would find it."""
    import dataclasses
    import types

    import flapfsi.library
    import flapfsi.system
    from flapfsi.fmus.wing import WingModel
    from flapfsi.library import DEFAULT_WING
    from flapfsi.orchestrator.filecache import KNOWN
    KNOWN.forget("carried wing")
    shipped = WingModel.load(DEFAULT_WING)
    other = dataclasses.replace(shipped, f_n=1.25 * shipped.f_n).to_bytes()
    fmu = hawkmoth_fmus["structure"]
    sc = types.SimpleNamespace(fmu_files={"structure": fmu})
    flapfsi.library.fmu_wing_digest(fmu)          # its digest taken first (the test passed only after others had)
    with monkeypatch.context() as m:              # the file's wing replaced after its digest was taken
        m.setattr(flapfsi.library, "fmu_wing_bytes", lambda path: other)
        np.testing.assert_array_equal(flapfsi.system.carried_wing(sc, "structure").f_n, 1.25 * shipped.f_n)
    np.testing.assert_array_equal(flapfsi.system.carried_wing(sc, "structure").f_n, shipped.f_n)


def test_every_physical_quantity_has_one_name_a_unit_and_its_place_in_the_summary(tmp_path):
    """Issue 48: the physical results typed (flapfsi.quantities.PhysicalSummary): the sweep's
    columns and the report's rows are its fields by their names; every one is found in
    summary.json where its metadata says."""
    import dataclasses

    import flapfsi
    from flapfsi.quantities import PhysicalSummary
    from flapfsi.sweeps import WingMetrics
    fields = PhysicalSummary.fields()
    assert len({f.name for f in fields}) == len(fields) and all(f.metadata["unit"] and f.metadata["text"] for f in fields)
    sc = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(3)
    run = flapfsi.run(sc, tmp_path / "run")
    typed = run.physical_summary
    assert typed.lift_mean_N == run.physical["lift"]["mean_N"]
    assert typed.force_mean_Z_N == run.physical["force"]["mean_N"][2]
    assert typed.energy_relative_difference == run.physical["energy"]["relative_difference"]
    assert all(getattr(typed, f.name) is not None for f in fields), [f.name for f in fields if getattr(typed, f.name) is None]
    row = WingMetrics(sc.sections.get("flight", {}))(run, sc)
    assert row == {f.name: getattr(typed, f.name) for f in PhysicalSummary.fields("sweep")}
    assert dataclasses.replace(typed) == PhysicalSummary.from_summary(run.summary["physical"])
    assert typed.to_summary() == run.summary["physical"]      # what the summary holds is the dataclass, written out
    # every number summary.json's physical results hold is a field: one name for each
    paths = {f.metadata["path"] for f in fields}
    for group, entries in run.physical.items():
        for key, value in entries.items() if isinstance(entries, dict) else ():
            if not isinstance(value, str):
                assert (group, key) in paths or all((group, key, i) in paths for i in range(len(value))), (group, key)
    # flapfsi run's printout is the fields', with the values of summary.json
    from flapfsi.cli.summary import format_physical
    text = "\n".join(format_physical(run.summary["physical"]))
    ph = run.physical
    assert f"two wings carry {100 * ph['lift']['weight_support']:.0f} % of the weight" in text
    assert f"peak |F| {1e3 * ph['force']['peak_magnitude_N']:.3g} mN" in text
    assert f"at r {1e3 * ph['deformation']['twist_station_m']:.3g} mm" in text
    assert "mean (" + ", ".join(f"{1e3 * x:.3g}" for x in ph["force"]["mean_N"]) + ") mN" in text
    assert text.count(" mW") == 9 and len(text.splitlines()) == 10
