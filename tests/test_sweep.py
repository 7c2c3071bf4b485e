"""Sweeps on Dask: embedded cluster against runs one by one, a real scheduler, resume, failures."""
import csv
import json
import os
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from fmus.library import FlapFsiLibrary
from orchestrator.harmonics import harmonics
from orchestrator.master import Master
from orchestrator.scenario import load_scenario
from orchestrator.scenario import ScenarioError
from orchestrator.sweep import load_sweep, run_sweep
from tests.conftest import REPO

SCEN = REPO / "scenarios"


def small_sweep(tmp_path, values=('"50 deg"', '"70 deg"'), extra=""):
    base = (SCEN / "hover.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    base = base.replace("wingbeats = 25", "wingbeats = 4")
    (tmp_path / "base.toml").write_text(base)
    (tmp_path / "sweep.toml").write_text(textwrap.dedent(f"""
        base = "base.toml"
        [sweep]
        mode = "factorial"
        [sweep.parameters]
        "kinematics.alpha0" = [{", ".join(values)}]
        "aero.rho" = [1.2, 0.0]
        {extra}
        """))
    return load_sweep(tmp_path / "sweep.toml")


def rows(out):
    return {r["case"]: r for r in csv.DictReader(open(out / "results.csv"))}


@pytest.fixture(scope="module")
def library(hawkmoth_fmus):
    return FlapFsiLibrary(hawkmoth_fmus["bet"].parent)


def test_embedded_cluster_matches_runs_one_by_one(tmp_path, library):
    sweep = small_sweep(tmp_path)
    assert len(sweep.cases) == 4
    counts = run_sweep(sweep, tmp_path / "out", library, workers=2)
    assert counts["done"] == 4 and counts["failed"] == 0
    table = rows(tmp_path / "out")
    for case in sweep.cases:
        text = (tmp_path / "base.toml").read_text()
        a = case.values["kinematics.alpha0"]
        text = text.replace('alpha0 = "60 deg"', f'alpha0 = "{a}"').replace("rho = 1.2", f"rho = {case.values['aero.rho']}")
        (tmp_path / "one.toml").write_text(text)
        sc = load_scenario(tmp_path / "one.toml", library)
        res = Master(sc).run(tmp_path / "one")
        for col in ("aero.Q[1]", "structure.q[2]", "structure.Q_inertial[1]"):
            h = harmonics(res.time, res.column(col), sc.period, (1, 3))
            for n in ("1", "3"):
                # identical up to the last bits: Dask workers run BLAS single-threaded
                assert float(table[case.id][f"{col}|{n}w|mag"]) == pytest.approx(h["orders"][n]["magnitude"], rel=1e-12)
                assert float(table[case.id][f"{col}|{n}w|phase"]) == pytest.approx(h["orders"][n]["phase"], rel=1e-12)
    assert (tmp_path / "out" / "results.parquet").exists() == _has_pyarrow()


def _has_pyarrow():
    try:
        import pyarrow  # noqa: F401
        return True
    except ImportError:
        return False


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_real_scheduler_and_worker_on_loopback(tmp_path, library):
    port = free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    sched = subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--dashboard-address", "127.0.0.1:0"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                               "--local-directory", str(tmp_path / "worker")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=tmp_path)
    try:
        from distributed import Client
        deadline = time.time() + 60
        while True:
            try:
                with Client(f"tcp://127.0.0.1:{port}", timeout="5s") as c:
                    if c.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            assert time.time() < deadline, "scheduler and worker did not come up"
            time.sleep(0.5)
        sweep = small_sweep(tmp_path)
        counts = run_sweep(sweep, tmp_path / "remote", library, scheduler=f"tcp://127.0.0.1:{port}")
        assert counts["done"] == 4
        local = run_sweep(small_sweep(tmp_path), tmp_path / "local", library, workers=1)
        assert local["done"] == 4
        a, b = rows(tmp_path / "remote"), rows(tmp_path / "local")
        for cid in a:
            assert a[cid]["structure.q[1]|1w|mag"] == b[cid]["structure.q[1]|1w|mag"]
    finally:
        worker.terminate()
        sched.terminate()
        worker.wait(30)
        sched.wait(30)


def test_resume_after_an_interrupted_sweep(tmp_path, library):
    sweep = small_sweep(tmp_path)
    first = run_sweep(sweep, tmp_path / "out", library, workers=1, stop_after=1)
    assert first["interrupted"] and first["done"] >= 1
    kept = {p.name for p in (tmp_path / "out" / "cases").glob("*.json")}
    assert 1 <= len(kept) < 4 and not list((tmp_path / "out" / "cases").glob("*.part"))
    second = run_sweep(small_sweep(tmp_path), tmp_path / "out", library, workers=1)
    assert second["skipped"] == len(kept) and second["done"] == 4 - len(kept)
    assert len(rows(tmp_path / "out")) == 4


def test_a_failing_case_is_recorded_and_the_sweep_goes_on(tmp_path, library):
    # a value the sweep file itself cannot mean is refused before anything runs
    with pytest.raises(ScenarioError, match=r"kinematics.alpha0: values must be numbers"):
        small_sweep(tmp_path, values=('"50 deg"', '"nonsense"'))
    # an FMU that fails during its run (negative density) and a case the scenario check refuses
    small_sweep(tmp_path)
    text = (tmp_path / "sweep.toml").read_text().replace('"aero.rho" = [1.2, 0.0]', '"aero.rho" = [1.2, -1.0]')
    text = text.replace('mode = "factorial"', 'mode = "one-at-a-time"') + '"time.wingbeats" = [-2]\n'
    (tmp_path / "sweep2.toml").write_text(text)
    sweep = load_sweep(tmp_path / "sweep2.toml")
    counts = run_sweep(sweep, tmp_path / "out", library, workers=1)
    table = rows(tmp_path / "out")
    failed = {r["case"]: r["message"] for r in table.values() if r["status"] == "failed"}
    assert counts["failed"] == 2 and counts["done"] == len(sweep.cases) - 2 == 4
    assert sum("rho = -1.0 kg/m3: the fluid density cannot be negative" in m for m in failed.values()) == 1
    assert sum("[time] wingbeats" in m and "positive" in m for m in failed.values()) == 1


def test_ctrl_c_keeps_the_finished_cases(tmp_path, hawkmoth_fmus):
    """A real SIGINT to `flapfsi sweep`: exit 130 with a message, no half-written case, and the
    same command then runs only what is missing."""
    import signal
    small_sweep(tmp_path, values=('"50 deg"', '"55 deg"', '"65 deg"', '"70 deg"'))
    (tmp_path / "base.toml").write_text((tmp_path / "base.toml").read_text().replace("wingbeats = 4", "wingbeats = 25"))
    cmd = [sys.executable, "-m", "orchestrator.cli", "--build-dir", str(hawkmoth_fmus["bet"].parent),
           "sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "out"), "--workers", "1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    cases = tmp_path / "out" / "cases"
    deadline = time.time() + 120
    while not list(cases.glob("*.json")) and time.time() < deadline:   # interrupt after the first case
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "sweep interrupted; the finished cases are kept" in err
    kept = len(list(cases.glob("*.json")))
    assert 1 <= kept < 8 and not list(cases.glob("*.part"))
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0 and f"({kept} already done), {8 - kept} run, 0 failed" in done.stdout
    assert len(list(cases.glob("*.json"))) == 8
