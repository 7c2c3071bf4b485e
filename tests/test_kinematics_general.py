"""General periodic kinematics and forward flight: Fourier series and measured tables against
rotation matrices, BET strips with the air's velocity by hand, and forward flight co-simulated
against the monolithic solution on two wings."""
import math

import fmpy
import numpy as np
import pytest

from flapfsi.fmus.aero_table import TableError
from flapfsi.fmus.bet import AeroCoefficients, blade_elements, strip_loads
from flapfsi.fmus.kinematics import (
    FourierKinematics,
    HarmonicKinematics,
    air_velocity,
    fourier_table,
    kinematics_table,
    rotation,
    series,
)
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import as_complex, harmonics
from flapfsi.orchestrator.master import Master
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.accuracy import reference_harmonics
from tests.support import REPO, hand_strip, linear_modes, plate_wing, second_wing

SCEN = REPO / "scenarios"
MEASURED_LIKE = FourierKinematics({     # several harmonics, means and yaw: nothing special about hover
    "f": 26.0, "alpha_mean": 0.12, "alpha0": 1.0, "phi_alpha": 0.1, "alpha_2": 0.08, "phi_alpha_2": -0.4,
    "alpha_3": 0.05, "phi_alpha_3": 1.1, "beta_mean": -0.05, "beta0": 0.7, "phi_beta": 1.6, "beta_3": 0.12,
    "phi_beta_3": 0.3, "gamma_mean": 0.02, "gamma0": 0.1, "phi_gamma": -0.7, "gamma_2": 0.04, "phi_gamma_2": 2.0})


def R_complex(a, b, g):
    """R_X(a) R_y(b) R_z(g) for complex angles (the complex step)."""
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    Ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    Rz = np.array([[cg, -sg, 0], [sg, cg, 0], [0, 0, 1]])
    return Rx @ Ry @ Rz


def fourier_angles(k: FourierKinematics, t):
    """The three angles of ``k`` at a (complex) time, from the series alone."""
    return [series(k.f, *terms, t, np)[0] for terms in k._terms]


def omega_reference(angles_of, t, eps=1e-30):
    """vee(R^T dR/dt), dR/dt by the complex step: exact to round-off."""
    R = R_complex(*[np.real(a) for a in angles_of(complex(t, 0))]).real
    dR = R_complex(*angles_of(complex(t, eps))).imag / eps
    W = R.T @ dR
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def derivative6(fn, t, h):
    """Sixth-order central difference."""
    w = np.array([-1, 9, -45, 0, 45, -9, 1]) / 60.0
    return sum(wi * fn(t + (i - 3) * h) for i, wi in enumerate(w)) / h


def test_one_harmonic_is_the_paper_sine_bit_for_bit():
    hover, general = HarmonicKinematics(), FourierKinematics()
    for t in np.linspace(0.0, 0.1, 41):
        assert general.state(t) == hover.state(t)


