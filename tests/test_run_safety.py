"""Nothing lost: runs under Ctrl-C and SIGTERM, two writers, read-only folders and full disks."""
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator import recorder as recorder_module
from flapfsi.orchestrator.master import Master, RunError
from flapfsi.orchestrator.recorder import BLOCK_ROWS, Recorder, read_results
from flapfsi.orchestrator.scenario import load_scenario
from tests.support import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow]   # subprocesses, signals, mounts

SCEN = REPO / "scenarios"


def hover_copy(tmp_path: Path, wingbeats: int, name="long.toml", **replace) -> Path:
    text = (SCEN / "hover.toml").read_text().replace("wings/", str(SCEN / "wings") + "/")
    text = text.replace("wingbeats = 25", f"wingbeats = {wingbeats}")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


def flapfsi(build: Path, *args, tmpdir: Path | None = None, **kw):
    """``flapfsi`` in a subprocess with SIGINT at its default (a background process from a
    non-interactive shell would ignore it) and, optionally, its own temporary folder."""
    env = dict(os.environ)
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    cmd = [sys.executable, "-m", "flapfsi.cli", "--build-dir", str(build), *map(str, args)]
    kw.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=REPO, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def wait_for(predicate, timeout=120.0, what="condition"):
    deadline = time.time() + timeout
    while not predicate():
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def rows_in(path: Path) -> int:
    """Rows written so far (less the header). The recorder reserves the file's whole size up front
    (posix_fallocate: zeros), so the rows end at the first NUL; the rest is never read."""
    newlines = 0
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(1 << 20):
                end = chunk.find(b"\0")
                newlines += chunk.count(b"\n", 0, len(chunk) if end < 0 else end)
                if end >= 0:
                    break
    except OSError:
        return 0
    return max(newlines - 1, 0)


@pytest.fixture(scope="module")
def build(hawkmoth_fmus):
    return hawkmoth_fmus["bet"].parent


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_signal_mid_run_keeps_every_step(tmp_path, build, signum, code):
    """SIGHUP too (issue 25: a closed terminal killed the run, leaving .part files and FMU folders)."""
    scenario = hover_copy(tmp_path, 4000)                     # 400,000 steps: a minute or more
    out, tmpdir = tmp_path / "run", tmp_path / "tmp"
    tmpdir.mkdir()
    p = flapfsi(build, "run", scenario, "--out", out, tmpdir=tmpdir)
    wait_for(lambda: rows_in(out / "results.csv.part") > 2000, what="rows on disk")
    p.send_signal(signum)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == code, stderr                     # not -11 (segmentation fault), not a traceback
    assert "Traceback" not in stderr and "fmi2Fatal" not in stderr
    assert f"interrupted by {signal.Signals(signum).name}" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == signal.Signals(signum).name
    columns, data = read_results(out)
    done = summary["time"]["steps_done"]
    assert 2000 <= done < 400000 and data.shape == (done + 1, len(columns))
    assert data[-1, 0] == pytest.approx(summary["time"]["reached"], abs=1e-12)
    np.testing.assert_allclose(np.diff(data[:, 0]), 4e-4, rtol=1e-6)      # every step, none lost
    assert np.isfinite(data).all()
    assert not (out / "results.csv.part").exists() and not (out / "summary.json.part").exists()
    assert list(tmpdir.iterdir()) == []                     # unpacked FMUs removed


@pytest.mark.parametrize("attempt", range(4))
def test_a_double_ctrl_c_still_leaves_complete_files(tmp_path, build, attempt):
    """Issue 25: a second Ctrl-C, arriving while the first one's files were being written, made
    the process exit by the signal in 2 of 6 tries. The second is ignored: exit 130, whole files."""
    scenario = hover_copy(tmp_path, 4000)
    out, tmpdir = tmp_path / "run", tmp_path / "tmp"
    tmpdir.mkdir()
    p = flapfsi(build, "run", scenario, "--out", out, tmpdir=tmpdir)
    wait_for(lambda: rows_in(out / "results.csv.part") > 2000, what="rows on disk")
    p.send_signal(signal.SIGINT)
    time.sleep(0.002 * attempt)                             # the second one at several moments of the stop
    p.send_signal(signal.SIGINT)
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, (p.returncode, stderr)
    summary = json.loads((out / "summary.json").read_text())
    columns, data = read_results(out)
    assert summary["status"] == "interrupted" and data.shape == (summary["time"]["steps_done"] + 1, len(columns))
    assert not list(out.glob("*.part")) and list(tmpdir.iterdir()) == []


