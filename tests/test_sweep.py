"""Sweeps on Dask: embedded cluster against runs one by one, a real scheduler, resume, failures."""
import contextlib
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

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.harmonics import harmonics
from flapfsi.orchestrator.master import Master
from flapfsi.orchestrator.scenario import ScenarioError, load_scenario
from flapfsi.orchestrator.sweep import load_sweep, run_sweep
from tests.support import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow]   # Dask clusters and schedulers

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
    assert sweep.case_count == 4
    counts = run_sweep(sweep, tmp_path / "out", library, workers=2)
    assert counts["done"] == 4 and counts["failed"] == 0
    table = rows(tmp_path / "out")
    for case in sweep.cases():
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
    (tmp_path / "tmp").mkdir()             # the scheduler's scratch space, not the system's temporary folder
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"TMPDIR": str(tmp_path / "tmp")}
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
        # The worker first: one whose scheduler has gone waits for it to come back (8 s here).
        worker.terminate()
        worker.wait(30)
        sched.terminate()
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
    assert counts["failed"] == 2 and counts["done"] == sweep.case_count - 2 == 4
    assert sum("rho = -1.0 kg/m3: outside 0 .. 2000 kg/m3" in m for m in failed.values()) == 1
    assert sum("[time] wingbeats" in m and "positive" in m for m in failed.values()) == 1


@pytest.mark.parametrize("signame, code", [("SIGINT", 130), ("SIGINT", 130), ("SIGHUP", 129)])
def test_ctrl_c_keeps_the_finished_cases(tmp_path, hawkmoth_fmus, signame, code):
    """A real SIGINT (or SIGHUP: a closed terminal) to `flapfsi sweep`: an exit with a message, no
    half-written case, no unpacked FMU left in the temporary folder (issue 25: 4 of 5 tries left
    the running cases'), and the same command then runs only what is missing."""
    import signal
    small_sweep(tmp_path)                  # four cases of 25 wingbeats: interrupted while the second runs
    (tmp_path / "base.toml").write_text((tmp_path / "base.toml").read_text().replace("wingbeats = 4", "wingbeats = 25"))
    cmd = [sys.executable, "-m", "flapfsi.cli", "--build-dir", str(hawkmoth_fmus["bet"].parent),
           "sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "out"), "--workers", "1"]
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                         env={**os.environ, "TMPDIR": str(scratch)}, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    cases = tmp_path / "out" / "cases"
    deadline = time.time() + 120
    while not list(cases.glob("*.json")) and time.time() < deadline:   # interrupt after the first case
        time.sleep(0.05)
    os.killpg(p.pid, getattr(signal, signame))   # as Ctrl-C at a terminal: the whole process group
    out, err = p.communicate(timeout=120)
    assert p.returncode == code and "sweep interrupted; the finished cases are kept" in err, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err      # the workers stay quiet
    kept = len(list(cases.glob("*.json")))
    assert 1 <= kept < 4 and not list(cases.glob("*.part"))
    assert not (tmp_path / "out" / ".work").exists()              # the workers' folders are gone
    assert sorted(q.name for q in scratch.iterdir()) == []       # nor Dask's scratch space
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0 and f"({kept} already done), {4 - kept} run, 0 failed" in done.stdout
    assert len(list(cases.glob("*.json"))) == 4


QUIET_WORKERS = """
import logging, sys
from pathlib import Path
from distributed import Client
from flapfsi.orchestrator.sweep import _quiet_cluster

def log_in_worker():
    log = logging.getLogger("distributed.worker")
    try:
        raise OSError("Stream is closed")
    except OSError:
        log.exception("Failed to communicate with scheduler during heartbeat.")
        log.exception("Some other worker failure.")
    return True

if __name__ == "__main__":
    cluster = _quiet_cluster(1, Path(sys.argv[1]))
    with Client(cluster) as client:
        assert all(client.run(log_in_worker).values())
    cluster.close()
"""


def test_a_sweeps_workers_drop_only_the_heartbeat_race_at_shutdown(tmp_path):
    """dask/distributed#7891: a worker's heartbeat on the wire as the cluster closes logged a
    traceback, which failed the SIGHUP case of the Ctrl-C test once. The workers' other errors pass."""
    script = tmp_path / "quiet.py"
    script.write_text(QUIET_WORKERS)
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "work")], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Some other worker failure." in done.stderr and "OSError: Stream is closed" in done.stderr
    assert "during heartbeat" not in done.stderr
    assert done.stderr.count("Traceback") == 1


