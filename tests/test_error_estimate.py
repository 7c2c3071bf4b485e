"""flapfsi run --estimate-error: Richardson estimates of each harmonic's error, against the true
error (the monolithic solution) on two wings."""
import json

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import as_complex
from flapfsi.orchestrator.recorder import read_results
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.accuracy import reference_harmonics, richardson
from tests.support import REPO, second_wing

SCEN = REPO / "scenarios"


@pytest.mark.parametrize("p", [1.0, 2.0, 3.0])
def test_richardson_recovers_a_known_expansion(p):
    X, C, D = 1.0 + 2.0j, 0.3 - 0.1j, 0.05j
    x = [X + C * h ** p + D * h ** (p + 2) for h in (0.1, 0.05, 0.025)]
    e = richardson(*x)
    assert e["order"] == pytest.approx(p, abs=0.01)
    assert e["absolute"] == pytest.approx(abs(x[0] - X), rel=0.01)
    assert e["relative"] == pytest.approx(e["absolute"] / abs(x[0]), rel=1e-12)


def test_richardson_says_when_it_cannot_tell():
    assert richardson(1.0, 1.1, 1.3) == {"absolute": None, "relative": None, "order": None}   # diverging
    assert richardson(2.0, 2.0, 2.0) == {"absolute": 0.0, "relative": 0.0, "order": None}     # converged
    assert richardson(0.0, 0.0, 0.0)["relative"] is None                                        # no scale


@pytest.mark.slow
@pytest.mark.parametrize("which", ["hawkmoth", "tapered"])
def test_estimate_error_against_the_true_error(tmp_path, hawkmoth_fmus, capsys, which):
    """Hover in air, 50 steps per wingbeat (refined to 100, 200): each q_k harmonic's estimate
    within a factor 2 of its error against the monolithic solution wherever that error is 1e-4 or
    more. Below about 2e-5 the refinements reach the floor of the stroke-reversal band
    (docs/accuracy.md) and no estimate can be asymptotic: those are only required to be found."""
    text = (SCEN / "hover.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("wingbeats = 25", "wingbeats = 10").replace("steps_per_wingbeat = 100", "steps_per_wingbeat = 50")
    if which == "tapered":
        text = text.replace(str(SCEN / "wings" / "hawkmoth.npz"), str(second_wing(tmp_path)))
    path = tmp_path / "hover.toml"
    path.write_text(text)
    build = hawkmoth_fmus["bet"].parent
    assert main(["--build-dir", str(build), "run", str(path), "--out", str(tmp_path / "run"), "--estimate-error"]) == 0
    out = capsys.readouterr().out
    assert "error 3 (order)" in out and "from 50, 100, 200 steps per wingbeat" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    estimate = summary["error_estimate"]
    assert estimate["steps_per_wingbeat"] == [50, 100, 200]
    for n in (100, 200):                   # the refined runs are kept, whole
        names, rows = read_results(tmp_path / "run" / "error_estimate" / f"steps_{n}")
        assert rows.shape[0] == 10 * n + 1 and np.isfinite(rows).all()
    ref = reference_harmonics(load_scenario(path, FlapFsiLibrary(build)))
    worst_true = worst_estimate = 0.0
    for k in range(2):
        X = as_complex(summary["harmonics"][f"structure.q[{k + 1}]"])
        for n in (1, 3):
            true = abs(X[n] - ref[k][n]) / abs(ref[k][n])
            est = estimate["harmonics"][f"structure.q[{k + 1}]"][str(n)]
            print(which, k, n, true, est)
            assert est["relative"] is not None and est["order"] > 1.5, (k, n, true, est)
            if true >= 1e-4:
                assert 0.5 < est["relative"] / true < 2, (k, n, true, est)
            worst_true, worst_estimate = max(worst_true, true), max(worst_estimate, est["relative"])
    assert 0.5 < worst_estimate / worst_true < 2


def test_an_interrupt_during_the_refinements_leaves_the_run_whole(tmp_path, hawkmoth_fmus):
    import os
    import signal
    import subprocess
    import sys
    import time
    text = (SCEN / "hover.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    (tmp_path / "hover.toml").write_text(text)
    out = tmp_path / "run"
    child = subprocess.Popen(
        [sys.executable, "-m", "flapfsi.cli", "--build-dir", str(hawkmoth_fmus["bet"].parent), "run",
         str(tmp_path / "hover.toml"), "--out", str(out), "--estimate-error"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    refining = out / "error_estimate" / "steps_200" / "results.csv.part"
    deadline = time.monotonic() + 120
    while not refining.exists() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 130, err
    assert "error estimate abandoned; the run itself is complete" in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and "error_estimate" not in summary
    assert read_results(out)[1].shape[0] == 2501
    assert json.loads((out / "error_estimate" / "steps_200" / "summary.json").read_text())["status"] == "interrupted"
    assert not os.path.exists(out / "summary.json.part")
