"""The master on toy FMUs with exact answers, scenario checking, and failures mid-run."""
import json
import textwrap

import numpy as np
import pytest
from pythonfmu.builder import FmuBuilder

from flapfsi.cli import main
from flapfsi.orchestrator.graph import stepping_order
from flapfsi.orchestrator.harmonics import harmonics
from flapfsi.orchestrator.master import Master, RunError
from flapfsi.orchestrator.scenario import ScenarioError, load_scenario
from tests.support import TOY_FMUS


@pytest.fixture(scope="module")
def toys(tmp_path_factory):
    out = tmp_path_factory.mktemp("toys")
    return {name: FmuBuilder.build_FMU(TOY_FMUS / f"flapfsi_toy_{name}.py", dest=out)
            for name in ("clock", "accumulator")}


def toy_scenario(tmp_path, toys, scheme="gauss-seidel", extra="", steps=10, gain=1.5):
    # The accumulator is declared first: the stepping order must come from the connections.
    text = textwrap.dedent(f"""
        title = "toy"
        [fmus.acc]
        fmu = "{toys['accumulator']}"
        [fmus.clock]
        fmu = "{toys['clock']}"
        parameters = {{ gain = {gain} }}
        [time]
        stop = {steps * 0.1}
        step = 0.1
        [coupling]
        scheme = "{scheme}"
        connections = ["clock.y -> acc.u"]
        {extra}
    """)
    path = tmp_path / "toy.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_toy_system_exact_answer(tmp_path, toys, scheme):
    """x_N = h * sum of the inputs seen: u = gain*t_k (Jacobi, start of step) or gain*t_{k+1}
    (Gauss-Seidel, the clock has already stepped)."""
    sc = load_scenario(toy_scenario(tmp_path, toys, scheme))
    result = Master(sc).run(tmp_path / "run")
    h, gain, N = 0.1, 1.5, 10
    k = np.arange(N + 1)
    if scheme == "gauss-seidel":
        expected = gain * h * h * k * (k + 1) / 2
    else:
        expected = gain * h * h * k * (k - 1) / 2
    np.testing.assert_allclose(result.column("acc.x[1]"), expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(result.column("acc.x[2]"), 2 * expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(result.time, h * k, atol=1e-15)
    assert result.summary["coupling"]["order"] == ["clock", "acc"]

    header = (tmp_path / "run" / "results.csv").read_text().splitlines()[0]
    assert header == "time,acc.x[1],acc.x[2],clock.y[1],clock.y[2]"
    data = np.loadtxt(tmp_path / "run" / "results.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 1], expected, rtol=1e-12, atol=1e-15)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["time"]["steps"] == N


def test_failure_mid_run_keeps_what_was_computed(tmp_path, toys):
    path = toy_scenario(tmp_path, toys)
    text = path.read_text().replace("gain = 1.5", "gain = 1.5, fail_at = 0.55")
    path.write_text(text)
    with pytest.raises(RunError) as err:
        Master(load_scenario(path)).run(tmp_path / "run")
    msg = str(err.value)
    assert "clock" in msg and "t = 0.5 s" in msg and "fail_at = 0.55" in msg and "fmi2DoStep" in msg
    data = np.loadtxt(tmp_path / "run" / "results.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 6 and data[-1, 0] == pytest.approx(0.5)     # t = 0 .. 0.5 kept
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "failed" and "fail_at" in summary["error"]


def test_the_master_returns_a_run_in_memory_without_writing(tmp_path, toys, monkeypatch):
    """Issue 48: writing the results is the recorder's option; ``run(None)`` returns the same rows
    and summary as a run into a folder, and writes nothing (not even a temporary folder)."""
    import tempfile

    from flapfsi.orchestrator.recorder import read_results
    sc = load_scenario(toy_scenario(tmp_path, toys))
    on_disk = Master(sc).run(tmp_path / "run")
    work = tmp_path / "empty"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "tempdir", str(work))
    in_memory = Master(load_scenario(toy_scenario(tmp_path, toys))).run(None)
    assert list(work.iterdir()) == [] and in_memory.out_dir is None
    _, data = read_results(tmp_path / "run")
    np.testing.assert_array_equal(in_memory._data, data)
    np.testing.assert_array_equal(in_memory.column("acc.x[1]"), on_disk.column("acc.x[1]"))
    strip = ("wall_time", "scenario")
    assert ({k: v for k, v in in_memory.summary.items() if k not in strip}
            == {k: v for k, v in json.loads((tmp_path / "run" / "summary.json").read_text()).items() if k not in strip})
    path = toy_scenario(tmp_path, toys)
    path.write_text(path.read_text().replace("gain = 1.5", "gain = 1.5, fail_at = 0.55"))
    with pytest.raises(RunError) as err:             # a failure keeps what was computed: in the error
        Master(load_scenario(path)).run(None)
    assert "the 5 steps computed before are in the error's result" in str(err.value)
    kept = err.value.result
    assert kept.summary["status"] == "failed" and kept.time.size == 6 and kept.time[-1] == pytest.approx(0.5)
    np.testing.assert_array_equal(kept._data, data[:6])
    assert list(work.iterdir()) == []
    long = toy_scenario(tmp_path, toys, steps=10000)       # rows kept block after block (4096 a block)
    on_disk, in_memory = Master(load_scenario(long)).run(tmp_path / "long"), Master(load_scenario(long)).run(None)
    assert in_memory._data.shape == (10001, 5)
    np.testing.assert_array_equal(in_memory._data, read_results(tmp_path / "long")[1])


BAD_SCENARIOS = [
    ('[fmus.clock]\nfmu = "CLOCK"\nspeed = 3\n', "[fmus.clock] speed", "unknown key"),
    ('[fmus.clock]\nfmu = "nonsense"\n', "[fmus.clock] fmu", "unknown FMU 'nonsense'"),
    ('[fmus.clock]\nfmu = "missing.fmu"\n', "[fmus.clock] fmu", "no such file"),
    ('[fmus.clock]\nfmu = "CLOCK"\nparameters = { gian = 2.0 }\n', "[fmus.clock.parameters] gian",
     "not a parameter of clock"),
    ('[fmus.clock]\nfmu = "CLOCK"\nparameters = { gain = "fast" }\n', "[fmus.clock.parameters] gain",
     "expected a number"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[fmus.acc]\nfmu = "ACC"\n[coupling]\nconnections = ["clock.z -> acc.u"]\n',
     "[coupling] connections[1]", "has no variable 'z'"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[fmus.acc]\nfmu = "ACC"\n[coupling]\nconnections = ["acc.u -> clock.y"]\n',
     "[coupling] connections[1]", "expected output"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[time]\nstop = 1.0\nstep = 0.1\nflap_frequency = "clock.gain"\n'
     '[fmus.clock.parameters]\ngain = 3.0\n', "[time] step", "does not divide the period"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[time]\nwingbeats = 2\nstep = 0.1\n', "[time] wingbeats",
     "needs flap_frequency"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[coupling]\nscheme = "newton"\n', "[coupling] scheme", "unknown scheme"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[output]\nrecord = ["clock.w"]\n', "[output] record[1]", "no variable 'w'"),
    ('[fmus.clock]\nfmu = "CLOCK"\nparameters = [1, 2]\n', "[fmus.clock.parameters]", "expected a table"),
    ('[fmus.clock]\nfmu = "CLOCK"\n[time]\nstop = 1.0\nstep = 0.3\n', "[time] stop", "whole number of steps"),
    ('[fmus.clock\nfmu = "CLOCK"\n', "(syntax)", "not valid TOML"),
]


@pytest.mark.parametrize("text, key, message", BAD_SCENARIOS)
def test_bad_scenarios_are_refused_before_running(tmp_path, toys, capsys, text, key, message):
    text = text.replace("CLOCK", str(toys["clock"])).replace("ACC", str(toys["accumulator"]))
    if "[time]" not in text:
        text += "[time]\nstop = 1.0\nstep = 0.1\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert err.value.key == key and message in err.value.message and str(path) in str(err.value)
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    captured = capsys.readouterr().err
    assert key in captured and "Traceback" not in captured
    assert not (tmp_path / "run").exists()


def test_stepping_order_follows_the_graph():
    nodes = ["structure", "aero", "kinematics"]
    edges = {("kinematics", "aero"), ("kinematics", "structure"), ("aero", "structure")}
    assert stepping_order(nodes, edges) == ["kinematics", "aero", "structure"]
    # a feedback loop keeps the scenario's order inside the loop, after its sources
    edges = {("kinematics", "aero"), ("aero", "structure"), ("structure", "aero")}
    assert stepping_order(nodes, edges) == ["kinematics", "structure", "aero"]


def test_harmonics_of_a_known_signal():
    T = 0.04
    t = np.arange(0, 3 * T + 1e-12, T / 100)
    w = 2 * np.pi / T
    x = 0.7 + 1.3 * np.cos(w * t + 0.4) + 0.2 * np.cos(3 * w * t - 2.0) + 0.05 * np.cos(7 * w * t)
    h = harmonics(t, x, T, orders=(1, 3, 5))
    assert h["mean"] == pytest.approx(0.7, abs=1e-12)
    assert h["orders"]["1"]["magnitude"] == pytest.approx(1.3, abs=1e-12)
    assert h["orders"]["1"]["phase"] == pytest.approx(0.4, abs=1e-12)
    assert h["orders"]["3"]["magnitude"] == pytest.approx(0.2, abs=1e-12)
    assert h["orders"]["3"]["phase"] == pytest.approx(-2.0, abs=1e-12)
    assert h["orders"]["5"]["magnitude"] == pytest.approx(0.0, abs=1e-12)
