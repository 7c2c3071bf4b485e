"""Implicit coupling: an added-mass partitioned oscillator with an exact solution."""
import json
import textwrap

import numpy as np
import pytest
from pythonfmu.builder import FmuBuilder
from scipy.linalg import eigh

from flapfsi.orchestrator.master import Master, RunError
from flapfsi.orchestrator.scenario import ScenarioError, load_scenario
from tests.support import TOY_FMUS

M = np.diag([1.0, 1.0])
K = np.diag([1.0, 2.0])
MA = np.array([[1.3, 0.1], [0.1, 1.2]])       # added mass heavier than the bodies: explicit fails
V0 = np.array([1.0, 0.0])
H, STOP = 0.02, 6.0


@pytest.fixture(scope="module")
def toys(tmp_path_factory):
    out = tmp_path_factory.mktemp("toys")
    return {n: FmuBuilder.build_FMU(TOY_FMUS / f"flapfsi_toy_{n}.py", dest=out, canGetAndSetFMUstate=True)
            for n in ("mass", "added_mass")}


def scenario(tmp_path, toys, scheme, implicit=""):
    text = textwrap.dedent(f"""
        [fmus.fluid]
        fmu = "{toys['added_mass']}"
        [fmus.body]
        fmu = "{toys['mass']}"
        [time]
        stop = {STOP}
        step = {H}
        [coupling]
        scheme = "{scheme}"
        connections = ["body.a1 -> fluid.a1", "body.a2 -> fluid.a2", "fluid.F1 -> body.F1", "fluid.F2 -> body.F2"]
        """) + textwrap.dedent(implicit)
    path = tmp_path / f"{scheme}.toml"
    path.write_text(text)
    return load_scenario(path)


def exact(t):
    """(M + Ma) x'' + K x = 0 from x(0) = 0, v(0) = V0, by modes."""
    w2, P = eigh(K, M + MA)
    w = np.sqrt(w2)
    c = np.linalg.solve(P, V0)
    return (P[None, :, :] * (c * np.sin(w[None, :] * t[:, None]) / w[None, :])[:, None, :]).sum(axis=2)


def implicit_table(acc, extra=""):
    return f"""
        [coupling.implicit]
        acceleration = "{acc}"
        relaxation = 0.3
        max_iterations = 200
        relative_tolerance = 1e-10
        absolute_tolerance = 1e-12
        {extra}
        """


def test_explicit_staggering_is_unstable(tmp_path, toys):
    """One exchange per step lets the fluid answer last step's acceleration: the error grows by
    the largest eigenvalue of M^-1 Ma (1.36) every step."""
    result = Master(scenario(tmp_path, toys, "gauss-seidel")).run(tmp_path / "gs")
    x = result.column("body.x1")
    assert np.abs(x).max() > 1e20 * np.abs(exact(result.time)).max()


@pytest.mark.parametrize("acc", ["constant", "aitken", "iqn-ils"])
def test_implicit_converges_to_the_exact_solution(tmp_path, toys, acc):
    result = Master(scenario(tmp_path, toys, "implicit", implicit_table(acc))).run(tmp_path / acc)
    x = np.column_stack([result.column("body.x1"), result.column("body.x2")])
    err = np.abs(x - exact(result.time)).max()
    assert err < 2e-4                                   # Newmark, h = 0.02: (w h)^2 / 12 per period
    s = result.summary["implicit"]
    assert s["not_converged"]["count"] == 0
    assert result.column("coupling.iterations")[1:].min() >= 2


def test_iteration_counts_iqn_aitken_constant(tmp_path, toys):
    counts = {}
    results = {}
    for acc in ("constant", "aitken", "iqn-ils"):
        r = Master(scenario(tmp_path, toys, "implicit", implicit_table(acc))).run(tmp_path / acc)
        counts[acc] = r.summary["implicit"]["iterations"]["mean"]
        results[acc] = r.column("body.x1")
    assert counts["iqn-ils"] < counts["aitken"] < counts["constant"]
    for acc in ("constant", "aitken"):                  # the same answer, whatever the acceleration
        np.testing.assert_allclose(results[acc], results["iqn-ils"], rtol=1e-6, atol=1e-9)


def test_divergence_is_reported(tmp_path, toys):
    sc = scenario(tmp_path, toys, "implicit", implicit_table("constant").replace(
        "max_iterations = 200", "max_iterations = 3").replace("relaxation = 0.3", "relaxation = 0.1")
        + 'on_divergence = "stop"\n')
    with pytest.raises(RunError, match=r"did not converge in the step to t = 0.02 s: relative residual"):
        Master(sc).run(tmp_path / "stop")
    summary = json.loads((tmp_path / "stop" / "summary.json").read_text())
    assert summary["status"] == "failed"
    sc = scenario(tmp_path, toys, "implicit", implicit_table("constant").replace(
        "max_iterations = 200", "max_iterations = 3").replace("relaxation = 0.3", "relaxation = 0.1"))
    r = Master(sc).run(tmp_path / "warn")
    nc = r.summary["implicit"]["not_converged"]
    assert nc["count"] == 300 and nc["first"][0]["time"] == pytest.approx(0.02)


def test_implicit_needs_a_loop_and_saved_states(tmp_path, toys):
    with pytest.raises(ScenarioError, match="does not declare canGetAndSetFMUstate"):
        plain = FmuBuilder.build_FMU(TOY_FMUS / "flapfsi_toy_mass.py", dest=tmp_path / "plain")
        scenario(tmp_path, {"mass": plain, "added_mass": toys["added_mass"]}, "implicit")
    with pytest.raises(ScenarioError, match="unknown acceleration 'newton'"):
        scenario(tmp_path, toys, "implicit", implicit_table("newton"))
    with pytest.raises(ScenarioError, match="is not fed from one FMU of the loop"):
        scenario(tmp_path, toys, "implicit", implicit_table("aitken", 'accelerated = ["body.x1"]'))