def test_a_sweep_leaves_no_temporary_folders(tmp_path, library, monkeypatch):
    import tempfile
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    monkeypatch.setattr(tempfile, "tempdir", None)            # re-read TMPDIR here and in the workers
    counts = run_sweep(small_sweep(tmp_path), tmp_path / "out", library, workers=1)
    assert counts["done"] == 4
    left = [p.name for p in scratch.iterdir() if p.name.startswith("flapfsi")]
    assert left == [], left


def test_a_changed_study_is_recognised(tmp_path, library):
    sweep = small_sweep(tmp_path)
    assert run_sweep(sweep, tmp_path / "out", library, workers=1)["done"] == 4
    again = run_sweep(small_sweep(tmp_path), tmp_path / "out", library, workers=1)
    assert again["skipped"] == 4 and again["done"] == 0              # the same study resumes
    base = (tmp_path / "base.toml").read_text().replace("rho = 1.2", "rho = 0.9")
    (tmp_path / "base.toml").write_text(base)                        # the base scenario changed
    with pytest.raises(ScenarioError, match=r"holds 4 finished cases of a different study.*--restart"):
        run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1)
    fresh = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1, restart=True)
    assert fresh["skipped"] == 0 and fresh["done"] == 4
    table = rows(tmp_path / "out")
    rho_09 = [r for r in table.values() if r["param:aero.rho"] == "1.2"]
    assert len(rho_09) == 2                                          # the sweep's values override the base


def test_failed_cases_are_retried_on_resume(tmp_path, library):
    small_sweep(tmp_path)
    text = (tmp_path / "sweep.toml").read_text().replace('"aero.rho" = [1.2, 0.0]', '"aero.rho" = [1.2, -1.0]')
    (tmp_path / "sweep.toml").write_text(text)
    first = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1)
    assert first["failed"] == 2 and first["done"] == 2
    kept = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1, retry_failed=False)
    assert kept["skipped"] == 4 and kept["failed"] == 0 and kept["retried"] == 0
    again = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1)
    assert again["retried"] == 2 and again["skipped"] == 2 and again["failed"] == 2


@pytest.mark.parametrize("server", ["silent", "chatty", "closed"])
def test_a_scheduler_address_that_is_no_scheduler_fails_quickly(tmp_path, library, server, capsys, hawkmoth_fmus,
                                                                monkeypatch):
    import threading

    import flapfsi.orchestrator.sweep as sweep_module
    from flapfsi.cli import main
    monkeypatch.setattr(sweep_module, "SCHEDULER_ANSWER_TIMEOUT", 1.5)      # 10 s: the silent server waits it out
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(5)
    port = srv.getsockname()[1]
    if server == "closed":
        srv.close()
    else:
        def serve():
            with contextlib.suppress(OSError):
                while True:
                    conn, _ = srv.accept()
                    if server == "chatty":
                        conn.sendall(b"HTTP/1.0 200 OK\r\n\r\nhello, I am a web server\r\n" * 20)
        threading.Thread(target=serve, daemon=True).start()
    small_sweep(tmp_path)
    t0 = time.time()
    code = main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "sweep", str(tmp_path / "sweep.toml"),
                 "--out", str(tmp_path / "out"), "--scheduler", f"tcp://127.0.0.1:{port}"])
    took = time.time() - t0
    err = capsys.readouterr().err
    assert code == 1 and took < 30 and "Traceback" not in err
    assert f"--scheduler tcp://127.0.0.1:{port}:" in err and ("Dask scheduler" in err), err
    if server == "closed":           # said as it is, at once (Dask's connect retried it for 10 s)
        assert "connection refused: nothing listens there" in err, err
    if server == "silent":
        assert "no answer as a Dask scheduler within 1.5 s" in err, err
    if server != "closed":
        srv.close()


