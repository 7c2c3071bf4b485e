"""The benchmark scripts (make bench) still import what they time: each answers --help; the
limit benchmark's replay of the physics is the co-simulation's computation."""
import importlib.util
import subprocess
import sys

import numpy as np
import pytest

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.master import Master
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.studies.reference import one_way_model
from tests.support import REPO, scenario_copy


@pytest.mark.parametrize("script", sorted((REPO / "benchmarks").glob("*.py")), ids=lambda p: p.stem)
def test_each_benchmark_starts(script):
    done = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "usage" in done.stdout.lower(), done.stdout[:500]


@pytest.mark.parametrize("wing", ["hawkmoth", "tapered"])
def test_the_limit_benchmarks_physics_alone_computes_what_the_co_simulation_does(tmp_path, hawkmoth_fmus, monkeypatch,
                                                                                 wing):
    """benchmarks/limit.py times the FMUs' physics called per step without FMI, as the floor
    of a co-simulation step: it is that floor only if it is the same computation, so its q at
    the end is the co-simulation's, bit for bit (a different input sample, order or Q would
    move it by far more than rounding)."""
    monkeypatch.setattr(sys, "path", list(sys.path))   # the script puts benchmarks/ first: not for later tests
    spec = importlib.util.spec_from_file_location("limit_benchmark", REPO / "benchmarks" / "limit.py")
    limit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(limit)
    path = scenario_copy(tmp_path, "hover", wing=wing, **{"wingbeats = 25": "wingbeats = 2"})
    sc = load_scenario(path, FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    _, q_end = limit.physics_per_step(sc, one_way_model(sc))
    result = Master(sc).run(tmp_path / "run")
    ours = np.array([result.column(f"structure.q[{k + 1}]")[-1] for k in range(q_end.size)])
    assert np.abs(ours).max() > 1e-7                 # the modes do respond
    assert np.array_equal(q_end, ours)


@pytest.mark.parametrize("wing", ["hawkmoth", "tapered"])
def test_the_step_cost_benchmarks_slaves_in_process_are_the_co_simulation(tmp_path, hawkmoth_fmus, monkeypatch, wing):
    """benchmarks/step_cost.py times the slaves driven without FMI as the layer between the
    physics and FMI: it is that layer only if it computes what the co-simulation does, so its q at
    the end is the co-simulation's, bit for bit."""
    monkeypatch.setattr(sys, "path", list(sys.path))
    spec = importlib.util.spec_from_file_location("step_cost_benchmark", REPO / "benchmarks" / "step_cost.py")
    step_cost = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(step_cost)
    path = scenario_copy(tmp_path, "hover", wing=wing, **{"wingbeats = 25": "wingbeats = 2"})
    sc = load_scenario(path, FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    _, q_end = step_cost.slaves_time(sc, "structure")
    result = Master(sc).run(None)
    ours = np.array([result.column(f"structure.q[{k + 1}]")[-1] for k in range(q_end.size)])
    assert np.abs(ours).max() > 1e-7 and np.array_equal(q_end, ours)
