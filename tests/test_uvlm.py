"""UVLM tables (flapfsi.uvlm, Ptera Software): the projection of panel loads on the modes, the
solver set-up against classical results, the loads' signs against BET, a small hover table
replayed through the table FMU with the structure FMU unchanged, and bad settings refused."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from flapfsi.fmus.aero_table import read_table
from flapfsi.fmus.bet import AeroCoefficients, blade_elements, strip_loads
from flapfsi.fmus.kinematics import HarmonicKinematics
from flapfsi.fmus.wing import WingModel
from flapfsi.uvlm import (
    UvlmCase,
    UvlmError,
    UvlmLoads,
    UvlmSettings,
    _airplane,
    case_from_scenario,
    force_centre,
    solve,
)
from flapfsi.uvlm_tables import make_table

from .support import SCENARIOS, plate_wing

# On one pytest-xdist worker: Ptera Software takes 2-3 s to import, and in a new environment numba
# compiles its kernels in the first process that calls them (about 16 s); each worker did both.
# Imported where a test needs it, not at collection, which every worker does.
pytestmark = pytest.mark.xdist_group("ptera_software")

HAWKMOTH = WingModel.load(SCENARIOS / "wings" / "hawkmoth.npz")


def tapered_plate():
    """A tapered plate (chord 12 mm at the root, 6 mm at the tip, span 46 mm) with bending and
    torsion-like assumed modes."""
    return plate_wing(0.001, 0.047, [-0.004, -0.001], [0.008, 0.005],
                      [lambda x, y: (y - 0.001) ** 2, lambda x, y: (x - 0.002) * (y - 0.001)],
                      n_span=15, n_chord=7)


def panels_of(wing, nc, ns):
    """Centroids, areas and corners of the Ptera panels flapfsi builds for ``wing`` (wing frame = geometry axes
    at rest)."""
    import pterasoftware as ps
    plane = _airplane(ps, wing, UvlmSettings(chordwise=nc, spanwise=ns))
    panels = plane.wings[0].panels.ravel()
    corners = np.array([[p.Frpp_G_Cg, p.Flpp_G_Cg, p.Blpp_G_Cg, p.Brpp_G_Cg] for p in panels])
    return corners.mean(axis=1), np.array([p.area for p in panels]), corners


def gauss_planform(wing, f, n=40):
    """sum over a Gauss-Legendre grid of the planform (chordwise fraction s, span y) of f(x, y) dA."""
    g, w = np.polynomial.legendre.leggauss(n)
    y = wing.y_root + 0.5 * (g + 1) * wing.span
    s = 0.5 * (g + 1)
    Y, S = np.meshgrid(y, s, indexing="ij")
    XL, XT = wing.x_le(Y.ravel()).reshape(Y.shape), wing.x_te(Y.ravel()).reshape(Y.shape)
    X = XL + S * (XT - XL)
    W = np.outer(w, w) * 0.25 * wing.span * (XT - XL)
    return np.tensordot(W, f(X, Y, S), axes=([0, 1], [0, 1]))


@pytest.mark.parametrize("field", ["uniform", "linear in chord"])
def test_panel_loads_project_like_the_pressure_integral(field):
    """Eq. 16 with a distributed load: panel normal forces (pressure x area at the centroid) summed
    against the modes converge to the integral of pressure x mode shape over the planform, by
    Gauss quadrature, at second order in the panel size (midpoint rule)."""
    wing = tapered_plate()
    p0 = 3.0                                                                     # Pa
    dp = (lambda s: p0 + 0 * s) if field == "uniform" else (lambda s: p0 * (2.0 - 1.5 * s))
    exact = gauss_planform(wing, lambda X, Y, S: dp(S)[..., None] * wing.modes_at(X.ravel(), Y.ravel()).reshape(
        X.shape + (wing.n_modes,)))
    errors = []
    for nc, ns in ((4, 8), (8, 16), (16, 32)):
        c, area, _ = panels_of(wing, nc, ns)
        s = (c[:, 0] - wing.x_le(c[:, 1])) / (wing.x_te(c[:, 1]) - wing.x_le(c[:, 1]))
        loads = UvlmLoads(fractions=np.zeros(1), x=c[:, 0], y=c[:, 1], F_N=(dp(s) * area)[None, :], spanwise=ns)
        Q = wing.modal_forces_at(loads.x, loads.y, loads.F_N)[0]
        errors.append(np.abs(Q - exact).max() / np.abs(exact).max())
    assert errors[-1] < 2e-3, errors
    assert errors[0] / errors[-1] > 10, errors                 # 4x finer: ~16x smaller
    # the panels tile the planform exactly: their areas sum to its area
    c, area, _ = panels_of(wing, 6, 12)
    assert area.sum() == pytest.approx(gauss_planform(wing, lambda X, Y, S: np.ones_like(X)), rel=1e-9)


def test_panel_geometry_and_motion_follow_the_conventions():
    """The panels lie in the wing's planform at rest, and in the flapping solution the wing frame
    of docs/conventions.md (R = R_X(alpha) R_y(beta) R_z(gamma) about the hinge) carries them."""
    c, _, corners = panels_of(HAWKMOTH, 4, 8)
    y = corners[..., 1]
    assert np.all(corners[..., 2] == 0.0)
    assert np.all(corners[..., 0] >= HAWKMOTH.x_le(y.ravel()).reshape(y.shape) - 1e-12)
    assert np.all(corners[..., 0] <= HAWKMOTH.x_te(y.ravel()).reshape(y.shape) + 1e-12)
    loads = solve(_case(), UvlmSettings(chordwise=4, spanwise=8, wingbeats=2, steps_per_wingbeat=16))
    np.testing.assert_allclose(loads.x, c[:, 0], atol=1e-12)
    np.testing.assert_allclose(loads.y, c[:, 1], atol=1e-12)


def _case(wing=HAWKMOTH, rho=1.2, kinematics=None):
    k = kinematics or HarmonicKinematics()
    return UvlmCase(wing=wing, wing_digest="test", f=k.f, rho=rho, kinematics=k, source="test")


def test_general_kinematics_about_the_hinge():
    """Means and higher harmonics on every angle, on a wing whose root lies off the hinge (the
    tapered plate: root at y = 1 mm, leading edge 4 mm ahead of the hinge line): Ptera's wing,
    moved by flapfsi's custom spacing, is the wing frame of docs/conventions.md at every step (the
    panel centroids, taken back through R(t)^T, stay where they are at rest)."""
    from flapfsi.fmus.kinematics import FourierKinematics
    wing = tapered_plate()
    k = FourierKinematics({"f": 30.0, "alpha_mean": 0.1, "alpha0": 0.9, "alpha_3": 0.12, "phi_alpha_3": 0.4,
                           "beta_mean": -0.2, "beta0": 0.6, "phi_beta": 1.4, "beta_2": 0.15,
                           "gamma_mean": 0.05, "gamma0": 0.1, "phi_gamma": -0.7})
    case = _case(wing, kinematics=k)
    c, _, _ = panels_of(wing, 3, 6)
    import pterasoftware as ps

    from flapfsi.uvlm import _airplane, _base_and_amplitude, _movement
    eta0, _ = _base_and_amplitude(case)
    plane = _airplane(ps, wing, UvlmSettings(chordwise=3, spanwise=6), np.degrees(eta0))
    settings = UvlmSettings(chordwise=3, spanwise=6, wingbeats=2, steps_per_wingbeat=16)
    movement = _movement(ps, plane, case, settings, 0.3, 0.0, 0.0)
    from flapfsi.fmus.kinematics import rotation
    worst = 0.0
    for i, airplane in enumerate(movement.airplanes[0]):
        R = rotation(k.angles(i / (16 * k.f))[0])
        panels = airplane.wings[0].panels.ravel()
        centroids = np.array([(p.Frpp_G_Cg + p.Flpp_G_Cg + p.Blpp_G_Cg + p.Brpp_G_Cg) / 4 for p in panels]) @ R
        worst = max(worst, np.abs(centroids[:, :2] - c[:, :2]).max(), np.abs(centroids[:, 2]).max())
    assert worst < 1e-12, worst
    assert len(movement.airplanes[0]) == 32


def test_steady_lift_slope_of_a_rectangular_plate():
    """The wing as flapfsi builds it, steady at 4 deg (Ptera's steady ring VLM, same geometry code):
    a rectangular flat plate of aspect ratio 6 has a lift slope within 7 % of Helmbold's
    2 pi A / (2 + sqrt(A^2 + 4)) = 4.53 per rad, below it (a lifting surface of rectangular planform
    lies under the elliptic-loading formula: Katz and Plotkin's vortex lattice gives about 4.3)."""
    import pterasoftware as ps
    chord, A = 0.01, 6.0
    wing = plate_wing(0.0, A * chord, [0.0, 0.0], [chord, chord], [lambda x, y: y ** 2, lambda x, y: x * y])
    slopes = []
    for alpha in (2.0, 4.0):
        plane = _airplane(ps, wing, UvlmSettings(chordwise=8, spanwise=24))      # a problem takes its own airplane
        op = ps.operating_point.OperatingPoint(rho=1.2, vCg__E=10.0, alpha=alpha, beta=0.0)
        solver = ps.steady_ring_vortex_lattice_method.SteadyRingVortexLatticeMethodSolver(
            steady_problem=ps.problems.SteadyProblem(airplanes=[plane], operating_point=op))
        solver.run()
        CL = -solver.airplanes[0].forceCoefficients_W[2]
        slopes.append(CL / math.radians(alpha))
    helmbold = 2 * math.pi * A / (2 + math.sqrt(A * A + 4))
    assert slopes[0] == pytest.approx(slopes[1], rel=0.01)              # linear in alpha
    assert 0.93 * helmbold < slopes[1] < helmbold, (slopes, helmbold)


def test_hover_loads_have_the_bet_signs_and_size():
    """Same motion, same wing: the UVLM's total normal force has BET's sign at mid-stroke (t = 0,
    T/2: roll rate largest) and the same order of magnitude; its spanwise force centre lies inboard
    of BET's (tip loss), as the paper's CFD does (3.52 cm against BET 3.94)."""
    S = 24
    loads = solve(_case(), UvlmSettings(chordwise=4, spanwise=8, wingbeats=3, steps_per_wingbeat=S))
    el = blade_elements(HAWKMOTH, 20)
    k = HarmonicKinematics()
    for j in (0, S // 2):
        _, Om, dOm = k.state(j / (S * k.f))
        bet = strip_loads(el, AeroCoefficients(), Om, dOm)
        F_bet = float((bet.dF_N + bet.dF_AM).sum())
        F_uvlm = float(loads.F_N[S + j].sum())
        assert np.sign(F_uvlm) == np.sign(F_bet), (j, F_uvlm, F_bet)
        assert 0.2 < F_uvlm / F_bet < 2.0, (j, F_uvlm, F_bet)
    r_bet = float(np.mean([np.sum(el.r * np.abs(b)) / np.sum(np.abs(b)) for b in
                           [strip_loads(el, AeroCoefficients(), *k.state(t)[1:]).dF_N
                            for t in np.arange(S) / (S * k.f) + 0.01]]))
    r_uvlm = force_centre(loads)
    assert 0.5 * HAWKMOTH.y_tip < r_uvlm < r_bet, (r_uvlm, r_bet)


def test_measured_kinematics_table(tmp_path):
    """scenarios/hover_measured.toml (kinematics from a table): its case solves, and the table's
    header names the kinematics table."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    text = (SCENARIOS / "hover_measured.toml").read_text().replace('"wings/', f'"{SCENARIOS / "wings"}/').replace(
        '"kinematics/', f'"{SCENARIOS / "kinematics"}/')
    path = tmp_path / "measured.toml"
    path.write_text(text)
    case = case_from_scenario(load_scenario(path, FlapFsiLibrary(tmp_path / "fmus"), data_dirs=[SCENARIOS]))
    made = make_table(case, UvlmSettings(chordwise=3, spanwise=6, wingbeats=2, steps_per_wingbeat=16),
                      tmp_path / "t.csv")
    assert "kinematics: table" in made.path.read_text()
    t = read_table(made.path, HAWKMOTH)
    assert np.isfinite(t.at(np.linspace(0, 1, 9))[0]).all()


def test_forward_flight_runs_in_the_free_stream_minus_U(tmp_path):
    """Forward flight (scenarios/forward_flight.toml, U = (-1.35, 0, -0.5) m/s): the UVLM's free
    stream is -U, no hover approximation; the loads keep BET's sign at mid-stroke."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from flapfsi.uvlm import free_stream
    text = (SCENARIOS / "forward_flight.toml").read_text().replace('"wings/', f'"{SCENARIOS / "wings"}/')
    path = tmp_path / "ff.toml"
    path.write_text(text)
    case = case_from_scenario(load_scenario(path, FlapFsiLibrary(tmp_path / "fmus"), data_dirs=[SCENARIOS]))
    settings = UvlmSettings(chordwise=4, spanwise=8, wingbeats=3, steps_per_wingbeat=24)
    air, note = free_stream(case, settings)
    np.testing.assert_allclose(air, [1.35, 0.0, 0.5])
    assert "forward flight" in note
    loads = solve(case, settings)
    from flapfsi.fmus.kinematics import air_velocity
    el = blade_elements(HAWKMOTH, 20)
    k = HarmonicKinematics()
    for j in (0, 12):
        angles, Om, dOm = k.state(j / (24 * k.f))
        bet = strip_loads(el, AeroCoefficients(), Om, dOm, None, air_velocity(angles, case.U))
        assert np.sign(loads.F_N[24 + j].sum()) == np.sign((bet.dF_N + bet.dF_AM).sum())


@pytest.mark.slow
def test_without_ptera_software_the_command_says_what_to_install(tmp_path, hawkmoth_fmus, capsys, monkeypatch):
    import importlib.util

    from flapfsi.cli import main
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pterasoftware" else find_spec(name, *a))
    code = main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "table", "from-uvlm", str(SCENARIOS / "hover.toml"),
                 "--out", str(tmp_path / "t.csv")])
    assert code == 2 and "needs Ptera Software: pip install 'flapfsi[uvlm]'" in capsys.readouterr().err
    assert not (tmp_path / "t.csv").exists()


def test_small_hover_table_replays_through_the_table_fmu(tmp_path, hawkmoth_fmus):
    """flapfsi table from-uvlm on hover (coarse: 4 x 8 panels, 3 wingbeats of 24 steps), then
    scenarios/hover_uvlm.toml with that table: the structure FMU, unchanged, runs on it; the table
    FMU's Q_k at the samples equal the table's own projection; a second call takes the cache."""
    build = hawkmoth_fmus["bet"].parent
    table = tmp_path / "uvlm.csv"
    cmd = [sys.executable, "-m", "flapfsi.cli", "--build-dir", str(build), "table", "from-uvlm",
           str(SCENARIOS / "hover.toml"), "--panels", "4,8", "--wingbeats", "3", "--steps", "24",
           "--keep-unperiodic", "--out", str(table)]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    assert "solved in" in first.stdout and "r_F" in first.stdout
    # from the cache without importing Ptera Software (2.4 s of a 2.6 s call)
    second = subprocess.run([sys.executable, "-c", "import sys; from flapfsi.cli import main; code = main(sys.argv[1:]); "
                             "print('imported pterasoftware:', 'pterasoftware' in sys.modules); sys.exit(code)",
                             *cmd[3:]], capture_output=True, text=True, timeout=300)
    assert second.returncode == 0 and "from the cache" in second.stdout, second.stdout + second.stderr
    assert "imported pterasoftware: False" in second.stdout
    text = table.read_text()
    assert "# source: Ptera Software" in text and "# free stream: hover approximated" in text
    assert "# panels: 4 chordwise x 8 spanwise" in text
    scenario = (SCENARIOS / "hover_uvlm.toml").read_text().replace('"wings/', f'"{SCENARIOS / "wings"}/')
    scenario = scenario.replace('"tables/hover_uvlm.csv"', f'"{table}"')
    assert f'"{table}"' in scenario
    path = tmp_path / "hover_uvlm.toml"
    path.write_text(scenario)
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "flapfsi.cli", "--build-dir", str(build), "run", str(path),
                          "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    t = read_table(table, HAWKMOTH)
    frac = (data[:, 0] * 25.0) % 1.0
    Q_table, _ = t.at(frac)
    for k in (1, 2):
        np.testing.assert_allclose(data[:, header.index(f"aero.Q[{k}]")], Q_table[:, k - 1], rtol=1e-9,
                                   atol=1e-9 * np.abs(Q_table).max())
        q = summary["harmonics"][f"structure.q[{k}]"]["orders"]["1"]["magnitude"]
        assert np.isfinite(q) and q > 0
    # the same wing and kinematics through the BET: the same order of modal response
    bet_out = tmp_path / "bet"
    bet = subprocess.run([sys.executable, "-m", "flapfsi.cli", "--build-dir", str(build), "run",
                          str(SCENARIOS / "hover.toml"), "--out", str(bet_out)], capture_output=True, text=True, timeout=300)
    assert bet.returncode == 0, bet.stderr
    bet_h = json.loads((bet_out / "summary.json").read_text())["harmonics"]
    for k in (1, 2):
        ratio = (summary["harmonics"][f"structure.q[{k}]"]["orders"]["1"]["magnitude"]
                 / bet_h[f"structure.q[{k}]"]["orders"]["1"]["magnitude"])
        assert 0.2 < ratio < 3.0, (k, ratio)
    # Table 4 of BET, UVLM and a third run (here the UVLM again): each against the last
    from flapfsi.tables import compare
    text = compare(bet_out, out, out).splitlines()
    assert text[0] == f"A = {bet_out}" and text[2] == f"C = {out}"
    qa = bet_h["aero.Q[1]"]["orders"]["1"]["magnitude"]
    qc = summary["harmonics"]["aero.Q[1]"]["orders"]["1"]["magnitude"]
    assert text[8].startswith("A |w| % diff") and f"{100 * (qa - qc) / qc:.3g}" in text[8]
    assert text[12].startswith("B |w| % diff") and text[12].split()[4] == "0"
    # Fig. 8 with the UVLM's spanwise load beside BET's: its force centre is the table's
    span = tmp_path / "span"
    assert subprocess.run([sys.executable, "-m", "flapfsi.cli", "--build-dir", str(build), "run",
                           str(SCENARIOS / "hover_spanwise.toml"), "--out", str(span)],
                          capture_output=True, text=True, timeout=300).returncode == 0
    fig = subprocess.run([sys.executable, "-m", "flapfsi.cli", "plot", "--spanwise", str(span), "--uvlm", str(table),
                          "--out", str(tmp_path / "fig")], capture_output=True, text=True, timeout=300)
    assert fig.returncode == 0, fig.stderr
    from flapfsi.fmus.bet import spanwise_force_centre
    from flapfsi.tables import table_spanwise_load
    _, r, dF = table_spanwise_load(table)
    csv_text = (tmp_path / "fig" / "spanwise.csv").read_text().splitlines()
    column = csv_text[0].split(",").index("UVLM r_F [m] (time-averaged)")
    assert float(csv_text[1].split(",")[column]) == pytest.approx(spanwise_force_centre(r, dF), rel=1e-12)


def test_bad_settings_and_cases_are_refused(tmp_path):
    for kwargs, words in (({"chordwise": 0}, "chordwise = 0"), ({"spanwise": 1}, "spanwise = 1"),
                          ({"steps_per_wingbeat": 6}, "steps_per_wingbeat = 6"),
                          ({"advance_ratio": 0.0}, "advance_ratio = 0.0"), ({"wingbeats": 1}, "wingbeats = 1"),
                          ({"advance_ratio": float("nan")}, "advance_ratio = nan"),
                          ({"chordwise": 2.5}, "chordwise = 2.5")):
        with pytest.raises(UvlmError, match=words.replace("(", r"\(")):
            UvlmSettings(**kwargs).check()
    with pytest.raises(UvlmError, match="vacuum"):
        solve(_case(rho=0.0), UvlmSettings(chordwise=2, spanwise=4, wingbeats=2, steps_per_wingbeat=12))
    k = SCENARIOS / "hover.toml"
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    lib = FlapFsiLibrary(tmp_path / "fmus")
    cfd = SCENARIOS / "hover_cfd_table.toml"
    bad = tmp_path / "cfd.toml"
    bad.write_text(cfd.read_text().replace('"wings/', f'"{SCENARIOS / "wings"}/').replace(
        '"tables/', f'"{SCENARIOS / "tables"}/'))
    with pytest.raises(UvlmError, match=r"aero \(table\) has no aerodynamic model the studies can evaluate"):
        case_from_scenario(load_scenario(bad, lib, data_dirs=[SCENARIOS]))
    run = subprocess.run([sys.executable, "-m", "flapfsi.cli", "table", "from-uvlm", str(k), "--steps", "5",
                          "--out", str(tmp_path / "x.csv")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "--steps: expected a whole number from 12 to 400, got 5" in run.stderr
    assert not (tmp_path / "x.csv").exists()


def test_a_solve_of_hours_is_estimated_and_refused_unless_asked(tmp_path):
    """Issue 25: --panels 40,200 --wingbeats 60 --steps 400 --wake-wingbeats 0 printed no estimate
    and passed 1.7 GB in 60 s. The estimate follows docs/benchmarks.md's solves within a factor
    of 1.5; beyond 2 hours the command refuses before solving and writes nothing."""
    measured = [((4, 12, 40, 5), 7.4), ((6, 16, 40, 5), 15.9), ((6, 16, 80, 5), 85.0),
                ((6, 16, 120, 6), 347.0), ((8, 24, 60, 8), 186.0)]
    for (nc, ns, steps, wingbeats), seconds in measured:
        estimate = UvlmSettings(chordwise=nc, spanwise=ns, steps_per_wingbeat=steps, wingbeats=wingbeats,
                                wake_wingbeats=2).estimated_seconds()
        assert seconds / 1.5 < estimate < seconds * 1.5, (nc, ns, steps, wingbeats, estimate)
    run = subprocess.run([sys.executable, "-m", "flapfsi.cli", "table", "from-uvlm", str(SCENARIOS / "hover.toml"),
                          "--panels", "40,200", "--wingbeats", "60", "--steps", "400", "--wake-wingbeats", "0",
                          "--out", str(tmp_path / "u.csv")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "would take about" in run.stderr and "--allow-long" in run.stderr, run.stderr
    assert not list(tmp_path.iterdir())