def test_a_second_run_into_the_same_folder_is_refused(tmp_path, build):
    out = tmp_path / "run"
    first = flapfsi(build, "run", hover_copy(tmp_path, 4000), "--out", out)
    wait_for(lambda: rows_in(out / "results.csv.part") > 100, what="the first run's rows")
    second = flapfsi(build, "run", hover_copy(tmp_path, 2, "short.toml"), "--out", out)
    _, err2 = second.communicate(timeout=120)
    assert second.returncode == 1 and "Traceback" not in err2
    assert f"{out} is being written by another run (pid {first.pid}" in err2
    first.send_signal(signal.SIGINT)
    _, err1 = first.communicate(timeout=120)
    assert first.returncode == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"].endswith("long.toml")        # the first run's files, whole
    columns, data = read_results(out)
    assert data.shape[0] == summary["time"]["steps_done"] + 1 and len(columns) == 36   # time + 35 outputs


def test_lock_dies_with_its_process(tmp_path, build):
    """A killed run (SIGKILL: no clean-up at all) leaves no stale lock."""
    out = tmp_path / "run"
    (tmp_path / "tmp").mkdir()         # what the killed process cannot remove stays in the test's folder
    p = flapfsi(build, "run", hover_copy(tmp_path, 4000), "--out", out, tmpdir=tmp_path / "tmp")
    wait_for(lambda: rows_in(out / "results.csv.part") > 100, what="rows")
    p.kill()
    p.communicate(timeout=60)
    again = flapfsi(build, "run", hover_copy(tmp_path, 1, "short.toml"), "--out", out)
    _, err = again.communicate(timeout=120)
    assert again.returncode == 0, err
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"


@contextlib.contextmanager
def small_filesystem(path: Path, size: str, read_only=False):
    """A tmpfs at ``path`` (root on Linux can mount one); None if this machine refuses."""
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if read_only else "")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True)
    if done.returncode != 0:
        yield None
        return
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_full_temporary_folder_is_named(tmp_path, build):
    """Issue 25: a full temporary folder ended in an internal error; now the run stops before
    stepping, names the folder and what to do, and leaves nothing in it."""
    with small_filesystem(tmp_path / "tiny", "64k") as tiny:
        if tiny is None:
            pytest.fail("this machine cannot mount a tmpfs (needs root); the check cannot run here")
        p = flapfsi(build, "run", hover_copy(tmp_path, 2), "--out", tmp_path / "run", tmpdir=tiny)
        _, stderr = p.communicate(timeout=120)
        assert p.returncode == 1 and "cannot unpack" in stderr and "No space left on device" in stderr, stderr
        assert "set TMPDIR" in stderr and "internal error" not in stderr
        assert list(tiny.iterdir()) == []


def test_unwritable_outputs_fail_before_stepping(tmp_path, build, capsys):
    from flapfsi.cli import main
    scenario = hover_copy(tmp_path, 2)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    cases = [(a_file, "is a file, not a folder"), (a_file / "below", f"{a_file} is a file"),
             (Path("/proc/flapfsi_run"), "cannot make the folder /proc/flapfsi_run")]
    with small_filesystem(tmp_path / "ro", "1m", read_only=True) as ro:
        if ro is None:                                      # no mount here: a folder without write bits
            ro = tmp_path / "ro"
            ro.chmod(0o555)
        cases.append((ro / "run", "cannot make the folder"))
        for out, message in cases:
            code = main(["--build-dir", str(build), "run", str(scenario), "--out", str(out)])
            err = capsys.readouterr().err
            assert code == 1 and message in err and "Traceback" not in err, err
            assert "steps computed" not in err                # refused before anything ran
        if os.geteuid() == 0:
            assert "Read-only file system" in err


def test_results_larger_than_the_disk_are_refused_up_front(tmp_path, build):
    with small_filesystem(tmp_path / "small", "256k") as small:
        if small is None:
            pytest.fail("this machine cannot mount a tmpfs (needs root); the check cannot run here")
        sc = load_scenario(hover_copy(tmp_path, 25), FlapFsiLibrary(build))
        with pytest.raises(Exception) as err:
            Master(sc).run(small / "run")
        assert "the results need about" in str(err.value) and "free" in str(err.value)
        assert not (small / "run" / "results.csv").exists()


