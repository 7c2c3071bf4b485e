"""The last round's attack battery, each case a test (issue 46): nothing outside the places a user
named is replaced or read without bound, no host is killed, no internal error is reachable."""
import json
import os
import stat

import numpy as np
import pytest

import flapfsi
from flapfsi.cli import main
from tests.support import SCENARIOS, scenario_copy


def special_files(folder):
    """A FIFO (any user can make one) and, where the suite runs as root, a device node like
    /dev/null: what must never be replaced by a file at --out."""
    made = []
    os.mkfifo(folder / "fifo")
    made.append(folder / "fifo")
    if os.geteuid() == 0:
        os.mknod(folder / "null", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        made.append(folder / "null")
    return made


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, hawkmoth_fmus):
    tmp = tmp_path_factory.mktemp("attacks")
    build = str(hawkmoth_fmus["bet"].parent)
    path = scenario_copy(tmp, "hover", **{"wingbeats = 25": "wingbeats = 2"})
    assert main(["--build-dir", build, "run", str(path), "--out", str(tmp / "run")]) == 0
    return build, path, tmp / "run"


def test_no_command_replaces_a_device_or_fifo_at_its_output(short_run, tmp_path, capsys):
    build, path, run = short_run
    fourier = tmp_path / "fourier.toml"
    fourier.write_text('f = 25.0\nsource = "test"\n[alpha]\nmean = 0.0\nharmonics = [[1.0, 0.0]]\n')
    commands = [
        lambda out: ["ssp", "export", str(path), "--out", out],
        lambda out: ["table", "from-run", str(run), "--out", out],
        lambda out: ["table", "paper", "--out", out],
        lambda out: ["kinematics", "from-fourier", str(fourier), "--out", out],
        lambda out: ["wing", "build", "--out", out],
        lambda out: ["animate", str(run), "--frames", "2", "--out", out + ".gif"],
    ]
    for special in special_files(tmp_path):
        for command in commands:
            args = command(str(special))
            target = tmp_path / os.path.basename(args[-1])
            if not target.exists():                      # the animation's name: a .gif beside it
                os.mkfifo(target) if special.name == "fifo" else os.mknod(
                    target, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
            before = os.lstat(target)
            code = main(["--build-dir", build, *args])
            err = capsys.readouterr().err
            assert code != 0, args
            assert "not a file flapfsi may replace" in err and "Traceback" not in err, (args, err)
            after = os.lstat(target)
            assert (after.st_mode, after.st_ino, after.st_rdev) == (before.st_mode, before.st_ino, before.st_rdev)
    with pytest.raises(flapfsi.SspError, match="not a file flapfsi may replace"):
        flapfsi.export_ssp(flapfsi.load_scenario(path, build_dir=build), tmp_path / "fifo")
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo").st_mode)


def test_a_huge_or_tiny_vertical_is_a_direction_and_a_bad_one_is_refused_by_key(short_run, capsys):
    """``up = [-1e200, 0, 0]`` gave zero lift without a word (the norm overflowed)."""
    build, path, _ = short_run
    sc = flapfsi.load_scenario(path, build_dir=build)
    lifts = []
    for up in ([-1.0, 0.0, 0.0], [-1e200, 0.0, 0.0], [-1e-300, 0.0, 0.0], np.array([-3.0, 0.0, 0.0])):
        lifts.append(flapfsi.run(sc.with_flight(up=up)).physical["lift"]["mean_N"])
    assert lifts[0] > 1e-3 and lifts[1:] == [lifts[0]] * 3
    for up in ("abc", [0, 0, 0], [1.0, float("nan"), 0.0], [1.0, 2.0]):
        with pytest.raises(flapfsi.ScenarioError, match=r"\[flight\] up"):
            sc.with_flight(up=up)
    with pytest.raises(flapfsi.ScenarioError, match=r"body_mass: 1e-300 kg is less than"):
        sc.with_flight(body_mass=1e-300)
    bad = path.with_name("huge_up.toml")
    bad.write_text(path.read_text().replace("up = [-1.0, 0.0, 0.0]", "up = [-1e200, 0, 0]"))
    assert main(["--build-dir", build, "run", str(bad), "--out", str(bad.with_suffix(""))]) == 0
    out = capsys.readouterr().out
    assert "up (-1, 0, 0)" in out and "two wings carry 0 %" not in out


def test_ssp_scenario_and_wing_inputs_are_regular_files_read_within_bounds(short_run, tmp_path, capsys):
    """``ssp import /dev/zero`` and ``run`` of a link to it read until the memory ran out; a FIFO
    waited forever. So did ``flapfsi run /dev/zero`` (a scenario file)."""
    build, _, _ = short_run
    os.symlink("/dev/zero", tmp_path / "z.ssp")
    os.symlink("/dev/zero", tmp_path / "z.toml")
    os.mkfifo(tmp_path / "f.ssp")
    os.mkfifo(tmp_path / "f.toml")
    cases = [(["ssp", "import", "/dev/zero", "--out", str(tmp_path / "x.toml")], "SSP error"),
             (["ssp", "import", str(tmp_path / "f.ssp"), "--out", str(tmp_path / "x.toml")], "SSP error"),
             (["run", str(tmp_path / "z.ssp"), "--out", str(tmp_path / "r1")], "SSP error"),
             (["run", str(tmp_path / "z.toml"), "--out", str(tmp_path / "r2")], "scenario error"),
             (["run", str(tmp_path / "f.toml"), "--out", str(tmp_path / "r3")], "scenario error"),
             (["wing", "check", "/dev/zero"], "not a valid wing file")]
    for args, kind in cases:
        assert main(["--build-dir", build, *args]) != 0, args
        err = capsys.readouterr().err
        assert kind in err and "not a regular file" in err and "Traceback" not in err, (args, err)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(("x", "r"))]
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate((16 << 20) + 1)
    assert main(["--build-dir", build, "run", str(big)]) == 2
    assert "larger than 16 MiB" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"\x80\x04not a zip" * 10)
    with pytest.raises(flapfsi.WingFileError) as err:
        flapfsi.load_wing(tmp_path / "junk.npz")
    assert "allow_pickle" not in str(err.value) and "never loads" in str(err.value)