def test_case_lists_are_lazy_for_any_size(tmp_path):
    """A million-case factorial sweep and a Latin hypercube: counted and indexed without making
    the list; each Latin hypercube dimension holds one point per stratum."""
    import tracemalloc

    from tests.support import million_case_sweep
    big = million_case_sweep(tmp_path)
    tracemalloc.start()
    sweep = load_sweep(big)
    assert sweep.case_count == 10 ** 6
    assert sweep.values_of(10 ** 6 - 1) == {"a.x": 99, "a.y": 99, "a.z": 99}
    assert sweep.values_of(123456) == {"a.x": 12, "a.y": 34, "a.z": 56}
    first = next(sweep.cases())
    assert first.values == {"a.x": 0, "a.y": 0, "a.z": 0}
    assert tracemalloc.get_traced_memory()[1] < 5_000_000        # peak: nothing per case
    tracemalloc.stop()
    (tmp_path / "lhs.toml").write_text(textwrap.dedent("""
        base = "base.toml"
        [sweep]
        mode = "latin-hypercube"
        samples = 500
        seed = 3
        [sweep.parameters]
        "a.x" = { min = 10.0, max = 20.0 }
        "a.y" = { min = -1.0, max = 1.0 }
        """))
    lhs = load_sweep(tmp_path / "lhs.toml")
    points = np.array([[c.values["a.x"], c.values["a.y"]] for c in lhs.cases()])
    for d, (lo, hi) in enumerate(((10.0, 20.0), (-1.0, 1.0))):
        strata = np.floor((points[:, d] - lo) / (hi - lo) * 500).astype(int)
        assert sorted(strata) == list(range(500))
    again = np.array([[c.values["a.x"], c.values["a.y"]] for c in load_sweep(tmp_path / "lhs.toml").cases()])
    np.testing.assert_array_equal(points, again)                 # the seed decides


def test_cases_that_cannot_run_are_recorded_not_fatal(tmp_path, library):
    """A sweep value of the wrong type, and a case too short for harmonics: each is one failed
    case with its reason; the others run."""
    small_sweep(tmp_path)
    text = (tmp_path / "sweep.toml").read_text().replace('mode = "factorial"', 'mode = "one-at-a-time"')
    text = text.replace('"aero.rho" = [1.2, 0.0]', '"wing.file" = [1.0]\n"time.wingbeats" = [0.5]')
    (tmp_path / "sweep.toml").write_text(text)
    counts = run_sweep(load_sweep(tmp_path / "sweep.toml"), tmp_path / "out", library, workers=1)
    table = rows(tmp_path / "out")
    failed = [r["message"] for r in table.values() if r["status"] == "failed"]
    assert counts["done"] == 3 and counts["failed"] == 2
    assert any("[wing] file" in m and "expected a path" in m for m in failed), failed
    assert any("at least one whole period" in m for m in failed), failed


def test_a_truncated_case_file_is_run_again(tmp_path, library):
    """A case file cut short (a disk that filled, a copy interrupted) is not a finished case:
    the next run does it again instead of failing on it every time."""
    sweep = small_sweep(tmp_path)
    assert run_sweep(sweep, tmp_path / "out", library, workers=1)["done"] == 4
    case = next(iter(sorted((tmp_path / "out" / "cases").glob("*.json"))))
    case.write_text(case.read_text()[:25])                      # 'Unterminated string ...'
    again = run_sweep(small_sweep(tmp_path), tmp_path / "out", library, workers=1)
    assert again["skipped"] == 3 and again["done"] == 1
    assert json.loads(case.read_text())["status"] == "ok"


