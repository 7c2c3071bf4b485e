"""Built FMUs: valid model descriptions, unique module names, reuse in one process."""
import importlib.util
import json
import marshal
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from flapfsi.fmus.build import ROLES, source_digest


def test_model_descriptions_validate(hawkmoth_fmus):
    for name, path in hawkmoth_fmus.items():
        assert validate_fmu(str(path)) == [], name


def test_each_fmu_ships_its_modules_under_its_own_name(hawkmoth_fmus):
    digest = source_digest()
    tops = {}
    for name, path in hawkmoth_fmus.items():
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            module = z.read("resources/slavemodule.txt").decode().strip()
        assert module == f"flapfsi_{name}_{digest}"
        tops[name] = {n.split("/")[1] for n in names if n.startswith("resources/") and n.count("/") >= 2}
        assert f"flapfsi_{name}_{digest}_lib" in tops[name]
        assert ("resources/wing.npz" in names) == ROLES[name].needs_wing
    own = [t - {"pythonfmu", "__pycache__"} for t in tops.values()]
    assert not set.intersection(*own)                 # no shared package name between FMUs


def test_fmus_can_be_instantiated_again_and_again(hawkmoth_fmus):
    """pythonfmu 0.7 frees the entry module's namespace on every instantiation unless the entry
    script guards it (fmus/build.py); run every FMU several times in this one process."""
    for _ in range(4):
        for path in hawkmoth_fmus.values():
            res = fmpy.simulate_fmu(str(path), stop_time=2e-3, step_size=1e-3)
            assert res["time"][-1] == pytest.approx(2e-3)


def test_units_and_descriptions(hawkmoth_fmus):
    md = fmpy.read_model_description(str(hawkmoth_fmus["structure"]))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["Omega[1]"].unit == "rad/s" and by_name["f_n[2]"].unit == "Hz"
    assert all(v.description for v in md.modelVariables)
    assert float(md.defaultExperiment.stepSize) == pytest.approx(4e-4)


def test_building_leaves_no_staged_modules_behind(tmp_path):
    """pythonfmu's builder imports the staged entry script; the build must not leave that package
    (whose folder it deletes) in sys.modules, or instances of the same build in this process
    would find it there and fail on any module they import later."""
    import sys

    from flapfsi.fmus.build import build_fmus, source_digest
    from flapfsi.library import DEFAULT_WING
    build_fmus(DEFAULT_WING, tmp_path, roles=["kinematics"])
    staged = [m for m in sys.modules if m.startswith(f"flapfsi_kinematics_{source_digest()}")]
    assert staged == []
    res = fmpy.simulate_fmu(str(tmp_path / "KinematicsDriver.fmu"), stop_time=2e-3, step_size=1e-3,
                            start_values={"table": str(DEFAULT_WING.parents[1] / "kinematics" / "synthetic_hover.csv")})
    assert res["alpha"][0] == pytest.approx(np.radians(2.0), rel=1e-9)


def test_a_build_after_an_fmu_ran_in_a_fresh_process_has_binaries(hawkmoth_fmus, tmp_path):
    """An FMU run before anything imported pythonfmu imports pythonfmu from its own resources,
    a runtime copy without FMU binaries; a build afterwards in that process must still use the
    installed pythonfmu (it once wrote FMUs with no binaries at all, and cached them)."""
    import subprocess
    import sys
    script = f"""
import sys, zipfile, fmpy
fmpy.simulate_fmu({str(hawkmoth_fmus["kinematics"])!r}, stop_time=2e-3, step_size=1e-3)
assert "pythonfmu" in sys.modules and "resources" in sys.modules["pythonfmu"].__file__
from flapfsi.fmus.build import build_fmus
from flapfsi.library import DEFAULT_WING
fmu = build_fmus(DEFAULT_WING, {str(tmp_path)!r}, roles=["kinematics"])["kinematics"]
names = zipfile.ZipFile(fmu).namelist()
assert "binaries/linux64/KinematicsDriver.so" in names, names
res = fmpy.simulate_fmu(str(fmu), stop_time=2e-3, step_size=1e-3)
print("ok", res["alpha"][-1])
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.startswith("ok"), done.stderr[-3000:]


def test_each_module_ships_its_bytecode_checked_against_its_source(hawkmoth_fmus):
    """Hash-based (PEP 552, checked): valid however the unpacking sets the files' times."""
    for fmu in hawkmoth_fmus.values():
        with zipfile.ZipFile(fmu) as z:
            sources = [n for n in z.namelist() if n.startswith("resources/") and n.endswith(".py")]
            assert len(sources) > 10
            for name in sources:
                source, pyc = z.read(name), z.read(importlib.util.cache_from_source(name))
                assert pyc[:4] == importlib.util.MAGIC_NUMBER
                assert int.from_bytes(pyc[4:8], "little") == 0b11, name      # hash-based, checked
                assert pyc[8:16] == importlib.util.source_hash(source), name
                assert marshal.loads(pyc[16:]) == compile(source, name, "exec", dont_inherit=True), name