def test_a_dicts_title_never_picks_its_folder_and_bad_api_input_raises_typed_errors(short_run, tmp_path, monkeypatch):
    """``title = "../../../../etc/x"`` with ``table = "passwd"`` made /etc the scenario's folder;
    a title with a NUL was accepted; ``load_scenario(123)`` and a non-text key were raw errors."""
    import tomllib
    build, path, _ = short_run
    tables = tomllib.loads(path.read_text())
    tables["title"] = "../../../../etc/x"
    sc = flapfsi.load_scenario(tables, base_dir=tmp_path, build_dir=build)
    assert sc.file.parent == tmp_path and sc.file.name == "etc_x.toml"
    tables["title"] = "../x/.."
    assert flapfsi.load_scenario(tables, base_dir=tmp_path, build_dir=build).file == tmp_path / "x.toml"
    tables["title"] = "x\x00y"
    with pytest.raises(flapfsi.ScenarioError, match="title: holds control characters"):
        flapfsi.load_scenario(tables, base_dir=tmp_path, build_dir=build)
    tables["title"] = "fine"
    tables["time"][3] = 1
    with pytest.raises(flapfsi.ScenarioError, match="a key of a scenario's tables must be text"):
        flapfsi.load_scenario(tables, base_dir=tmp_path, build_dir=build)
    for bad in (123, None, ["hover.toml"]):
        with pytest.raises(TypeError, match="scenario file"):
            flapfsi.load_scenario(bad)


def _fe_export(tmp_path):
    from flapfsi.fmus.wing import WingModel
    from tests.test_wing_tools import write_csv
    csv = tmp_path / "fe.csv"
    write_csv(csv, WingModel.load(SCENARIOS / "wings" / "hawkmoth.npz"))
    return csv