def test_fourier_omega_and_domega_match_the_rotation_matrix():
    k = MEASURED_LIKE
    T = 1 / k.f
    for t in np.linspace(0.0, T, 13):
        _, Omega, dOmega = k.state(t)
        ref = omega_reference(lambda tc: fourier_angles(k, tc), t)
        np.testing.assert_allclose(Omega, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        dref = derivative6(lambda x: omega_reference(lambda tc: fourier_angles(k, tc), x), t, 2e-5)
        np.testing.assert_allclose(dOmega, dref, rtol=1e-9, atol=1e-9 * np.abs(dref).max())


def test_table_kinematics_follow_the_spline_and_its_exact_derivatives(tmp_path):
    """A table sampled from the Fourier kinematics: exact at its nodes, C2 across the wrap, and
    Omega within the cubic spline's interpolation error of the series it was sampled from."""
    k = MEASURED_LIKE
    s, deg = fourier_table(k, samples=200)
    path = tmp_path / "kin.csv"
    path.write_text("# source: sampled from a Fourier series\nwingbeat_fraction,alpha,beta,gamma\n"
                    + "".join(",".join(repr(float(v)) for v in (a, *row)) + "\n" for a, row in zip(s, deg)))
    table = kinematics_table(path, k.f)
    angles, _, _ = table.angles(s / k.f, np)
    np.testing.assert_allclose(np.degrees(np.column_stack(angles)), deg, rtol=0, atol=1e-9)   # exact at nodes
    eps = 1e-9                                 # C2 across the end of the wingbeat
    before, after = table.spline.derivatives(np.array([1 - eps])), table.spline.derivatives(np.array([eps]))
    for d_before, d_after in zip(before, after):
        np.testing.assert_allclose(d_before, d_after, rtol=1e-6, atol=1e-6)
    # the spline's error: h^4 |f''''| 5/384 in the angles, about h^3 |f''''| / 24 in the rates
    w3 = 2 * math.pi * 3 * k.f
    bound = (1 / 200) ** 3 / 24 * (2 * math.pi * 3) ** 4 * 1.0 * k.f + 1e-9
    for t in np.linspace(0.0, 1 / k.f, 17):
        _, Om_t, _ = table.state(t)
        _, Om_f, _ = k.state(t)
        assert np.abs(np.array(Om_t) - np.array(Om_f)).max() < 2 * bound, (t, bound)
    assert bound < 2e-3 * w3                   # a tight bound, not a vacuous one


def test_air_velocity_is_minus_R_transpose_U():
    angles = (0.7, -0.3, 0.2)
    U = np.array([-1.4, 0.3, 0.2])
    V = air_velocity(angles, U)
    np.testing.assert_allclose(V, -(R_complex(*angles).real.T @ U), rtol=1e-14)
    np.testing.assert_allclose(rotation(angles) @ np.array(V), -U, rtol=1e-14)
    assert air_velocity(angles, (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("V_inf", [(1.3, 0.4, -0.6), (-2.0, 0.0, 0.9)])
def test_bet_strips_with_the_air_velocity_by_hand(fmus_for, V_inf):
    wing = plate_wing(0.0, 0.05, [-0.003, -0.003], [0.009, 0.009], [lambda x, y: y, lambda x, y: x + 0.2 * y])
    phi = linear_modes(wing)
    Omega, dOmega = (80.0, -30.0, 60.0), (5000.0, -2000.0, 900.0)
    Q_hand, F_hand = np.zeros(2), 0.0
    for r in (0.0125, 0.0375):
        h = hand_strip(r, 0.025, -0.003, 0.009, Omega, dOmega, V_inf=V_inf)
        dF = h["dFN"] + h["dFAM"]
        Q_hand += dF * (phi[:, 0] + phi[:, 1] * h["x_cp"] + phi[:, 2] * r)
        F_hand += dF
    start = {f"Omega[{i + 1}]": v for i, v in enumerate(Omega)} | {f"dOmega[{i + 1}]": v for i, v in enumerate(dOmega)}
    start |= {f"V_inf[{i + 1}]": v for i, v in enumerate(V_inf)} | {"n_strips": 2}
    res = fmpy.simulate_fmu(str(fmus_for(wing, "bet")), stop_time=1e-3, step_size=1e-3, start_values=start)
    np.testing.assert_allclose([res[0]["Q[1]"], res[0]["Q[2]"]], Q_hand, rtol=1e-9)
    assert res[0]["F_N"] == pytest.approx(F_hand, rel=1e-12)
    el = blade_elements(wing, 2)                           # the spanwise part of V_inf plays no part
    a = strip_loads(el, AeroCoefficients(), Omega, dOmega, None, V_inf)
    b = strip_loads(el, AeroCoefficients(), Omega, dOmega, None, (V_inf[0], 7.0, V_inf[2]))
    np.testing.assert_array_equal(a.dF_N, b.dF_N)


def forward(tmp_path, name="hover", U="-1.4", wingbeats=8, wing=None, steps=100):
    """A forward-flight copy of a hover scenario: the hinge at U_X = U m/s, V_inf connected."""
    text = (SCEN / f"{name}.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("wingbeats = 25", f"wingbeats = {wingbeats}")
    text = text.replace("steps_per_wingbeat = 100", f"steps_per_wingbeat = {steps}")
    text = text.replace('phi_gamma = 0.0 }', f'phi_gamma = 0.0, "U[1]" = {U} }}')
    text = text.replace('  "kinematics.dOmega -> aero.dOmega",', '  "kinematics.dOmega -> aero.dOmega",\n'
                                                                  '  "kinematics.V_inf -> aero.V_inf",')
    if wing is not None:
        text = text.replace(str(SCEN / "wings" / "hawkmoth.npz"), str(wing))
    path = tmp_path / f"{name}_U{U}_{wingbeats}.toml"
    path.write_text(text)
    return path


def test_zero_forward_speed_is_hover_bit_for_bit(tmp_path, hawkmoth_fmus):
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    ff = Master(load_scenario(forward(tmp_path, U="0.0", wingbeats=2), library)).run(tmp_path / "ff")
    text = (SCEN / "hover.toml").read_text().replace("wings/", str(SCEN / "wings") + "/").replace("wingbeats = 25",
                                                                                             "wingbeats = 2")
    (tmp_path / "h.toml").write_text(text)
    hover = Master(load_scenario(tmp_path / "h.toml", library)).run(tmp_path / "hover")
    for col in hover.columns:
        np.testing.assert_array_equal(ff.column(col), hover.column(col), err_msg=col)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["hawkmoth", "tapered"])
@pytest.mark.parametrize("scenario, tolerance", [("hover", (0.005, 0.01)), ("hover_bilateral", (0.01, 0.02))])
def test_forward_flight_matches_the_monolithic_solution(tmp_path, hawkmoth_fmus, which, scenario, tolerance):
    """Advance ratio about 0.25 (U = 1.4 m/s against a mean wingtip speed of 5.7 m/s): the
    co-simulated q_k at w and 3w against the monolithic solution over the same 6 wingbeats from
    rest, one-way (0.5 %, 0.01 rad) and two-way (1 %)."""
    wing = None if which == "hawkmoth" else second_wing(tmp_path)
    sc = load_scenario(forward(tmp_path, scenario, wingbeats=6, wing=wing), FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    res = Master(sc).run(tmp_path / "run")
    ref = reference_harmonics(sc)
    for k in range(2):
        z = as_complex(harmonics(res.time, res.column(f"structure.q[{k + 1}]"), sc.period, (1, 3)))
        for n in (1, 3):
            mag = abs(abs(z[n]) / abs(ref[k][n]) - 1)
            phase = abs(np.angle(z[n] / ref[k][n]))
            assert mag < tolerance[0] and phase < tolerance[1], (which, scenario, k, n, mag, phase)


def test_forward_flight_breaks_the_stroke_symmetry(tmp_path, hawkmoth_fmus):
    """In hover the upstroke mirrors the downstroke (beta is odd over half a wingbeat) and Q_k has
    odd harmonics only. Flying along X, the roll axis, keeps that mirror symmetry; a flight
    direction inclined to it (a stroke plane tilted against the path, U_Z != 0) breaks it, and
    the even harmonics appear."""
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    out = {}
    for U, extra in (("0.0", ""), ("-1.4", ""), ("-1.4", ', "U[3]" = -0.5')):
        path = forward(tmp_path, U=U, wingbeats=4)
        path.write_text(path.read_text().replace(f'"U[1]" = {U} }}', f'"U[1]" = {U}{extra} }}'))
        res = Master(load_scenario(path, library)).run(tmp_path / f"run{U}{bool(extra)}")
        out[U + extra] = harmonics(res.time, res.column("aero.Q[1]"), 0.04, (1, 2, 3))["orders"]
    along_x, inclined = out["-1.4"], out['-1.4, "U[3]" = -0.5']
    # Zero to round-off: hover's reversals fall on samples, where the stroke-reversal rule of
    # docs/conventions.md keeps the load independent of the sign of 1e-14 (without it, 1e-4).
    for h in (out["0.0"], along_x):
        assert h["2"]["magnitude"] < 1e-9 * h["1"]["magnitude"]
    assert inclined["2"]["magnitude"] > 0.05 * inclined["1"]["magnitude"]


@pytest.mark.parametrize("body, words", [
    ("wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 5},{60 * math.sin(i)},0,0\n" for i in range(5)),
     "5 samples: a wingbeat needs at least 8"),
    ("wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{(i if i != 4 else 2) / 10},{60 * math.sin(i)},0,0\n"
                                                      for i in range(10)), "not increasing"),
    ("wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 9},{60 * math.sin(2 * math.pi * i / 9)},0,0\n"
                                                      for i in range(10)), "outside [0, 1)"),
    ("wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 12},{1.0 * math.sin(2 * math.pi * i / 12)},0.7,0\n"
                                                      for i in range(12)), "these look like radians"),
    ("wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 12},{5 * i},30,0\n" for i in range(12)),
     "not periodic: alpha jumps from 55 to 0 deg"),
    ("wingbeat_fraction,alpha,beta\n0,1,2\n", "missing column"),
    # issue 25: kinematics check passed 1e9 deg
    ("wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 12},{1e9 * math.sin(2 * math.pi * i / 12)},30,0\n"
                                                      for i in range(12)), "beyond +-360 deg"),
    ("# units: radians\nwingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 12},{60 * math.sin(2 * math.pi * i / 12)},30,0\n"
                                                                        for i in range(12)), "'# units:' must be degrees"),
])
def test_bad_kinematics_tables_are_refused(tmp_path, body, words):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(TableError) as err:
        kinematics_table(path, 25.0)
    assert words in str(err.value) and str(path) in str(err.value)