def test_a_host_compiles_none_of_an_fmus_modules(hawkmoth_fmus, tmp_path):
    """Every run unpacks the FMUs into a new folder; PYTHONDONTWRITEBYTECODE as on this machine."""
    script = tmp_path / "compiled.py"
    script.write_text(f"""
import importlib._bootstrap_external as bootstrap, json, sys
import fmpy
compiled, original = [], bootstrap.SourceLoader.source_to_code
def source_to_code(self, data, path, *args, **kwargs):
    compiled.append(str(path))
    return original(self, data, path, *args, **kwargs)
bootstrap.SourceLoader.source_to_code = source_to_code
for fmu in {sorted(map(str, hawkmoth_fmus.values()))!r}:
    fmpy.simulate_fmu(fmu, stop_time=2e-3, step_size=1e-3)
print(json.dumps(compiled))
""")
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, check=True)
    compiled = json.loads(out.stdout.splitlines()[-1])
    assert [p for p in compiled if "/resources/" in p] == []
    assert "flapfsi_" not in " ".join(compiled)


def test_only_the_platform_built_and_tested_is_shipped(hawkmoth_fmus):
    """pythonfmu also packs a win64 DLL, never built or tested here and without the launcher:
    the build leaves it out, so hosts see linux64 only (`fmpy info`: Platforms linux64)."""
    for fmu in hawkmoth_fmus.values():
        with zipfile.ZipFile(fmu) as z:
            binaries = sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
        assert binaries and all(n.startswith("binaries/linux64/") for n in binaries), (fmu.name, binaries)


def test_an_instance_says_which_python_and_numpy_it_runs_on(hawkmoth_fmus):
    """In a subprocess: fmpy keeps one global logger proxy, and a custom logger passed to
    simulate_fmu leaves it dangling once the call returns (a later FMU log in the process crashes)."""
    import json
    import re
    import subprocess
    import sys
    script = ("import fmpy, json, sys\nmsgs = []\n"
              "fmpy.simulate_fmu(sys.argv[1], stop_time=4e-4, step_size=4e-4, debug_logging=True,\n"
              "                  logger=lambda c, n, s, cat, m: msgs.append(m.decode()))\n"
              "print('RESULT ' + json.dumps(msgs))")
    done = subprocess.run([sys.executable, "-c", script, str(hawkmoth_fmus["structure"])],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-1500:]
    msgs = json.loads(next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))[7:])
    line = next(m for m in msgs if "numpy" in m)
    m = re.search(r"Python (\S+) \((.+)\), numpy (\S+) \((.+)\)", line)
    assert m and m.group(1) == sys.version.split()[0] and m.group(3) == np.__version__, line
    assert Path(m.group(4), "__init__.py").exists(), line