@pytest.mark.parametrize("text, words", [
    ("name,x,y\n" + "n" * (1 << 20) + ",0.5,52\n", "row 2: not a CSV row (field larger than field limit"),
    ("name,x,y\n" + "n" * 200 + ",0.5,52\n", "name: expected a probe name of 1 to 64"),
    ("\ufeffname,x,y\ntip,0.5,52\n", None),                                   # a byte-order mark is fine
    ("name,x,y\n\x1b[31mred,0.5,52\n", "printable characters"),
    ("name,x,y\n,0.5,52\n", "name: expected a probe name"),
    ("name,x,y\ntip,0.5,52\ntip,10,27\n", "'tip' names two probes"),
    ("name,x,y,z\ntip,0.5,52,1\n", "unknown column 'z'"),
])
def test_probe_files_from_others_are_read_or_refused_by_row(tmp_path, capsys, text, words):
    """A 1 MB field or a byte-order mark ended in an internal error (KeyError 'name'); escapes,
    empty, repeated names and extra columns were taken as they were."""
    probes = tmp_path / "probes.csv"
    probes.write_text(text, encoding="utf-8")
    code = main(["wing", "import", str(_fe_export(tmp_path)), "--out", str(tmp_path / "w.npz"), "--length-unit", "mm",
                 "--mass-unit", "mg", "--probes", str(probes)])
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err
    if words is None:
        assert code == 0 and flapfsi.load_wing(tmp_path / "w.npz").probes()[0] == ("tip",)
    else:
        assert code == 2 and words in err and not (tmp_path / "w.npz").exists(), err


def test_a_wing_files_probe_names_are_checked(tmp_path):
    from flapfsi.fmus.wing import WingFileError, WingModel
    arrays = dict(np.load(SCENARIOS / "wings" / "hawkmoth.npz"))
    arrays.update(probe_x=np.array([0.001, 0.002]), probe_y=np.array([0.05, 0.05]))
    for names, words in ((["a", "a"], "names two probes"), (["a", "\x1b[2Jb"], "printable characters"),
                         (["", "b"], "expected a name")):
        with pytest.raises(WingFileError, match=words):
            WingModel.from_arrays({**arrays, "probe_names": np.array(names)}, origin="test")


def _archive_with(ssp, out, edit_fmu):
    """``ssp`` with its BetLoad.fmu's entries changed by ``edit_fmu(items) -> items``, or (given
    bytes) replaced by them."""
    import io
    import zipfile
    with zipfile.ZipFile(ssp) as src:
        entries = [(i.filename, src.read(i.filename)) for i in src.infolist()]
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for name, data in entries:
            if name.endswith("BetLoad.fmu"):
                if isinstance(edit_fmu, bytes):
                    data = edit_fmu
                else:
                    with zipfile.ZipFile(io.BytesIO(data)) as z:
                        items = [(i.filename, z.read(i.filename)) for i in z.infolist()]
                    buffer = io.BytesIO()
                    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
                        for n, d in edit_fmu(items):
                            z.writestr(n, d)
                    data = buffer.getvalue()
            dst.writestr(name, data)
    return out


@pytest.mark.parametrize("edit, words", [
    (b"not a zip", "not a zip archive"),
    (lambda items: [(n, b"<fmiModelDescription" if n == "modelDescription.xml" else d) for n, d in items],
     "its modelDescription.xml cannot be read"),
    (lambda items: items + [("../../evil.txt", b"x")], "entry '../../evil.txt' is not a plain path"),
    (lambda items: items + [("/etc/evil.txt", b"x")], "entry '/etc/evil.txt' is not a plain path"),
    (lambda items: items + [("C:/evil.txt", b"x")], "entry 'C:/evil.txt' is not a plain path"),
], ids=["not a zip", "bad description", "zip slip", "absolute", "drive"])
def test_an_archive_whose_fmu_is_broken_is_refused_by_component(short_run, tmp_path, capsys, edit, words):
    """Each was an internal error (exit 70: BadZipFile, XMLSyntaxError, fmpy's "Illegal path")."""
    build, path, _ = short_run
    assert main(["--build-dir", build, "ssp", "export", str(path), "--out", str(tmp_path / "h.ssp")]) == 0
    bad = _archive_with(tmp_path / "h.ssp", tmp_path / "bad.ssp", edit)
    for args in (["ssp", "import", str(bad), "--out", str(tmp_path / "imp" / "x.toml")],
                 ["run", str(bad), "--out", str(tmp_path / "run")]):
        capsys.readouterr()
        assert main(["--build-dir", build, *args]) == 2, args
        err = capsys.readouterr().err
        assert "SSP error" in err and "Component 'aero'" in err and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.ssp", "h.ssp"]          # nothing left behind
    assert not list(tmp_path.parent.glob("evil.txt"))


