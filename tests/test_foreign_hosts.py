"""Each FMU on its own: in a C host, in a fresh virtual environment, and against fmpy."""
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from flapfsi.fmus.kinematics import HarmonicKinematics

pytestmark = [pytest.mark.integration]   # a C compiler, a fresh venv, OSP libcosim

HERE = Path(__file__).parent
HEADERS = Path(fmpy.__file__).parent / "c-code"
STOP, STEP = 0.02, 4e-4


def input_signal(md) -> np.ndarray:
    """Hover-like inputs on the step grid for every Real input of the FMU (none for kinematics)."""
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    t = np.arange(0.0, STOP + STEP / 2, STEP)
    sig = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in names])
    sig["time"] = t
    kin = HarmonicKinematics()
    states = [kin.state(x) for x in t]
    for n in names:
        base, k = n[:-1].split("[")
        k = int(k)
        if base == "Omega":
            sig[n] = [s[1][k - 1] for s in states]
        elif base == "dOmega":
            sig[n] = [s[2][k - 1] for s in states]
        elif base == "Q":
            sig[n] = 2.0 * np.sin(2 * np.pi * 75 * t + k)
        else:                                   # the BET FMU's two-way inputs: a small vibration
            sig[n] = 1e-4 * np.sin(2 * np.pi * 75 * t + k)
    return sig


def outputs(md):
    return [v for v in md.modelVariables if v.causality == "output"]


def fmpy_reference(fmu: Path) -> np.ndarray:
    md = fmpy.read_model_description(str(fmu))
    sig = input_signal(md)
    res = fmpy.simulate_fmu(str(fmu), stop_time=STOP, step_size=STEP, output_interval=STEP,
                            input=sig if len(sig.dtype.names) > 1 else None,
                            output=[v.name for v in outputs(md)])
    return np.column_stack([res[n] for n in res.dtype.names])


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    cc = shutil.which("gcc") or shutil.which("cc")
    exe = tmp_path_factory.mktemp("chost") / "fmi2_host"
    subprocess.run([cc, "-O2", "-Wall", f"-I{HEADERS}", "-o", str(exe), str(HERE / "c_host" / "fmi2_host.c"),
                    "-ldl"], check=True)
    return exe


def run_c_host(c_host, fmu: Path, tmp_path: Path, extra=(), env=None):
    md = fmpy.read_model_description(str(fmu))
    unzipped = tmp_path / fmu.stem
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    out_vrs = ",".join(str(v.valueReference) for v in outputs(md))
    args = [str(c_host), str(unzipped), md.coSimulation.modelIdentifier, md.guid, str(STOP), str(STEP), out_vrs]
    sig = input_signal(md)
    if len(sig.dtype.names) > 1:
        by_name = {v.name: v.valueReference for v in md.modelVariables}
        names = sig.dtype.names[1:]
        table = tmp_path / f"{fmu.stem}_in.txt"
        np.savetxt(table, np.column_stack([sig[n] for n in names]), fmt="%.17g")
        args += [",".join(str(by_name[n]) for n in names), str(table)]
    args += list(extra)
    # nothing preloaded, no Python on the environment: a plain C program
    return subprocess.run(args, capture_output=True, text=True, env=env or {"PATH": "/usr/bin:/bin"}, timeout=120)


@pytest.mark.parametrize("role", ["kinematics", "bet", "structure", "table"])
def test_c_host_matches_fmpy(hawkmoth_fmus, c_host, tmp_path, role):
    fmu = hawkmoth_fmus[role]
    done = run_c_host(c_host, fmu, tmp_path)
    assert done.returncode == 0, done.stderr
    got = np.loadtxt(done.stdout.splitlines(), delimiter=",")
    ref = fmpy_reference(fmu)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-300)
    assert np.abs(ref[:, 1:]).max() > 0


