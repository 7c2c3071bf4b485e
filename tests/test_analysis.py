"""Floquet and harmonic balance against closed forms; the hover scenario's periodic analysis."""
import math

import numpy as np
import pytest

from flapfsi.studies.analysis import fourier, harmonic_balance, monodromy, multipliers, verdict

T = 2 * math.pi


def mathieu_traces(deltas: np.ndarray, eps: float, steps: int = 1500) -> np.ndarray:
    """tr M for x'' + (delta + eps cos t) x = 0 over t in [0, 2 pi], for many delta at once."""
    t = T * np.arange(2 * steps + 1) / (2 * steps)
    M = monodromy(deltas[:, None] + eps * np.cos(t)[None, :], np.zeros(deltas.size), T)
    return np.trace(M, axis1=1, axis2=2)


def boundary(lo: float, hi: float, eps: float) -> float:
    """The delta in [lo, hi] where |tr M| crosses 2 (a transition curve): two rounds of a
    201-point scan, the second inside the bracket the first found."""
    for _ in range(2):
        d = np.linspace(lo, hi, 201)
        f = np.abs(mathieu_traces(d, eps)) - 2.0
        i = np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:]))
        assert i.size == 1, (lo, hi)
        lo, hi = d[i[0]], d[i[0] + 1]
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("eps", [0.05, 0.1])
def test_mathieu_first_tongue_matches_ince_strutt(eps):
    """delta = 1/4 -+ eps/2 - eps^2/8 + O(eps^3) bound the principal (period 2T) tongue."""
    lower, upper = 0.25 - eps / 2 - eps ** 2 / 8, 0.25 + eps / 2 - eps ** 2 / 8
    assert boundary(0.25 - eps, 0.25, eps) == pytest.approx(lower, abs=eps ** 3)
    assert boundary(0.25, 0.25 + eps, eps) == pytest.approx(upper, abs=eps ** 3)
    t = T * np.arange(8001) / 8000
    inside = multipliers(monodromy((0.25 + eps * np.cos(t))[None, :], np.zeros(1), T))[0]
    assert "parametric resonance" in verdict(inside, 0.25) and "2T" in verdict(inside, 0.25)
    outside = multipliers(monodromy((upper + 0.02 + eps * np.cos(t))[None, :], np.zeros(1), T))[0]
    assert verdict(outside, upper + 0.02) == "stable"


def test_mathieu_second_tongue_and_negative_stiffness():
    eps = 0.3
    assert boundary(0.9, 1.0, eps) == pytest.approx(1 - eps ** 2 / 12, abs=eps ** 4)
    assert boundary(1.0, 1.1, eps) == pytest.approx(1 + 5 * eps ** 2 / 12, abs=eps ** 4)
    assert boundary(-0.2, 0.05, eps) == pytest.approx(-eps ** 2 / 2, abs=eps ** 4)
    t = T * np.arange(8001) / 8000
    mu = multipliers(monodromy((-0.5 + 0.1 * np.cos(t))[None, :], np.zeros(1), T))[0]
    assert verdict(mu, -0.5).startswith("unstable: negative mean stiffness")


def test_damping_shrinks_the_multipliers_by_liouville():
    """|mu_1 mu_2| = exp(-c T) for q'' + c q' + g(t) q = 0."""
    t = T * np.arange(8001) / 8000
    mu = multipliers(monodromy((0.25 + 0.1 * np.cos(t))[None, :], np.array([0.03]), T))[0]
    assert abs(mu[0] * mu[1]) == pytest.approx(math.exp(-0.03 * T), rel=1e-9)