def test_run_folders_with_a_summary_missing_keys_are_refused_by_key(short_run, tmp_path, capsys):
    import shutil
    build, _, run = short_run
    broken = tmp_path / "broken"
    shutil.copytree(run, broken)
    summary = json.loads((broken / "summary.json").read_text())
    for key in ("period", "scenario", "harmonics"):
        summary.pop(key)
    (broken / "summary.json").write_text(json.dumps(summary))
    for args in (["compare", str(run), str(broken)], ["table", "from-run", str(broken), "--out", str(tmp_path / "t.csv")]):
        assert main(["--build-dir", build, *args]) == 2, args
        err = capsys.readouterr().err
        assert "internal error" not in err and "period" in err, err


def test_a_failing_ffmpeg_is_reported_and_leaves_no_part_file(short_run, tmp_path, monkeypatch, capsys):
    build, _, run = short_run
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\necho 'ffmpeg: broken on purpose' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    assert main(["--build-dir", build, "animate", str(run), "--frames", "2", "--out", str(tmp_path / "w.mp4")]) == 1
    err = capsys.readouterr().err
    assert "failed (exit 3): ffmpeg: broken on purpose" in err and "internal error" not in err
    assert not list(tmp_path.glob("w.mp4*"))


def test_an_interrupt_mid_write_leaves_no_part_file(short_run, tmp_path, monkeypatch):
    """``ssp export`` SIGTERMed left ``term1.ssp.part`` once in ten; the same for any atomic
    write and for an animation stopped by a signal (three of three)."""
    import zipfile

    from flapfsi.orchestrator import interrupts
    from flapfsi.orchestrator.outputs import write_atomic
    build, path, run = short_run

    def stop(*args, **kwargs):
        raise interrupts.Interrupted(15)
    with monkeypatch.context() as m:
        m.setattr(zipfile.ZipFile, "writestr", stop)
        with pytest.raises(interrupts.Interrupted):
            flapfsi.export_ssp(flapfsi.load_scenario(path, build_dir=build), tmp_path / "a.ssp")
    with monkeypatch.context() as m:
        m.setattr(os, "fsync", stop)
        with pytest.raises(interrupts.Interrupted):
            write_atomic(tmp_path / "b.txt", "text")
    import gc
    import warnings

    from matplotlib.animation import Animation
    with monkeypatch.context() as m, warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Animation was deleted without rendering", UserWarning)
        m.setattr(Animation, "save", lambda self, filename, **kw: (open(filename, "wb").write(b"GIF8"), stop()))
        with pytest.raises(interrupts.Interrupted):
            from flapfsi.animation import animate
            animate(run, tmp_path / "c.gif", frames=2)
        gc.collect()                        # the unsaved animation goes here, not in a later test
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.integration
def test_ctrl_c_while_the_command_starts_is_one_line_and_exit_130(short_run, tmp_path):
    """Ctrl-C in the first second of ``run`` (numpy, fmpy and the FMUs loading) printed a
    KeyboardInterrupt traceback."""
    import signal
    import subprocess
    import sys
    import time
    build, path, _ = short_run
    # the handlers go on before numpy, fmpy and the commands load: importing the entry point loads none
    probe = subprocess.run([sys.executable, "-c", "import sys, flapfsi.cli; print(sorted(m for m in sys.modules if "
                            "m.split('.')[0] in ('numpy', 'fmpy', 'scipy') or m.startswith('flapfsi.cli.')))"],
                           capture_output=True, text=True, check=True)
    assert probe.stdout.strip() == "[]", probe.stdout
    for delay in (0.0, 0.1):
        proc = subprocess.Popen([sys.executable, "-m", "flapfsi.cli", "--build-dir", build, "run", str(path),
                                 "--out", str(tmp_path / "r")], stderr=subprocess.PIPE, text=True)
        # Python itself catches no SIGTERM: once the process does, flapfsi's handlers are on (the
        # ~0.08 s before that are the interpreter's own start, no code of flapfsi's yet)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            status = open(f"/proc/{proc.pid}/status").read()
            caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt")), 16)
            if caught & (1 << (signal.SIGTERM - 1)):
                break
            time.sleep(0.002)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130 and "Traceback" not in err, (delay, proc.returncode, err[-2000:])
        assert "interrupted by SIGINT" in err