@pytest.fixture(scope="session")
def other_python_venv(tmp_path_factory) -> Path:
    """A virtual environment with numpy and fmpy (nothing of this project) on another installation
    of the build's Python minor version where the machine has one (Debian's /usr/bin/python3.X
    here), else on the build's own; the FMUs must find it without being told. Made once (its tests
    share an xdist group): only read by them."""
    tmp_path = tmp_path_factory.mktemp("other-machine")
    minor = f"python{sys.version_info.major}.{sys.version_info.minor}"
    others = [p for p in (Path("/usr/bin") / minor, Path("/usr/local/bin") / minor)
              if p.is_file() and Path(p).resolve().parent.parent != Path(sys.base_prefix).resolve()]
    base = str(others[0]) if others else sys.executable
    venv = tmp_path / "other-python"
    subprocess.run([base, "-m", "venv", str(venv)], check=True)
    install_into(venv / "bin" / "python", "numpy", "fmpy")
    return venv


def install_into(python: Path, *packages: str) -> None:
    """``packages`` from PyPI into the environment of ``python``: by uv where make installed it (a
    few seconds), else by that environment's pip."""
    import importlib.util
    if importlib.util.find_spec("uv") is not None:
        cmd = [sys.executable, "-m", "uv", "pip", "install", "--quiet", "--python", str(python), *packages]
    else:
        cmd = [str(python), "-m", "pip", "install", "--quiet", *packages]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def moved_away(fmu: Path, folder: Path, version: str | None = None) -> Path:
    """The FMU as another machine gets it: every path its build recorded (the interpreter's
    prefix, libpython, the build's virtual environment) no longer exists (and with ``version``,
    it was built for a Python that machine does not have)."""
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "resources/flapfsi_runtime.txt":
                lines = dict(line.split("=", 1) for line in data.decode().splitlines() if "=" in line)
                for key in ("libpython", "pythonhome", "pythonpath"):
                    lines[key] = "/gone/build-machine" + lines.get(key, "").split(os.pathsep)[0]
                if version:
                    lines["python_version"] = version
                data = "".join(f"{k}={v}\n" for k, v in lines.items()).encode()
            dst.writestr(item, data)
    return out