def observed_feedthrough(path: Path, folder: Path, two_way: bool = False) -> dict[str, set[str]]:
    """What each Real output follows at once: after three steps, each input changed alone (and
    set back); an output whose value moves with it depends on it directly. ``folder``: where
    the FMU is unpacked."""
    from fmpy.fmi2 import FMU2Slave
    md = fmpy.read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path), str(folder)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="probe")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    if two_way:
        fmu.setBoolean([next(v.valueReference for v in md.modelVariables if v.name == "two_way")], [True])
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    fmu.enterInitializationMode()
    fmu.setReal([v.valueReference for v in ins], [0.3 + 0.01 * i for i in range(len(ins))])
    fmu.exitInitializationMode()
    for k in range(3):
        fmu.doStep(k * 1e-3, 1e-3)
    seen = {o.name: set() for o in outs}
    for v in ins:
        old = fmu.getReal([v.valueReference])[0]
        fmu.setReal([v.valueReference], [old])
        before = fmu.getReal([o.valueReference for o in outs])
        fmu.setReal([v.valueReference], [old + 0.5])
        after = fmu.getReal([o.valueReference for o in outs])
        fmu.setReal([v.valueReference], [old])
        for o, a, b in zip(outs, before, after):
            if a != b:
                seen[o.name].add(v.name)
    fmu.terminate()
    fmu.freeInstance()
    return seen


def declared_dependencies(path: Path) -> dict[str, set[str]]:
    md = fmpy.read_model_description(str(path))
    return {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}


@pytest.mark.parametrize("role, two_way", [("bet", False), ("bet", True), ("bet_spanwise", True), ("structure", False),
                                           ("table", False), ("kinematics", False)])
def test_each_output_declares_the_inputs_it_follows_directly(hawkmoth_fmus, tmp_path, role, two_way):
    """Issue 28: no dependencies declared reads as "every output depends on every input", so a
    master that honours it (OMSimulator) re-read the BET's Q after setting the new Omega. Each
    output now lists exactly the inputs that move it at once: every dependency seen is declared,
    and what declares none follows none; fmpy validates the result."""
    path = hawkmoth_fmus[role]
    assert validate_fmu(str(path)) == []
    declared, seen = declared_dependencies(path), observed_feedthrough(path, tmp_path / "fmu", two_way)
    assert set(declared) == set(seen)
    for name, inputs in seen.items():
        assert inputs <= declared[name], (name, inputs - declared[name])
        assert declared[name] or not inputs, name
    if role.startswith("bet"):
        base = {n.split("[")[0] for n in declared["Q[1]"]}
        assert base == {"Omega", "dOmega", "V_inf", "q", "dq", "ddq"} and declared["Q_mean[1]"] == set()
        if two_way:                                    # the wing's elastic motion acts on the air at once
            assert {"q[1]", "q[2]", "dq[1]", "dq[2]"} <= seen["Q[1]"], seen["Q[1]"]
    if role in ("structure", "table", "kinematics"):
        assert all(d == set() for d in declared.values())


def test_the_source_digest_follows_every_change_of_a_shipped_file(tmp_path, monkeypatch):
    """A sweep checks each case's FMUs against the source (build_key), which read and hashed the
    ~20 shipped files twice a case (3 ms of the sweep's own process). The library keeps the key
    while every file it depends on is unchanged (flapfsi.orchestrator.filecache.KNOWN), and works
    it out anew when one changes, is added or is removed; the digest always equals the hash of
    the files as they are."""
    import hashlib
    import shutil

    from flapfsi.fmus import build
    from flapfsi.library import DEFAULT_WING, _build_key

    package = tmp_path / "fmus"
    shutil.copytree(build.PACKAGE_DIR, package, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(build, "PACKAGE_DIR", package)
    monkeypatch.setattr(build, "SHIM_SOURCE", package / "native" / "flapfsi_shim.c")

    def from_scratch() -> str:
        h = hashlib.sha256()
        for p in build.shipped_sources() + [build.SHIM_SOURCE]:
            h.update(p.relative_to(package).as_posix().encode() + b"\0" + p.read_bytes())
        return h.hexdigest()[:12]

    reads = []
    real_read = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda self: reads.append(self) or real_read(self))
    def key() -> str:
        digest = _build_key(DEFAULT_WING).split("-")[0]
        assert digest == build.source_digest()
        return digest
    first = key()
    assert first == from_scratch()
    reads.clear()
    assert _build_key(DEFAULT_WING).split("-")[0] == first and reads == []     # unchanged: nothing read again
    (package / "bet.py").write_text((package / "bet.py").read_text() + "\n# changed\n")
    changed = key()
    assert changed == from_scratch() != first
    (package / "extra.py").write_text("X = 1\n")
    added = key()
    assert added == from_scratch() not in (first, changed)
    (package / "extra.py").unlink()
    assert key() == changed == from_scratch()