def test_small_angles_in_degrees_are_read_when_the_table_says_so(tmp_path):
    """Issue 25: a genuine +-3 deg table was refused as radians; '# units: degrees' says what it is."""
    body = "wingbeat_fraction,alpha,beta,gamma\n" + "".join(f"{i / 12},{3 * math.sin(2 * math.pi * i / 12)},1,0\n"
                                                           for i in range(12))
    path = tmp_path / "small.csv"
    path.write_text(body)
    with pytest.raises(TableError, match="'# units: degrees' line"):
        kinematics_table(path, 25.0)
    path.write_text("# units: degrees\n" + body)
    k = kinematics_table(path, 25.0)
    angles, _, _ = k.angles(0.25 / 25.0)
    assert math.degrees(angles[0]) == pytest.approx(3.0, rel=1e-12)


@pytest.mark.slow
@pytest.mark.integration
def test_a_forward_speed_sweep_on_dask_resumes(tmp_path, hawkmoth_fmus):
    """A sweep over the hinge's velocity as a whole vector, interrupted after one case and resumed;
    its advance-ratio figure plots what the cases computed."""
    import csv

    from flapfsi.orchestrator.sweep import load_sweep, run_sweep
    from flapfsi.sweeps import advance_ratio_plot
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    base = (SCEN / "forward_flight.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    (tmp_path / "ff.toml").write_text(base.replace("wingbeats = 25", "wingbeats = 3"))
    (tmp_path / "sweep.toml").write_text('base = "ff.toml"\n[sweep]\nmode = "one-at-a-time"\n[sweep.parameters]\n'
                                         '"kinematics.U" = [[0.0, 0.0, 0.0], [-2.0, 0.0, -0.7]]\n')
    first = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1, stop_after=1)
    assert first["interrupted"] and first["done"] == 1
    second = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1)
    assert second["skipped"] == 1 and second["done"] == 2
    png = advance_ratio_plot(tmp_path / "out", library)
    plotted = np.loadtxt(tmp_path / "out" / "advance_ratio.csv", delimiter=",", skiprows=1)
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    assert png.exists() and plotted.shape[0] == 3
    np.testing.assert_allclose(plotted[:, 0], [0.0, math.hypot(1.35, 0.5) / 5.6549, math.hypot(2.0, 0.7) / 5.6549],
                               rtol=1e-3)
    hover = next(r for r in rows if r.get("param:kinematics.U") == "[0.0, 0.0, 0.0]")
    assert float(hover["aero.Q[1]|2w|mag"]) < 1e-9 * float(hover["aero.Q[1]|1w|mag"])   # see the test above
    assert plotted[-1, 2] == pytest.approx(max(float(r["aero.Q[1]|2w|mag"]) for r in rows))