@pytest.mark.xdist_group("other_python_venv")
@pytest.mark.parametrize("role", ["bet", "structure"])
def test_the_fmus_run_on_another_machine_with_its_own_python(hawkmoth_fmus, c_host, other_python_venv, tmp_path, role):
    """Issue 28: the FMUs recorded the build machine's paths and stopped without them. Now, with
    those gone and no environment variable set, a C host's FMU finds libpython3.X by the
    system's loader path (or the usual prefixes, or the interpreter on PATH) and numpy in that
    interpreter's own site-packages; a Python host (fmpy) of that installation runs it as well."""
    venv = other_python_venv
    fmu = moved_away(hawkmoth_fmus[role], tmp_path / "elsewhere")
    done = run_c_host(c_host, fmu, tmp_path, env={"PATH": f"{venv / 'bin'}:/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr[-3000:]
    np.testing.assert_allclose(np.loadtxt(done.stdout.splitlines(), delimiter=","), fmpy_reference(hawkmoth_fmus[role]),
                               rtol=1e-12, atol=1e-300)
    sig = input_signal(fmpy.read_model_description(str(fmu)))
    np.save(tmp_path / "in.npy", sig)
    script = (f"import fmpy, numpy as np\nsig = np.load({str(tmp_path / 'in.npy')!r})\n"
              f"res = fmpy.simulate_fmu({str(fmu)!r}, stop_time={STOP}, step_size={STEP}, output_interval={STEP}, "
              f"input=sig)\nnp.save({str(tmp_path / 'out.npy')!r}, np.column_stack([res[n] for n in res.dtype.names]))")
    env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(tmp_path)}
    ran = subprocess.run([str(venv / "bin" / "python"), "-c", script], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=300)
    assert ran.returncode == 0, ran.stderr[-3000:]
    np.testing.assert_allclose(np.load(tmp_path / "out.npy")[:, 1:], fmpy_reference(hawkmoth_fmus[role])[:, 1:],
                               rtol=1e-12, atol=1e-300)


def test_without_any_python_the_launcher_says_what_it_tried(hawkmoth_fmus, c_host, tmp_path):
    """Built for a Python this machine lacks (3.99): the message lists every place looked in."""
    fmu = moved_away(hawkmoth_fmus["structure"], tmp_path / "elsewhere", version="3.99.0")
    done = run_c_host(c_host, fmu, tmp_path)
    assert done.returncode != 0
    for tried in ("/gone/build-machine", "libpython3.99.so.1.0", "loader path", "/usr/lib/x86_64-linux-gnu", "PATH",
                  "FLAPFSI_LIBPYTHON", "Install Python 3.99 with numpy"):
        assert tried in done.stderr, (tried, done.stderr[-2000:])


def test_c_host_gets_fmi2error_for_a_bad_parameter(hawkmoth_fmus, c_host, tmp_path):
    md = fmpy.read_model_description(str(hawkmoth_fmus["bet"]))
    rho = next(v.valueReference for v in md.modelVariables if v.name == "rho")
    done = run_c_host(c_host, hawkmoth_fmus["bet"], tmp_path, extra=["--set", f"{rho}=-2.5"])
    assert done.returncode == 1
    assert "rho = -2.5 kg/m3: outside 0 .. 2000 kg/m3" in done.stderr
    assert "fmi2ExitInitializationMode(c) failed with status 3" in done.stderr   # fmi2Error, not Fatal


def test_runs_in_a_fresh_environment_without_this_project(hawkmoth_fmus, tmp_path):
    """Each .fmu copied to an empty folder and simulated by fmpy in a new virtual environment that
    has only fmpy and numpy."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    install_into(py, "fmpy", "numpy")
    alone = tmp_path / "alone"
    alone.mkdir()
    script = ["import fmpy, numpy as np, sys"]
    for fmu in hawkmoth_fmus.values():
        shutil.copy(fmu, alone / fmu.name)
        md = fmpy.read_model_description(str(fmu))
        sig = input_signal(md)
        np.save(alone / f"{fmu.stem}_in.npy", sig)
        script.append(
            f"sig = np.load({str(alone / (fmu.stem + '_in.npy'))!r})\n"
            f"res = fmpy.simulate_fmu({str(alone / fmu.name)!r}, stop_time={STOP}, step_size={STEP}, "
            f"output_interval={STEP}, input=sig if len(sig.dtype.names) > 1 else None, "
            f"output={[v.name for v in outputs(md)]!r})\n"
            f"np.save({str(alone / (fmu.stem + '_out.npy'))!r}, np.column_stack([res[n] for n in res.dtype.names]))")
    script.append("import importlib.util\nassert importlib.util.find_spec('fmus') is None\n"
                  "assert importlib.util.find_spec('scipy') is None")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    done = subprocess.run([str(py), "-c", "\n".join(script)], capture_output=True, text=True,
                          cwd=alone, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    for fmu in hawkmoth_fmus.values():
        got = np.load(alone / f"{fmu.stem}_out.npy")
        np.testing.assert_allclose(got, fmpy_reference(fmu), rtol=1e-12, atol=1e-300)


LIBCOSIM_SCRIPT = r"""
import json, sys
import fmpy
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

files = json.loads(sys.argv[1])
ex = CosimExecution.from_step_size(step_size=400000)            # 0.4 ms in ns
idx, vr = {}, {}
for role, path in files.items():
    idx[role] = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name=role))
    vr[role] = {v.name: v.valueReference for v in fmpy.read_model_description(path).modelVariables}
for s in ("Omega", "dOmega"):
    for i in (1, 2, 3):
        for dst in ("bet", "structure"):
            ex.connect_real_variables(idx["kinematics"], vr["kinematics"][f"{s}[{i}]"], idx[dst], vr[dst][f"{s}[{i}]"])
for k in (1, 2):
    ex.connect_real_variables(idx["bet"], vr["bet"][f"Q[{k}]"], idx["structure"], vr["structure"][f"Q[{k}]"])
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
assert ex.step(2500)
out = {"Q": obs.last_real_values(idx["bet"], [vr["bet"]["Q[1]"], vr["bet"]["Q[2]"]]),
       "q": obs.last_real_values(idx["structure"], [vr["structure"]["q[1]"], vr["structure"]["q[2]"]])}