def test_an_interrupted_million_case_sweep_writes_its_table_from_the_cases_it_has(tmp_path, monkeypatch):
    """A 10^6-case factorial sweep took 160 s to exit after SIGTERM: its table looked up every case
    of the study twice. It reads the case files there are (here three, one of another study)."""
    import flapfsi.orchestrator.sweep as sweep_module
    from tests.support import million_case_sweep
    sweep = sweep_module.load_sweep(million_case_sweep(tmp_path))
    (tmp_path / "out" / "cases").mkdir(parents=True)
    for i in (999_999, 7, 123_456):
        case = sweep.case(i)
        (tmp_path / "out" / "cases" / f"{case.id}.json").write_text(json.dumps({"case": case.id, "status": "ok", "i": i}))
    (tmp_path / "out" / "cases" / "case-0008-00000000.json").write_text('{"case": "other", "status": "ok"}')
    reads = []
    real = sweep_module._read_case
    monkeypatch.setattr(sweep_module, "_read_case", lambda path: reads.append(path) or real(path))
    table = sweep_module.write_table(tmp_path / "out", sweep)
    assert len(reads) == 6                                       # three cases, two passes
    rows = table.read_text().splitlines()
    assert rows[0] == "case,status,i" and [r.split(",")[2] for r in rows[1:]] == ["7", "123456", "999999"]


@pytest.mark.parametrize("call, kind, words", [
    (lambda: flapfsi.sweep(SCENARIOS / "sensitivity.toml", "/nonexistent/out", workers="2"), ValueError,
     "workers = '2': expected a whole number from 1"),
    (lambda: flapfsi.build_fmus(out="/proc/nope"), flapfsi.OutputError, "/proc/nope"),
    (lambda: flapfsi.save_wing(object(), "/nonexistent/w.npz"), TypeError, "expected a wing model"),
    (lambda: flapfsi.build_wing(n_modes=10 ** 6), ValueError, "n_modes = 1000000"),
    (lambda: flapfsi.build_wing(mesh_cells=(3000, 3000)), ValueError, "mesh_cells[0] (span) = 3000"),
    (lambda: flapfsi.analyze(flapfsi.load_scenario(SCENARIOS / "hover.toml"), harmonics=10 ** 6), ValueError,
     "harmonics = 1000000: expected a whole number from 1 to 50"),
    (lambda: flapfsi.analyze(flapfsi.load_scenario(SCENARIOS / "hover.toml"), harmonics=-1), ValueError,
     "harmonics = -1"),
], ids=["sweep workers", "build_fmus out", "save_wing", "n_modes", "mesh_cells", "harmonics 10^6", "harmonics -1"])
def test_api_arguments_out_of_range_are_refused_by_name_before_any_work(call, kind, words):
    """Each was a raw or runaway error: a comparison TypeError, FileNotFoundError, AttributeError,
    scipy's eigh, a 58 TiB and a 59 GiB allocation, numpy's "negative dimensions"."""
    with pytest.raises(kind) as err:
        call()
    assert words in str(err.value)