def test_harmonic_balance_of_a_forced_damped_oscillator():
    """g = w0^2 constant, f = F1 cos(w t) + F3 sin(3 w t): each harmonic by its transfer function."""
    w, w0, c, F1, F3, N = 2 * math.pi * 25, 2 * math.pi * 59, 40.0, 3.0, 0.7, 5
    t = (1 / 25) * np.arange(256) / 256
    f = F1 * np.cos(w * t) + F3 * np.sin(3 * w * t)
    g = np.full_like(t, w0 ** 2)
    Q = harmonic_balance(fourier(g[:, None], 2 * N)[:, 0], fourier(f[:, None], N)[:, 0], c, w, N)
    H = lambda W: 1 / (w0 ** 2 - W ** 2 + 1j * c * W)
    assert 2 * Q[N + 1] == pytest.approx(F1 * H(w), rel=1e-12)
    assert 2 * Q[N + 3] == pytest.approx(-1j * F3 * H(3 * w), rel=1e-12)
    assert abs(Q[N]) < 1e-12 and abs(Q[N + 2]) < 1e-12


# --- the hover scenarios ---------------------------------------------------------------------
import json  # noqa: E402

from flapfsi.cli import main  # noqa: E402
from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402
from flapfsi.studies.accuracy import convergence_study  # noqa: E402
from tests.support import REPO  # noqa: E402


def hover(name, hawkmoth_fmus):
    return load_scenario(REPO / "scenarios" / f"{name}.toml", FlapFsiLibrary(hawkmoth_fmus["bet"].parent))


def test_analyze_hover(hawkmoth_fmus, tmp_path, capsys):
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "analyze",
                 str(REPO / "scenarios" / "hover.toml"), "--out", str(tmp_path)]) == 0
    a = json.loads((tmp_path / "analysis.json").read_text())
    assert a["harmonics"] == 5 and a["stable"]
    for mode in a["modes"].values():
        assert max(mode["relative_difference"].values()) < 0.01          # HB with 5 harmonics: < 1 %
        conv = {r["harmonics"]: max(r["relative_difference"].values()) for r in mode["convergence"]}
        assert conv[1] > 0.5 and conv[3] < 0.01 and conv[7] <= conv[3]  # 3w needs N >= 3
    assert [f["verdict"] for f in a["floquet"]] == ["stable", "stable"]
    out = capsys.readouterr().out
    assert "harmonic balance (5 harmonics)" in out and "mode 2: max |multiplier|" in out


def test_stability_map_and_run_warning(hawkmoth_fmus, tmp_path, capsys):
    build = str(hawkmoth_fmus["bet"].parent)
    png = tmp_path / "map.png"
    assert main(["--build-dir", build, "stability-map", str(REPO / "scenarios" / "hover_vacuum.toml"),
                 "--x", "kinematics.f=10:120:12", "--y", "kinematics.alpha0=0:170:9:deg",
                 "--steps", "400", "--out", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out
    fractions = [float(line.split("on ")[1].split(" %")[0]) for line in out.splitlines() if "unstable on" in line]
    assert len(fractions) == 2 and all(0 < f < 100 for f in fractions)
    # a wingbeat at 120 Hz with 150 deg of roll lies deep in the divergent region: run warns
    text = (REPO / "scenarios" / "hover_vacuum.toml").read_text()
    text = text.replace("f = 25.0", "f = 120.0").replace('alpha0 = "60 deg"', 'alpha0 = "150 deg"')
    text = text.replace("wingbeats = 25", "wingbeats = 2").replace("wings/", str(REPO / "scenarios" / "wings") + "/")
    (tmp_path / "fast.toml").write_text(text)
    main(["--build-dir", build, "run", str(tmp_path / "fast.toml"), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert "warning" in err and "mode 1: unstable: negative mean stiffness" in err


@pytest.mark.slow
def test_cosimulation_order_in_vacuum(hawkmoth_fmus):
    """The structure's quadratic input interpolation makes the coupling third order for smooth
    forcing (vacuum); air, on two wings, is tests/test_accuracy_targets.py."""
    vac = convergence_study(hover("hover_vacuum", hawkmoth_fmus), steps=(50, 100, 200), input_orders=(2,))
    assert all(r["observed_order"] > 2.7 for r in vac[1:])
    assert vac[1]["magnitude_pct"] < 0.5 and vac[1]["phase_rad"] < 0.01