def test_a_disk_filled_by_another_program_mid_run_loses_no_row(tmp_path, build, monkeypatch):
    """Issue 25: a disk that filled during the run dropped the rows in memory (4,095). The rows'
    blocks are reserved when the run starts: another program filling the disk cannot take them,
    and the run completes with every row."""
    sc = load_scenario(hover_copy(tmp_path, 100), FlapFsiLibrary(build))      # 10,000 steps: seconds
    monkeypatch.setattr(recorder_module, "FLUSH_SECONDS", 0.0)     # write every row at once
    with small_filesystem(tmp_path / "disk", "12m") as disk:        # the rows need up to 9.3 MB
        if disk is None:
            pytest.fail("this machine cannot mount a tmpfs (needs root); the check cannot run here")

        full = {}

        def fill():
            wait_for(lambda: rows_in(disk / "run" / "results.csv.part") > 200, what="rows")
            with contextlib.suppress(OSError), open(disk / "filler", "wb", buffering=0) as fh:
                while True:
                    fh.write(b"\0" * 4096)
            full["free"] = shutil.disk_usage(disk).free
            full["when"] = rows_in(disk / "run" / "results.csv.part")
        filler = threading.Thread(target=fill)
        filler.start()
        result = Master(sc).run(disk / "run")
        filler.join()
        assert full["free"] < 64 * 1024 and (disk / "filler").stat().st_size > 0        # the disk did fill
        assert full["when"] < result.summary["time"]["steps"]                           # while the run went on
        assert result.summary["status"] == "completed"
        columns, data = read_results(disk / "run")
        assert data.shape == (sc.n_steps + 1, len(columns)) and np.isfinite(data).all()
        assert not list((disk / "run").glob("*.part"))