def test_a_worker_reuses_its_fmu_instances_and_each_case_equals_a_fresh_run(tmp_path, library):
    """Issue 25: every case instantiated its FMUs anew, and pythonfmu 0.7 keeps ~1.3 kB of every
    fmi2Instantiate (3.9 kB a case). A worker now resets the instances of the case before; the
    results must be those of a run that instantiates its own."""
    from flapfsi.orchestrator import sweep
    small_sweep(tmp_path)
    base = tmp_path / "base.toml"
    base.write_text(base.read_text().replace("wingbeats = 4", "wingbeats = 1")
                    .replace("steps_per_wingbeat = 100", "steps_per_wingbeat = 25").replace("orders = [1, 3]", "orders = [1]"))
    package = sweep.package_scenario(base, {"kinematics.alpha0": "60 deg"}, library, base)
    cases = [sweep.run_case(package, f"r{i}") for i in range(2)]
    created = sweep._pool().created
    cases += [sweep.run_case(package, f"r{i}") for i in range(2, 5)]
    assert sweep._pool().created == created            # no instance made after the first cases
    case_toml = tmp_path / "case.toml"
    case_toml.write_text(package["toml"].replace('"fmu_', f'"{tmp_path}/fmu_'))
    for name, (data, _) in package["files"].items():
        (tmp_path / name).write_bytes(data)
    sc = load_scenario(case_toml)
    fresh = Master(sc).run(tmp_path / "fresh").summary
    pooled = Master(sc, pool=sweep._pool()).run(tmp_path / "pooled").summary
    assert sweep._pool().created == created
    assert pooled["warnings"] == fresh["warnings"] and fresh["warnings"]   # 25 steps a wingbeat: coarse
    fresh = fresh["harmonics"]
    for case in cases + [{f"{v}|{n}w|{k}": z[k.replace("mag", "magnitude")] for v, h in
                          pooled["harmonics"].items() for n, z in h["orders"].items() for k in ("mag", "phase")}]:
        for var, h in fresh.items():
            for n, z in h["orders"].items():
                assert case[f"{var}|{n}w|mag"] == pytest.approx(z["magnitude"], rel=1e-12, abs=1e-300)
                assert case[f"{var}|{n}w|phase"] == pytest.approx(z["phase"], rel=1e-12, abs=1e-12)


def test_a_workers_cases_share_their_files_written_and_digested_once(tmp_path, library, monkeypatch):
    """Issue 29: every case wrote its FMUs (1.7 MB) into a folder of its own, where each was
    digested twice anew and the carried wing read again from its archive before the run (about
    5 ms of a 0.35 s case). A worker now keeps each distinct file once, named by its digest; a
    file changed behind its back is written again, and bytes that are not what their digest
    says are refused."""
    from flapfsi.orchestrator import filecache, sweep
    small_sweep(tmp_path)
    base = tmp_path / "base.toml"
    base.write_text(base.read_text().replace("wingbeats = 4", "wingbeats = 2"))
    package = sweep.package_scenario(base, {"kinematics.alpha0": "60 deg"}, library, base)
    timings = ("stepping_s", "wall_time_s")
    first = sweep.run_case(package, "s0")
    computed = []
    put = filecache.KnownFiles._put
    monkeypatch.setattr(filecache.KnownFiles, "_put", staticmethod(
        lambda memo, key, value, limit: computed.append(key) or put(memo, key, value, limit)))
    second = sweep.run_case(package, "s1")
    assert computed == []                      # nothing digested, nor any FMU's wing read, again
    assert {k: v for k, v in second.items() if k not in timings} == {k: v for k, v in first.items() if k not in timings}
    assert first["aero.Q[1]|1w|mag"] > 0.0
    store = sweep.case_files_folder()
    name = next(n for n in package["files"] if n.startswith("fmu_structure-"))
    data, digest = package["files"][name]
    assert name == f"fmu_structure-{digest[:16]}.fmu" and (store / name).read_bytes() == data
    assert set(package["files"]) <= {p.name for p in store.iterdir()} and not list(store.glob(".case_*"))
    (store / name).write_bytes(b"changed by someone else")
    third = sweep.run_case(package, "s2")
    assert {k: v for k, v in third.items() if k not in timings} == {k: v for k, v in first.items() if k not in timings}
    assert (store / name).read_bytes() == data
    (store / name).unlink()
    forged = {"toml": package["toml"], "files": {**package["files"], name: (data[:-1] + b"x", digest)}}
    with pytest.raises(ValueError, match=f"{name}: its bytes are not those of their digest"):
        sweep.run_case(forged, "s3")
    assert not (store / name).exists()