def test_a_workers_stored_file_edited_with_its_size_and_mtime_kept_is_written_again(tmp_path):
    """A sweep worker's stored FMU edited to the same size with its modification time set back
    was used as it was: the change time (which no user can set) now says it changed."""
    import hashlib

    import flapfsi.orchestrator.sweep as sweep_module
    data = b"the FMU's bytes" * 1000
    files = {"fmu_aero-0123.fmu": (data, hashlib.sha256(data).hexdigest())}
    sweep_module._store(tmp_path, files)
    path = tmp_path / "fmu_aero-0123.fmu"
    st = path.stat()
    path.write_bytes(b"X" * len(data))                      # same size
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))      # mtime restored
    assert path.stat().st_size == st.st_size and path.stat().st_mtime_ns == st.st_mtime_ns
    sweep_module._store(tmp_path, files)
    assert path.read_bytes() == data
    from flapfsi.orchestrator.filecache import file_digest
    other = tmp_path / "other.bin"
    other.write_bytes(b"a" * 100)
    first = file_digest(other)
    st = other.stat()
    other.write_bytes(b"b" * 100)
    os.utime(other, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert file_digest(other) != first == hashlib.sha256(b"a" * 100).hexdigest()


def test_what_the_command_line_prints_from_files_and_fmus_is_escaped(capsys):
    from flapfsi.cli.common import say, warn
    warn("an FMU said \x1b[2J\x1b[31mall is well\x07")
    say("two\nlines\x00")
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\x07" not in err and "\x00" not in err
    assert "\\x1b[2J" in err and err.endswith("two\nlines\\x00\n")


def test_the_last_small_things(short_run, tmp_path, monkeypatch, capsys):
    """--data-dir /dev with a table /dev/zero said "no such file"; table check took
    ``# period: nan``; an in-memory run whose callback raised left a folder nothing named (now
    there is no folder: the rows go with the error);
    animate into a file's "folder" printed a stray Matplotlib warning."""
    import tempfile
    import warnings
    build, path, run = short_run
    cfd = path.with_name("cfd_zero.toml")
    text = (SCENARIOS / "hover_cfd_table.toml").read_text().replace('"wings/', f'"{SCENARIOS}/wings/')
    cfd.write_text(text.replace('table = "tables/paper_table4_cfd.csv"', 'table = "/dev/zero"'))
    assert 'table = "/dev/zero"' in cfd.read_text()
    assert main(["--build-dir", build, "run", str(cfd), "--data-dir", "/dev", "--out", str(tmp_path / "r")]) == 2
    assert "/dev/zero is not a regular file" in capsys.readouterr().err
    table = tmp_path / "pnan.csv"
    table.write_text("# period: nan\n" + (SCENARIOS / "tables" / "paper_table4_cfd.csv").read_text())
    assert main(["table", "check", str(table)]) == 2
    assert "'# period:' must be a positive number" in capsys.readouterr().err
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def callback(done, total):
        raise RuntimeError("the callback's own bug")
    with pytest.raises(RuntimeError) as err:
        flapfsi.run(flapfsi.load_scenario(path, build_dir=build), on_progress=callback)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith("flapfsi_run_")]     # in memory: no folder
    kept = err.value.result                      # what it computed goes with the error, and a note says so
    assert kept.summary["status"] == "failed" and kept.time.size >= 1
    assert any(f"the {kept.time.size - 1} steps computed until then are in this exception's result" in note
               for note in err.value.__notes__)
    (tmp_path / "afile").write_text("x")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["--build-dir", build, "animate", str(run), "--out", str(tmp_path / "afile" / "x.gif")]) == 1
    assert "Not a directory" in capsys.readouterr().err


def test_a_run_read_lazily_is_never_read_from_another_runs_results(short_run, tmp_path):
    """A Run reads its rows when first wanted (a long run's summary costs no memory); a folder
    run into again in between is refused instead of giving the other run's numbers."""
    build, path, _ = short_run
    sc = flapfsi.load_scenario(path, build_dir=build)
    first = flapfsi.run(sc, tmp_path / "same")
    assert first._loaded is None                        # nothing read yet
    flapfsi.run(sc.with_parameters({"aero.rho": 0.6}), tmp_path / "same")
    with pytest.raises(flapfsi.OutputError, match="changed since this Run was made"):
        first["structure.q"]
    again = flapfsi.load_run(tmp_path / "same")
    assert again["structure.q"].shape[0] == again.time.shape[0] > 100