def test_a_write_that_fails_says_truthfully_what_is_kept(tmp_path, build, monkeypatch):
    """Where a write fails all the same (a file system that cannot reserve), the rows up to the
    failure parse and the message counts the steps that are in the file (it said '0 steps
    written' and '4095 steps computed before are in results.csv' at once)."""
    sc = load_scenario(hover_copy(tmp_path, 40), FlapFsiLibrary(build))
    monkeypatch.setattr(recorder_module, "FLUSH_SECONDS", 0.0)
    writes = {"n": 0}
    original = Recorder._write

    def failing(self, text):
        writes["n"] += 1
        if writes["n"] == 300:
            self._fh.write(text[: len(text) // 2])     # a torn line, as a full disk leaves
            self._fh.flush()
            self._cut_back()
            raise recorder_module.OutputError(f"cannot write {self.results}: No space left on device")
        original(self, text)
    monkeypatch.setattr(Recorder, "_write", failing)
    with pytest.raises(RunError) as err:
        Master(sc).run(tmp_path / "run")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "failed" and "No space left on device" in summary["error"]
    columns, data = read_results(tmp_path / "run")
    assert data.shape[0] >= 200 and data.shape[1] == len(columns) and np.isfinite(data).all()
    np.testing.assert_allclose(np.diff(data[:, 0]), sc.step, rtol=1e-6)
    assert f"the {data.shape[0] - 1} steps computed before are in {tmp_path / 'run' / 'results.csv'}" in str(err.value)


def test_results_csv_that_is_a_folder_is_refused_before_the_run(tmp_path, build):
    """Issue 25: the whole run computed, summary.json said completed, the rows stayed in .part."""
    sc = load_scenario(hover_copy(tmp_path, 2), FlapFsiLibrary(build))
    (tmp_path / "run" / "results.csv").mkdir(parents=True)
    with pytest.raises(Exception, match="results.csv is a folder"):
        Master(sc).run(tmp_path / "run")
    assert not (tmp_path / "run" / "summary.json").exists()


def test_memory_of_a_run_does_not_grow_with_its_length(tmp_path, build):
    """The rows go to disk in blocks; only a block and the last wingbeat of the harmonic
    variables stay in memory (benchmarks/run_memory.py measures the process's peak)."""
    seen = []
    original = Recorder.open

    def spy(self):
        seen.append(self)
        original(self)
    for wingbeats in (2, 60):
        sc = load_scenario(hover_copy(tmp_path, wingbeats, f"h{wingbeats}.toml"), FlapFsiLibrary(build))
        Recorder.open = spy
        try:
            result = Master(sc).run(tmp_path / f"run{wingbeats}")
        finally:
            Recorder.open = original
        assert result.time.size == 100 * wingbeats + 1
    short, long = seen
    assert long._block.shape == (BLOCK_ROWS, 36) and short._block.shape[0] <= BLOCK_ROWS
    assert long._ring.shape == short._ring.shape == (201, 6)    # two wingbeats of the 6 harmonic columns


def test_three_concurrent_first_builds_of_a_new_wing(tmp_path, hawkmoth_wing):
    """Three runs at once with a wing nobody has built yet: one builds, the others wait for it;
    all three run, and every FMU they load is whole."""
    arrays = {k: getattr(hawkmoth_wing, k) for k in ("planform_y", "planform_x_le", "planform_x_te",
                                                     "x", "y", "dm", "phi", "zeta")}
    wing = tmp_path / "new_wing.npz"
    np.savez(wing, f_n=np.array([61.0, 77.0]), **arrays)
    build = tmp_path / "empty_build"
    scenario = hover_copy(tmp_path, 1)
    runs = [flapfsi(build, "run", scenario, "--wing", wing, "--out", tmp_path / f"run{i}") for i in range(3)]
    results = [p.communicate(timeout=300) for p in runs]
    for p, (_, err) in zip(runs, results):
        assert p.returncode == 0, err
        assert "Traceback" not in err
    fmus = {json.loads((tmp_path / f"run{i}" / "summary.json").read_text())["fmus"]["structure"]["file"]
            for i in range(3)}
    assert len(fmus) == 1                                    # one build, shared
    cache = Path(next(iter(fmus))).parent
    assert sorted(p.name for p in cache.glob("*.fmu")) == [
        "BetLoad.fmu", "BetLoadDoubledLift.fmu", "BetLoadSpanwise.fmu", "KinematicsDriver.fmu", "ModalStructure.fmu",
        "TableLoad.fmu"]
    assert not list(cache.glob(".build-*")) and not list(cache.glob("*.tmp"))


@pytest.mark.parametrize("command, signum, code", [("reference", signal.SIGINT, 130), ("accuracy", signal.SIGTERM, 143)])
def test_reference_and_accuracy_stop_cleanly(tmp_path, build, command, signum, code):
    scenario = hover_copy(tmp_path, 400 if command == "reference" else 10)
    out, tmpdir = tmp_path / command, tmp_path / "tmp"
    tmpdir.mkdir()
    extra = ["--steps", "25,50,100,3200", "--orders", "2"] if command == "accuracy" else []
    if command == "reference":
        p = flapfsi(build, command, scenario, "--out", out, *extra, tmpdir=tmpdir)
        wait_for(lambda: rows_in(out / "results.csv.part") > 300, what="solved rows")
        p.send_signal(signum)
        _, err = p.communicate(timeout=180)
    else:   # the refinements run in memory: the progress bar on a terminal says when the 3200-step one began
        import pty
        screen, terminal = pty.openpty()
        p = flapfsi(build, command, scenario, "--out", out, *extra, tmpdir=tmpdir, stderr=terminal)
        os.close(terminal)
        seen = b""
        os.set_blocking(screen, False)

        def read() -> bytes:
            try:
                return os.read(screen, 65536)
            except (BlockingIOError, OSError):
                return b""

        def begun() -> bool:
            nonlocal seen
            seen += read()
            return b"4/5" in seen          # the reference and three refinements done: the fourth under way
        wait_for(begun, what="the last refinement")
        p.send_signal(signum)
        p.wait(timeout=180)
        os.set_blocking(screen, True)
        err = seen.decode(errors="replace")
        while chunk := read():
            err += chunk.decode(errors="replace")
        os.close(screen)
    assert p.returncode == code, err
    assert "Traceback" not in err and "interrupted" in err
    assert list(tmpdir.iterdir()) == []
    if command == "reference":
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "interrupted" and summary["kind"].startswith("monolithic")
        columns, data = read_results(out)
        assert data.shape[0] == summary["time"]["steps_done"] + 1 >= 301
        np.testing.assert_allclose(np.diff(data[:, 0]), 4e-4, rtol=1e-6)
    else:
        table = (out / "accuracy.md").read_text()
        assert "(interrupted)" in table and "| 100 | 2 |" in table and "| 3200 |" not in table


@pytest.mark.parametrize("what", ["run", "reference"])
def test_a_signal_just_after_the_results_file_opened_is_an_interrupted_run(tmp_path, build, monkeypatch, what):
    """The results file exists (a watcher may have seen it) and the stepping has not begun: a
    signal there is noted like one between steps, so the run (or the monolithic reference) stops
    at its first chance with whole files and RunInterrupted, never an Interrupted from set-up
    that leaves a .part behind."""
    from flapfsi.orchestrator.master import RunInterrupted
    from flapfsi.studies.reference import reference_run
    opened = Recorder.open

    def open_then_signal(self):
        opened(self)
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Recorder, "open", open_then_signal)
    sc = load_scenario(hover_copy(tmp_path, 2), FlapFsiLibrary(build))
    out = tmp_path / "run"
    caught = None
    try:
        Master(sc).run(out) if what == "run" else reference_run(sc, out)
    except BaseException as exc:  # noqa: BLE001 - an Interrupted (a KeyboardInterrupt) would end pytest itself
        caught = exc
    assert isinstance(caught, RunInterrupted) and "interrupted by SIGINT" in str(caught), repr(caught)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == "SIGINT"
    columns, data = read_results(out)
    assert data.shape == (summary["time"]["steps_done"] + 1, len(columns)) and np.isfinite(data).all()
    assert not (out / "results.csv.part").exists() and not (out / "summary.json.part").exists()