print("RESULT " + json.dumps(out))
"""


def test_another_python_master_libcosim(hawkmoth_fmus, tmp_path):
    """OSP's libcosim (C++, FMI Library), driven from Python: its fixed-step algorithm steps all
    FMUs, then passes the outputs on (Jacobi, inputs at the start of the step). Our master's Jacobi
    scheme with the structure in FMI semantics must give the same wing response."""
    import json

    from flapfsi.cli import main
    from tests.support import REPO
    done = subprocess.run([sys.executable, "-c", LIBCOSIM_SCRIPT,
                           json.dumps({k: str(v) for k, v in hawkmoth_fmus.items()})],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    theirs = json.loads(line[7:])
    text = (REPO / "scenarios" / "hover.toml").read_text()
    text = text.replace('scheme = "gauss-seidel"', 'scheme = "jacobi"').replace(
        "inputs_at_step_end = true", "inputs_at_step_end = false").replace(
        "wings/", str(REPO / "scenarios" / "wings") + "/").replace(    # the wiring the script made: sampled Q
        '"aero.Q_mean -> structure.Q"', '"aero.Q -> structure.Q"').replace("Q_step_mean = true", "Q_step_mean = false")
    (tmp_path / "jacobi.toml").write_text(text)
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "run", str(tmp_path / "jacobi.toml"),
                 "--out", str(tmp_path / "run")]) == 0
    data = np.genfromtxt(tmp_path / "run" / "results.csv", delimiter=",", names=True, deletechars="")
    last = data[-1]
    np.testing.assert_allclose(theirs["Q"], [last["aero.Q[1]"], last["aero.Q[2]"]], rtol=1e-12)
    np.testing.assert_allclose(theirs["q"], [last["structure.q[1]"], last["structure.q[2]"]], rtol=1e-4)


@pytest.mark.parametrize("role", ["kinematics", "structure"])
def test_an_fmu_in_a_python_without_numpy_says_which_python_where_it_looked_and_what_to_do(hawkmoth_fmus, tmp_path, role):
    """A C host whose Python has no numpy (no virtual environment on PATH) got only "[ctor]
    findClass ModuleNotFoundError("No module named 'numpy'")". The entry script, imported as a
    host's Python imports it, here without site-packages (-S), names all three."""
    unzipped = tmp_path / role
    with zipfile.ZipFile(hawkmoth_fmus[role]) as z:
        z.extractall(unzipped)
    entry = next((unzipped / "resources").glob("flapfsi_*.py")).stem
    done = subprocess.run([sys.executable, "-I", "-S", "-c",
                           f"import sys; sys.path.insert(0, {str(unzipped / 'resources')!r}); import {entry}"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: the ") and "FMU needs numpy" in last
    assert f"Python {sys.version.split()[0]} of {sys.base_prefix}" in last
    assert str(unzipped / "resources") in last                       # where it looked
    assert "FLAPFSI_PYTHONPATH=" in last and "first on PATH" in last


def test_a_pythonhome_without_a_standard_library_fails_fmi2instantiate_not_the_host(hawkmoth_fmus, c_host, tmp_path):
    """``PYTHONHOME=/nonexistent``: Python's own start-up ended the C host with "Fatal Python error:
    init_fs_encoding" inside fmi2Instantiate, which never returned."""
    done = run_c_host(c_host, hawkmoth_fmus["kinematics"], tmp_path,
                      env={"PATH": "/usr/bin:/bin", "PYTHONHOME": str(tmp_path / "nonexistent")})
    assert done.returncode == 1 and "Fatal Python error" not in done.stderr, done.stderr[-2000:]
    assert "fmi2Instantiate returned NULL" in done.stderr
    assert f"PYTHONHOME={tmp_path / 'nonexistent'} holds no Python" in done.stderr and "Unset PYTHONHOME" in done.stderr


def test_freeing_an_instance_twice_or_stepping_it_after_does_not_crash_the_host(hawkmoth_fmus, c_host, tmp_path):
    done = run_c_host(c_host, hawkmoth_fmus["structure"], tmp_path, extra=("--free-twice", "1"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert "after free: fmi2DoStep 3" in done.stderr                 # fmi2Error, not a crash