def test_a_workers_case_files_are_bounded_and_plainly_named(tmp_path, monkeypatch):
    """The files a worker keeps for its cases: at most MAX_STORED, the least recently used
    removed first, never one of the case at hand; a name with a folder in it is refused."""
    import hashlib

    from flapfsi.orchestrator import sweep
    monkeypatch.setattr(sweep._WORKER, "stored", {})
    monkeypatch.setattr(sweep, "MAX_STORED", 2)

    def files(*texts):
        return {f"t{t}.csv": (t.encode(), hashlib.sha256(t.encode()).hexdigest()) for t in texts}
    sweep._store(tmp_path, files("a"))
    sweep._store(tmp_path, files("b"))
    sweep._store(tmp_path, files("a"))            # used again: now b is the least recent
    sweep._store(tmp_path, files("c"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ta.csv", "tc.csv"]
    sweep._store(tmp_path, files("d", "e", "f"))  # a case of more files than kept: all of its stay
    assert sorted(p.name for p in tmp_path.iterdir()) == ["td.csv", "te.csv", "tf.csv"]
    for name in ("../x.csv", ".hidden"):
        with pytest.raises(ValueError, match="plain name"):
            sweep._store(tmp_path, {name: (b"x", hashlib.sha256(b"x").hexdigest())})
    assert not (tmp_path.parent / "x.csv").exists()


def test_a_case_keeps_its_summary_not_its_rows(tmp_path, library):
    """Issue 29: a sweep case wrote all its rows (formatting ~36 values a step) into a folder it
    then deleted, and read them back for its physical results. It now writes summary.json only;
    the harmonics and physical results, from the last wingbeat in memory, equal a normal run's."""
    from flapfsi.physical import for_scenario
    small_sweep(tmp_path)
    sc = load_scenario(tmp_path / "base.toml", library)
    kept = Master(sc, sections=[for_scenario(sc)]).run(tmp_path / "kept").summary
    lean = Master(sc, sections=[for_scenario(sc)], keep_rows=False).run(tmp_path / "lean").summary
    assert (tmp_path / "kept" / "results.csv").is_file()
    assert sorted(p.name for p in (tmp_path / "lean").iterdir() if p.name != ".flapfsi.lock") == ["summary.json"]
    assert json.loads((tmp_path / "lean" / "summary.json").read_text())["status"] == "completed"
    assert lean["harmonics"] == kept["harmonics"] and lean["physical"] == kept["physical"]
    assert kept["physical"]["lift"]["mean_N"] > 1e-3


@pytest.mark.parametrize("name, scheme", [("hover", "gauss-seidel"), ("hover", "jacobi"),
                                          ("hover_bilateral", "implicit")])
def test_a_case_reads_what_it_only_records_over_its_summarys_wingbeats(tmp_path, library, monkeypatch, name, scheme):
    """Issue 29: a sweep case read every recorded output after every step (the BET working out
    F_w, M_w and P_aero each time), though its summary comes from its last two wingbeats. Before
    those it now reads only what the FMUs pass on to each other; its summary is a full run's,
    bit for bit."""
    from flapfsi.orchestrator import fmi
    from flapfsi.physical import for_scenario
    from tests.support import scenario_copy
    path = scenario_copy(tmp_path, name, **{"wingbeats = 25": "wingbeats = 4"})
    if scheme == "jacobi":
        path.write_text(path.read_text().replace('scheme = "gauss-seidel"', 'scheme = "jacobi"'))
    read = []
    original = fmi.RealPort.read
    monkeypatch.setattr(fmi.RealPort, "read", lambda port: (read.append(port.n), original(port))[1])
    summaries = {}
    for keep_rows in (True, False):
        read.clear()
        sc = load_scenario(path, library)
        assert sc.scheme == scheme
        summaries[keep_rows] = Master(sc, sections=[for_scenario(sc)], keep_rows=keep_rows).run(
            tmp_path / f"out_{keep_rows}").summary
        summaries[keep_rows]["values_read"] = sum(read)
    full, lean = summaries[True], summaries[False]
    for key in ("status", "harmonics", "physical", "implicit", "warnings"):
        assert lean.get(key) == full.get(key), key
    assert full["status"] == "completed" and full["harmonics"] and full["physical"]["lift"]["mean_N"] > 1e-3
    # per step before the window, exactly the values only recorded (not an input of another FMU) go unread
    sources = {(c.source, v.vr) for c in sc.connections for v in c.source_vars}
    only_recorded = len({(i, v.vr) for i, v in sc.record if v.type == "Real"} - sources)
    per_period = round(sc.period / sc.step)
    quiet_steps = sc.n_steps - 2 * per_period - 1
    assert only_recorded >= 20 and quiet_steps == 199
    assert full["values_read"] - lean["values_read"] == quiet_steps * only_recorded


def test_a_pooled_instance_of_a_failed_run_is_freed_not_reused(hawkmoth_fmus):
    from flapfsi.orchestrator.fmi import InstancePool, load_fmu
    pool = InstancePool()
    loaded = load_fmu(hawkmoth_fmus["structure"])
    first = pool.acquire(loaded, "structure")
    pool.release(first, reusable=False)
    second = pool.acquire(loaded, "structure")
    assert second is not first and pool.created == 2
    second.log.append("an old line")
    pool.release(second)
    third = pool.acquire(loaded, "structure")
    assert third is second and third.log == [] and pool.created == 2
    pool.release(third)
    pool.close()


def test_the_same_log_text_is_one_object_whatever_the_instance():
    """pythonfmu 0.7 never releases a logged message's text: the same text must be one object."""
    from fmus.slaves._base import InThisProcess
    shared = InThisProcess().shared
    a, b = "structure: a message", "".join(["structure: ", "a message"])
    assert a is not b and shared(a) is shared(b)


WORKER_MEMORY = r"""
import gc, json, sys
from pathlib import Path
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.sweep import package_scenario, run_case

def rss_mb():
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS")) / 1024

base, build = Path(sys.argv[1]), Path(sys.argv[2])
package = package_scenario(base, {}, FlapFsiLibrary(build), base)
for i in range(160):                  # warm-up: caches (bounded ones fill over the first ~200 cases), imports
    run_case(package, f"w{i}")
gc.collect()
before, path_before, blocks_before = rss_mb(), len(sys.path), sys.getallocatedblocks()
for i in range(160):
    run_case(package, f"c{i}")
gc.collect()
print(json.dumps({"grown_mb": rss_mb() - before, "blocks": sys.getallocatedblocks() - blocks_before,
                  "path_grown": len(sys.path) - path_before}))
"""


@pytest.mark.slow
def test_a_workers_memory_stays_flat_over_many_cases(tmp_path, library):
    """Issue 25: a worker grew 0.85 MB per case (146 -> 570 MB after 1,113 cases): each case
    extracted its FMUs anew, and a loaded shared library stays mapped. The cases run here as a
    worker runs them (run_case), in a process of their own: in the test process, the threads of
    earlier tests' Dask clients allocate meanwhile (~500 blocks over the 160 cases' 10 s).
    benchmarks/sweep_memory.py measures 10^4 cases on Dask."""
    import json
    small_sweep(tmp_path)
    base = tmp_path / "base.toml"
    base.write_text(base.read_text().replace("wingbeats = 4", "wingbeats = 1"))
    done = subprocess.run([sys.executable, "-c", WORKER_MEMORY, str(base), str(library.build_root)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    m = json.loads(done.stdout.strip().splitlines()[-1])
    assert m["grown_mb"] < 8.0, f"{m['grown_mb']:.1f} MB over 160 cases (0.85 MB a case leaked before: 136 MB)"
    # Python objects: ~45 a case stayed alive (instantiation, log lines); malloc's arenas make
    # the RSS alone swing by a few MB either way.
    assert abs(m["blocks"]) < 400, f"{m['blocks']} Python memory blocks more after 160 cases"
    assert m["path_grown"] == 0