def test_a_kinematics_table_shipped_in_the_fmu_and_swept(tmp_path, hawkmoth_wing):
    """``flapfsi build --kinematics-table``: the driver uses the shipped table when its table
    parameter is empty; a sweep varies the table file itself."""
    from flapfsi.fmus.build import build_fmus
    from flapfsi.orchestrator.sweep import load_sweep
    table = SCEN / "kinematics" / "synthetic_hover.csv"
    built = build_fmus(SCEN / "wings" / "hawkmoth.npz", tmp_path / "fmus", roles=["kinematics"], kinematics_table=table)
    res = fmpy.simulate_fmu(str(built["kinematics"]), stop_time=0.04, step_size=4e-4, output_interval=4e-4)
    kin = kinematics_table(table, 25.0)
    for row in res[::17]:
        angles, Omega, _ = kin.state(row["time"])
        np.testing.assert_allclose([row["alpha"], row["beta"], row["gamma"]], angles, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose([row[f"Omega[{i}]"] for i in (1, 2, 3)], Omega, rtol=1e-12, atol=1e-12)
    (tmp_path / "t2.csv").write_text(table.read_text())
    (tmp_path / "base.toml").write_text((SCEN / "hover_measured.toml").read_text().replace(
        "wings/", str(SCEN / "wings") + "/").replace("kinematics/", str(SCEN / "kinematics") + "/"))
    (tmp_path / "sweep.toml").write_text('base = "base.toml"\n[sweep]\nmode = "one-at-a-time"\n[sweep.parameters]\n'
                                         '"kinematics.table" = ["t2.csv"]\n')
    sweep = load_sweep(tmp_path / "sweep.toml")
    assert sweep.values_of(1) == {"kinematics.table": str(tmp_path / "t2.csv")}


@pytest.mark.slow
def test_harmonic_balance_and_floquet_in_forward_flight(tmp_path, hawkmoth_fmus, capsys):
    """The periodic analyses take the forward-flight forcing: harmonic balance agrees with the
    monolithic time domain, and the Floquet verdicts are given."""
    import json

    from flapfsi.cli import main
    path = forward(tmp_path, U="-1.35", wingbeats=25)
    path.write_text(path.read_text().replace('"U[1]" = -1.35 }', '"U[1]" = -1.35, "U[3]" = -0.5 }'))
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "analyze", str(path), "--out", str(tmp_path / "a")]) == 0
    a = json.loads((tmp_path / "a" / "analysis.json").read_text())
    assert a["stable"] and [f["verdict"] for f in a["floquet"]] == ["stable", "stable"]
    for mode in a["modes"].values():
        assert max(mode["relative_difference"].values()) < 0.01


