"""Two-way hover: the BET's feedback, implicit coupling against the monolithic two-way solution."""
import json

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import harmonics
from flapfsi.orchestrator.master import Master
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.accuracy import reference_harmonics
from tests.support import REPO

pytestmark = [pytest.mark.slow]   # implicit two-way runs over several wingbeats

SCEN = REPO / "scenarios"


def variant(tmp_path, name, wingbeats, **replace):
    text = (SCEN / f"{name}.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("wingbeats = 25", f"wingbeats = {wingbeats}")
    for old, new in replace.items():
        old = old.replace("__", " ")
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}_{len(list(tmp_path.iterdir()))}.toml"
    path.write_text(text)
    return path


def run(path, hawkmoth_fmus, out):
    sc = load_scenario(path, FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    return sc, Master(sc).run(out)


def test_feedback_off_is_the_one_way_bet_bit_for_bit(tmp_path, hawkmoth_fmus):
    """two_way = false with q, dq, ddq connected: the BET ignores them; explicit, and implicit
    with rollbacks, both give exactly the one-way run."""
    one = run(variant(tmp_path, "hover", 3), hawkmoth_fmus, tmp_path / "one")[1]
    off = {"two_way = true": "two_way = false"}
    gs = run(variant(tmp_path, "hover_bilateral_explicit", 3, **off), hawkmoth_fmus, tmp_path / "gs")[1]
    imp = run(variant(tmp_path, "hover_bilateral", 3, **off), hawkmoth_fmus, tmp_path / "imp")[1]
    for col in ("aero.Q[1]", "aero.Q[2]", "aero.F_N", "structure.q[1]", "structure.q[2]", "structure.ddq[2]"):
        np.testing.assert_array_equal(gs.column(col), one.column(col), err_msg=col)
        np.testing.assert_array_equal(imp.column(col), one.column(col), err_msg=col)
    it = imp.column("coupling.iterations")[1:]
    assert it.max() <= 3 and it.mean() < 2.1     # after the first step: one sweep and one check


def test_implicit_two_way_matches_the_monolithic_two_way_solution(tmp_path, hawkmoth_fmus):
    """6 wingbeats at the default 100 steps: every q_k harmonic within 0.2 % (complex) of the
    monolithic two-way solution (before the BET's step means: 1.6 %, docs/accuracy.md)."""
    tolerance = 2e-3
    sc, res = run(variant(tmp_path, "hover_bilateral", 6), hawkmoth_fmus, tmp_path / "iqn")
    ref = reference_harmonics(sc)
    for k in range(2):
        h = harmonics(res.time, res.column(f"structure.q[{k + 1}]"), sc.period, (1, 3))
        for n in (1, 3):
            z = h["orders"][str(n)]["magnitude"] * np.exp(1j * h["orders"][str(n)]["phase"])
            assert abs(z - ref[k][n]) / abs(ref[k][n]) < tolerance, (k, n)
    s = res.summary["implicit"]
    assert s["not_converged"]["count"] == 0 and s["iterations"]["max"] <= 10
    summary = json.loads((tmp_path / "iqn" / "summary.json").read_text())
    assert summary["implicit"]["acceleration"] == "iqn-ils" and summary["implicit"]["iterations"]["mean"] > 1


def test_implicit_results_do_not_depend_on_the_acceleration(tmp_path, hawkmoth_fmus):
    runs = {name: run(variant(tmp_path, name, 2), hawkmoth_fmus, tmp_path / name)[1]
            for name in ("hover_bilateral", "hover_bilateral_aitken", "hover_bilateral_constant")}
    base = runs["hover_bilateral"]
    for name, r in runs.items():
        for col in ("structure.q[1]", "structure.q[2]", "aero.Q[2]"):
            a, b = r.column(col), base.column(col)
            assert np.abs(a - b).max() <= 1e-6 * np.abs(b).max(), (name, col)
    its = {n: r.summary["implicit"]["iterations"]["mean"] for n, r in runs.items()}
    assert its["hover_bilateral"] < its["hover_bilateral_aitken"] < its["hover_bilateral_constant"]


def test_the_accuracy_command_on_a_two_way_scenario(tmp_path, hawkmoth_fmus, capsys):
    """`flapfsi accuracy` on hover_bilateral compares with the monolithic two-way solution."""
    out = tmp_path / "acc"
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "accuracy", str(variant(tmp_path, "hover_bilateral", 4)),
                 "--steps", "50,100", "--orders", "2", "--out", str(out)]) == 0
    rows = [line.split("|")[1:-1] for line in (out / "accuracy.md").read_text().splitlines()
            if line.startswith("| 50 ") or line.startswith("| 100 ")]
    (n50, _, e50, *_), (n100, _, e100, _, _, order) = [[c.strip() for c in r] for r in rows]
    assert (n50, n100) == ("50", "100")
    # 1.4e-3 and 7.8e-4 measured: the two-way order is irregular this coarse (0.9, then 2.6 to 200)
    assert float(e100) < 1e-3 < float(e50) < 1e-2 and float(order) > 0.5, rows
    assert (out / "accuracy.png").stat().st_size > 0