@pytest.mark.slow
def test_table_kinematics_hover_matches_the_monolithic_solution(tmp_path, hawkmoth_fmus):
    """scenarios/hover_measured.toml (kinematics from a table) against the monolithic solution at
    its 100 steps per wingbeat: 0.5 % and 0.01 rad on q_k at w and 3w (0.10 %, 3e-4 rad over 6
    wingbeats, as over 25). The centre of pressure jumps four times a wingbeat inside steps; the BET's step
    means integrate across (with sampled Q: 0.85 % and 0.0095 rad; docs/accuracy.md)."""
    text = (SCEN / "hover_measured.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("kinematics/", str(SCEN / "kinematics") + "/").replace("wingbeats = 25", "wingbeats = 6")
    (tmp_path / "m.toml").write_text(text)
    sc = load_scenario(tmp_path / "m.toml", FlapFsiLibrary(hawkmoth_fmus["bet"].parent), data_dirs=[SCEN])
    res = Master(sc).run(tmp_path / "run")
    ref = reference_harmonics(sc)
    for k in range(2):
        z = as_complex(harmonics(res.time, res.column(f"structure.q[{k + 1}]"), sc.period, (1, 3)))
        for n in (1, 3):
            assert abs(abs(z[n]) / abs(ref[k][n]) - 1) < 0.005 and abs(np.angle(z[n] / ref[k][n])) < 0.01, (k, n)
