"""The whole system as one SSP 1.0 file: export validated against the schemas, the round trip
scenario -> SSP -> scenario, runs of the SSP equal to the scenario's, bad SSPs refused by name."""
import shutil
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator.recorder import read_results
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.ssp import NS, schema_errors
from flapfsi.ssp_export import export_ssp
from flapfsi.ssp_import import import_ssp
from tests.support import REPO, scenario_copy


def build(hawkmoth_fmus):
    return str(hawkmoth_fmus["bet"].parent)


def exported(tmp_path, hawkmoth_fmus, name="hover", **replace):
    path = scenario_copy(tmp_path, name, **replace)
    sc = load_scenario(path, FlapFsiLibrary(build(hawkmoth_fmus)))
    return sc, export_ssp(sc, tmp_path / f"{name}.ssp")


def rewrite(ssp, out, edit, entry="SystemStructure.ssd"):
    """A copy of ``ssp`` with its XML ``entry`` changed by ``edit(root)``."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == entry:
                root = ET.fromstring(data)
                edit(root)
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            dst.writestr(item, data)
    return out


def set_first_boolean(value):
    def edit(root):
        next(e for e in root.iter() if e.tag.endswith("}Boolean")).set("value", value)
    return edit


def test_the_export_validates_and_holds_the_system(tmp_path, hawkmoth_fmus):
    sc, ssp = exported(tmp_path, hawkmoth_fmus)
    assert schema_errors(ssp) == []
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        ssv = ET.fromstring(z.read("resources/parameters.ssv"))
    assert {"resources/KinematicsDriver.fmu", "resources/BetLoad.fmu", "resources/ModalStructure.fmu"} <= names
    connections = root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert len(connections) == sum(len(c.source_vars) for c in sc.connections) == 3 * 4 + 2   # one per element
    omega = next(c for c in root.iter(f"{{{NS['ssd']}}}Connector") if c.get("name") == "Omega[1]")
    assert omega.find("ssc:Real", NS).get("unit") == "rad/s"
    master = root.find(".//oms:FixedStepMaster", NS)
    assert float(master.get("stepSize")) == pytest.approx(4e-4, rel=1e-15)
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert (float(experiment.get("startTime")), float(experiment.get("stopTime"))) == (0.0, 1.0)
    values = {p.get("name"): next(iter(p)).get("value") for p in ssv.iter(f"{{{NS['ssv']}}}Parameter")}
    assert float(values["kinematics.alpha0"]) == pytest.approx(np.radians(60), rel=1e-15)
    assert values["structure.Q_step_mean"] == "true" and values["aero.n_strips"] == "20"


def test_a_broken_structure_fails_the_schema(tmp_path, hawkmoth_fmus):
    _, ssp = exported(tmp_path, hawkmoth_fmus)
    bad = rewrite(ssp, tmp_path / "bad.ssp",
                  lambda root: root.find("ssd:System/ssd:Connections/ssd:Connection", NS).attrib.pop("endConnector"))
    errors = schema_errors(bad)
    assert errors and "endConnector" in errors[0]


@pytest.mark.parametrize("name", ["hover", "hover_bilateral", "forward_flight"])
def test_round_trip_scenario_ssp_scenario(tmp_path, hawkmoth_fmus, name):
    sc, ssp = exported(tmp_path, hawkmoth_fmus, name)
    back = load_scenario(import_ssp(ssp, tmp_path / "back" / f"{name}.toml"), FlapFsiLibrary(build(hawkmoth_fmus)))
    for key in ("start", "stop", "step", "n_steps", "frequency", "scheme", "orders", "title"):
        assert getattr(back, key) == getattr(sc, key), key
    assert back.implicit == sc.implicit
    pairs = lambda s: [(c.source, c.target, [v.name for v in c.source_vars], [v.name for v in c.target_vars])  # noqa: E731
                       for c in s.connections]
    assert pairs(back) == pairs(sc)
    params = lambda s: {i: {v.name: x for v, x in ps} for i, ps in s.parameters.items()}   # noqa: E731
    assert params(back) == params(sc)
    assert [(i, v.name) for i, v in back.record] == [(i, v.name) for i, v in sc.record]
    assert [(i, v.name) for i, v in back.harmonics] == [(i, v.name) for i, v in sc.harmonics]


def test_running_the_ssp_is_running_the_scenario(tmp_path, hawkmoth_fmus, capsys):
    path = scenario_copy(tmp_path, "hover", **{"wingbeats = 25": "wingbeats = 2"})
    assert main(["--build-dir", build(hawkmoth_fmus), "ssp", "export", str(path), "--out", str(tmp_path / "h.ssp")]) == 0
    assert "validated against the SSP 1.0 schemas" in capsys.readouterr().out
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(path), "--out", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(tmp_path / "h.ssp"), "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err               # issue 25: what running an archive trusts, said
    assert "FMUs are programs and run with your rights" in err and "aero: BetLoad (BetLoad.fmu, sha256 " in err
    names_a, a = read_results(tmp_path / "a")
    names_b, b = read_results(tmp_path / "b")
    assert names_a == names_b
    np.testing.assert_array_equal(a, b)


def test_a_third_party_ssp_with_only_the_openmodelica_step(tmp_path, hawkmoth_fmus):
    """Without flapfsi's annotation: the step from OpenModelica's FixedStepMaster, the end from the
    default experiment, Jacobi (what fixed-step masters do), everything recorded."""
    _, ssp = exported(tmp_path, hawkmoth_fmus, "hover", **{"wingbeats = 25": "wingbeats = 2"})

    def strip(root):
        notes = root.find("ssd:System/ssd:Annotations", NS)
        for a in notes.findall("ssc:Annotation", NS):
            if a.get("type") != "org.openmodelica":
                notes.remove(a)
    foreign = rewrite(ssp, tmp_path / "foreign.ssp", strip)
    sc = load_scenario(import_ssp(foreign, tmp_path / "f" / "foreign.toml"), FlapFsiLibrary(build(hawkmoth_fmus)))
    assert sc.scheme == "jacobi" and sc.step == pytest.approx(4e-4, rel=1e-15) and sc.stop == pytest.approx(0.08)
    assert {i for i, _ in sc.record} == {"kinematics", "aero", "structure"}


@pytest.mark.parametrize("edit, words", [
    (lambda root: root.find("ssd:System/ssd:Connections/ssd:Connection", NS).set("endElement", "aerodynamics"),
     "Connection 1 (aerodynamics.Omega[1]): element 'aerodynamics' is not a component"),
    (lambda root: root.find("ssd:System/ssd:Connections/ssd:Connection", NS).set("startConnector", "Omega[7]"),
     "Connection 1 (kinematics.Omega[7]): component 'kinematics' declares no connector 'Omega[7]'"),
    (lambda root: root.find("ssd:System/ssd:Elements/ssd:Component", NS).set("source", "resources/Missing.fmu"),
     "Component 'kinematics': source 'resources/Missing.fmu' is not in the archive"),
    # issue 25: SSP Booleans are xs:boolean; "yes" or "maybe" are not false
    (("resources/parameters.ssv", set_first_boolean("yes")), "Boolean value 'yes' cannot be read (xs:boolean"),
    (("resources/parameters.ssv", set_first_boolean("maybe")), "Boolean value 'maybe' cannot be read"),
])
def test_a_bad_ssp_is_refused_by_name(tmp_path, hawkmoth_fmus, capsys, edit, words):
    _, ssp = exported(tmp_path, hawkmoth_fmus)
    entry, edit = edit if isinstance(edit, tuple) else ("SystemStructure.ssd", edit)
    bad = rewrite(ssp, tmp_path / "bad.ssp", edit, entry)
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(bad), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "SSP error" in err and str(bad) in err and words in err, err
    assert not (tmp_path / "run").exists()


# --- the exported SSP in other masters (each in its own process: a crash there is not ours) ---
LIBCOSIM = r"""
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
ex = CosimExecution.from_ssp_file(sys.argv[1])
idx = {i.name.decode(): i.index for i in ex.slave_infos()}
vr = {x.name.decode(): x.reference for x in ex.slave_variables(idx["structure"])}
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
assert ex.step(int(sys.argv[2]))
print("RESULT " + json.dumps(obs.last_real_values(idx["structure"], [vr["q[1]"], vr["q[2]"]])))
"""

JACOBI = {'scheme = "gauss-seidel"': 'scheme = "jacobi"', "wingbeats = 25": "wingbeats = 2"}


def foreign_run(script, ssp, *args):
    """``script ssp args...`` in a new Python; its temporary files (Ecos leaves its unpacked
    archive) go into a folder beside the archive, in the test's own."""
    import json
    import os
    import subprocess
    import sys
    tmp = Path(ssp).parent / f"{Path(ssp).stem}_tmp"
    tmp.mkdir(exist_ok=True)
    done = subprocess.run([sys.executable, "-c", script, str(ssp), *map(str, args)], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "TMPDIR": str(tmp)})
    assert done.returncode == 0, f"the master failed (exit {done.returncode}): {done.stderr[-1500:]}"
    line = next((x for x in done.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, f"the master printed no result: {done.stdout[-800:]} {done.stderr[-800:]}"
    return json.loads(line[7:])


def ours(tmp_path, hawkmoth_fmus, path):
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(path), "--out", str(tmp_path / "ours")]) == 0
    names, rows = read_results(tmp_path / "ours")
    return rows[-1, [names.index("structure.q[1]"), names.index("structure.q[2]")]]


@pytest.mark.integration
def test_the_exported_ssp_runs_in_libcosim(tmp_path, hawkmoth_fmus):
    """OSP libcosim (libcosimpy) loads the archive as it is: its fixed-step algorithm from the OSP
    annotation, parameters from the components' inline sets, Jacobi stepping. Step means and all."""
    path = scenario_copy(tmp_path, "hover", **JACOBI, **{"inputs_at_step_end = true": "inputs_at_step_end = false"})
    sc = load_scenario(path, FlapFsiLibrary(build(hawkmoth_fmus)))
    ssp = export_ssp(sc, tmp_path / "hover.ssp")
    theirs = foreign_run(LIBCOSIM, ssp, sc.n_steps)
    np.testing.assert_allclose(theirs, ours(tmp_path, hawkmoth_fmus, path), rtol=1e-9)


FMPY = r"""
import json, sys
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv
ssp, stop, step = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
res = simulate_ssp(ssp, stop_time=stop - step / 2, step_size=step,
                   parameter_set=read_ssv(ssp, resource="resources/parameters.ssv"))
print("RESULT " + json.dumps([float(res["structure.q[1]"][-1]), float(res["structure.q[2]"][-1])]))
"""


@pytest.mark.integration
def test_the_exported_ssp_runs_in_fmpy(tmp_path, hawkmoth_fmus):
    """FMPy 0.3's simulate_ssp: Jacobi, but every input starts at 0 (not at the initial outputs),
    each row is labelled with its step's start time, and a Boolean parameter is set true whatever
    the .ssv says (`value != 0.0` on the text). So: a scenario whose Booleans are true or left at
    their defaults, 25 wingbeats for the start-up difference to die out (e^-18), stop half a step
    early to take 2500 steps: q within 1e-7 (2e-9 measured)."""
    path = scenario_copy(tmp_path, "hover", **{
        'scheme = "gauss-seidel"': 'scheme = "jacobi"', ", inputs_at_step_end = true, Q_step_mean = true":
        ", Q_step_mean = true", ", inputs_at_step_end = true": ""})
    sc = load_scenario(path, FlapFsiLibrary(build(hawkmoth_fmus)))
    ssp = export_ssp(sc, tmp_path / "hover.ssp")
    theirs = foreign_run(FMPY, ssp, sc.stop, sc.step)
    np.testing.assert_allclose(theirs, ours(tmp_path, hawkmoth_fmus, path), rtol=1e-7)


# --- archives from others (issue 25): every lie refused by name, nothing left on disk ------
def _variant(ssp, out, entries=None, compress=zipfile.ZIP_DEFLATED, extra=()):
    """A copy of ``ssp`` with ``entries`` (name -> bytes) replacing or adding entries."""
    entries = entries or {}
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w", compress) as dst:
        for item in src.infolist():
            dst.writestr(item.filename, entries.pop(item.filename, src.read(item)), compress_type=compress)
        for name, data in entries.items():
            dst.writestr(name, data)
        for name, data in extra:
            dst.writestr(name, data)
    return out


def _patched(path, find: bytes, replace: bytes, count=1):
    data = path.read_bytes()
    assert find in data
    path.write_bytes(data.replace(find, replace, count))
    return path


def _central_field(path, entry: str, offset: int, fmt: str, value):
    """Set a field of ``entry``'s central-directory header (``offset`` bytes into its 46-byte
    fixed part) to ``value``: an archive that lies about an entry."""
    import struct
    data = bytearray(path.read_bytes())
    at = bytes(data).find(entry.encode(), bytes(data).find(b"PK\x01\x02"))
    struct.pack_into(fmt, data, at - 46 + offset, value)
    path.write_bytes(bytes(data))
    return path


def _archive_cases(tmp_path, ssp):
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd")
    entry = "SystemStructure.ssd"
    stored = lambda name: _variant(ssp, tmp_path / name, compress=zipfile.ZIP_STORED)    # noqa: E731
    size = zipfile.ZipFile(ssp).getinfo(entry).file_size
    return {
        "not a zip": (_write(tmp_path / "plain.ssp", b"just text"), "not an SSP archive"),
        "an entry named ..": (_variant(ssp, tmp_path / "dots.ssp", extra=[("resources/../../evil.fmu", b"x")]),
                              "not a plain path inside the archive"),
        "a CRC that lies": (_patched(stored("crc.ssp"), b"<ssd:Elements>", b"<ssd:Elementz>"), "damaged"),
        "a size that lies": (_central_field(stored("size.ssp"), entry, 24, "<I", size + 1000), "damaged"),
        "encrypted": (_central_field(stored("encrypted.ssp"), entry, 8, "<H", 0x1), "encrypted"),
        "LZMA compression": (_variant(ssp, tmp_path / "lzma.ssp", compress=zipfile.ZIP_LZMA), "compression method 14"),
        "a zip version no reader has": (_central_field(stored("version.ssp"), entry, 6, "<H", 64),
                                        "not an SSP archive (zip file version 6.4)"),
        "a component without a name": (_variant(ssp, tmp_path / "noname.ssp", {entry: ssd.replace(
            b'name="kinematics" type=', b'type=', 1)}), "a component needs a name"),
        "a step that is no number": (_variant(ssp, tmp_path / "fast.ssp", {entry: _no_annotation(ssd).replace(
            b'stepSize="0.0004"', b'stepSize="fast"')}), "FixedStepMaster stepSize: not a number of seconds"),
    }


def _write(path, data):
    path.write_bytes(data)
    return path


def _no_annotation(ssd: bytes) -> bytes:
    root = ET.fromstring(ssd)
    notes = root.find("ssd:System/ssd:Annotations", NS)
    for a in notes.findall("ssc:Annotation", NS):
        if a.get("type") != "org.openmodelica":
            notes.remove(a)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def test_archives_that_lie_are_refused_by_name(tmp_path, hawkmoth_fmus, capsys):
    """Issue 25: each of these ended in 'flapfsi: internal error' (exit 70)."""
    _, ssp = exported(tmp_path, hawkmoth_fmus)
    for what, (bad, words) in _archive_cases(tmp_path, ssp).items():
        out = tmp_path / f"imported_{bad.stem}"
        code = main(["--build-dir", build(hawkmoth_fmus), "ssp", "import", str(bad), "--out", str(out / "s.toml")])
        err = capsys.readouterr().err
        assert code == 2 and "SSP error" in err and words in err and "internal error" not in err, (what, err)
        assert not (out / "s_fmus").exists() and not (tmp_path / "evil.fmu").exists(), what      # nothing left


def test_archive_sizes_are_bounded_before_anything_is_extracted(tmp_path, hawkmoth_fmus, capsys, monkeypatch):
    """Issue 25: a 2 GB zero-filled FMU entry was extracted and left behind; a 2 GB .ssd ran out of
    memory. The limits (1 GiB in all, 16 MiB for XML) scaled down here to keep the test small."""
    import flapfsi.ssp as ssp_module
    _, ssp = exported(tmp_path, hawkmoth_fmus)
    big = _variant(ssp, tmp_path / "big.ssp", extra=[("resources/zeros.fmu", bytes(3 << 20))])
    monkeypatch.setattr(ssp_module, "MAX_SSP_BYTES", 4 << 20)
    assert main(["ssp", "import", str(big), "--out", str(tmp_path / "a" / "s.toml")]) == 2
    assert "an SSP may hold at most 4 MiB" in capsys.readouterr().err
    assert not (tmp_path / "a" / "s_fmus").exists()
    monkeypatch.setattr(ssp_module, "MAX_SSP_BYTES", 1 << 30)
    monkeypatch.setattr(ssp_module, "MAX_XML_BYTES", 1 << 10)
    assert main(["ssp", "import", str(ssp), "--out", str(tmp_path / "b" / "s.toml")]) == 2
    assert "entry 'SystemStructure.ssd'" in capsys.readouterr().err


@pytest.mark.parametrize("name, file", [("hover_cfd_table", "paper_table4_cfd.csv"), ("hover_measured", "synthetic_hover.csv")])
def test_tables_travel_inside_the_archive(tmp_path, hawkmoth_fmus, capsys, name, file):
    """Issue 25: ssp export stored this machine's absolute table path (the archive failed
    elsewhere and revealed the path). Now the table is an entry of the archive, and the SSP
    runs as the scenario does from another folder."""
    scenarios = tmp_path / "scenarios"
    shutil.copytree(REPO / "scenarios", scenarios, ignore=shutil.ignore_patterns("*.npz"))
    path = scenarios / f"{name}.toml"
    path.write_text(path.read_text().replace("wings/hawkmoth.npz", str(REPO / "scenarios" / "wings" / "hawkmoth.npz"))
                    .replace("wingbeats = 25", "wingbeats = 2"))
    ssp = tmp_path / "s.ssp"
    assert main(["--build-dir", build(hawkmoth_fmus), "ssp", "export", str(path), "--out", str(ssp)]) == 0
    with zipfile.ZipFile(ssp) as z:
        assert f"resources/files/{file}" in z.namelist()
        text = b"".join(z.read(n) for n in z.namelist() if n.endswith((".ssd", ".ssv"))).decode()
    assert str(tmp_path) not in text and f'value="resources/files/{file}"' in text
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(path), "--out", str(tmp_path / "a")]) == 0
    shutil.rmtree(scenarios)                                      # the scenario's folder is gone: the SSP runs alone
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(ssp), "--out", str(tmp_path / "b")]) == 0
    names_a, a = read_results(tmp_path / "a")
    names_b, b = read_results(tmp_path / "b")
    assert names_a == names_b
    np.testing.assert_array_equal(a, b)


# --- issue 28: an import keeps the wiring exactly ---------------------------------------------
def _connections(root):
    return root.find("ssd:System/ssd:Connections", NS)


def _element_wiring(sc):
    """Every element connection of a scenario: (source, its variable, target, its variable)."""
    return {(c.source, sv.name, c.target, dv.name) for c in sc.connections
            for sv, dv in zip(c.source_vars, c.target_vars)}


def test_a_partial_connection_stays_element_wise(tmp_path, hawkmoth_fmus):
    """An SSP that connects only aero.Omega[1] (and dOmega[1..2]) is imported as exactly those
    elements, not as whole arrays; the others keep their start values."""
    _, ssp = exported(tmp_path, hawkmoth_fmus, "hover", **{"wingbeats = 25": "wingbeats = 1"})

    def partial(root):
        conns = _connections(root)
        for c in list(conns):
            element = (c.get("startConnector"), c.get("endElement"))
            if element in {("Omega[2]", "aero"), ("Omega[3]", "aero"), ("dOmega[3]", "aero")}:
                conns.remove(c)
    imported = import_ssp(rewrite(ssp, tmp_path / "partial.ssp", partial), tmp_path / "p" / "partial.toml")
    sc = load_scenario(imported, FlapFsiLibrary(build(hawkmoth_fmus)))
    to_aero = sorted(dv for _, _, target, dv in _element_wiring(sc) if target == "aero")
    assert to_aero == ["Omega[1]", "dOmega[1]", "dOmega[2]"], to_aero
    text = imported.read_text()
    assert '"kinematics.Omega -> aero.Omega"' not in text and '"kinematics.Omega[1] -> aero.Omega[1]"' in text
    assert '"kinematics.Omega -> structure.Omega"' in text          # the whole arrays stay whole


def test_interleaved_connections_import_and_run_as_the_ordered_ones(tmp_path, hawkmoth_fmus):
    """The element connections in another order (as OMSimulator may write them: each element to
    every receiver before the next element) are the same wiring."""
    _, ssp = exported(tmp_path, hawkmoth_fmus, "hover", **{"wingbeats = 25": "wingbeats = 1"})

    def interleave(root):
        conns = _connections(root)
        items = list(conns)
        for c in items:
            conns.remove(c)
        key = lambda c: (c.get("startConnector")[-2:], c.get("startElement"), c.get("endElement"))  # noqa: E731
        for c in sorted(items, key=key):
            conns.append(c)
    ordered = import_ssp(ssp, tmp_path / "a" / "ordered.toml")
    shuffled = import_ssp(rewrite(ssp, tmp_path / "mixed.ssp", interleave), tmp_path / "b" / "mixed.toml")
    lib = FlapFsiLibrary(build(hawkmoth_fmus))
    a, b = load_scenario(ordered, lib), load_scenario(shuffled, lib)
    assert _element_wiring(a) == _element_wiring(b) and len(_element_wiring(a)) == 14
    assert "kinematics.Omega -> aero.Omega" in shuffled.read_text()


# --- issue 28: an export for the master that will run it --------------------------------------
def exported_for(tmp_path, hawkmoth_fmus, master, name="hover", wingbeats=25, **replace):
    """hover.toml as it ships (Gauss-Seidel, end-of-step inputs), exported for ``master``; the
    notes the export made; and flapfsi's run of that archive (q_1, q_2 at the end)."""
    if "table" in name:                 # the scenario's tables beside it, as they ship
        shutil.copytree(REPO / "scenarios" / "tables", tmp_path / "tables")
    path = scenario_copy(tmp_path, name, **{"wingbeats = 25": f"wingbeats = {wingbeats}"}, **replace)
    sc = load_scenario(path, FlapFsiLibrary(build(hawkmoth_fmus)))
    notes = []
    ssp = export_ssp(sc, tmp_path / f"{name}_{master}.ssp", master=master, on_note=notes.append)
    assert schema_errors(ssp) == []
    return sc, ssp, notes, ours(tmp_path, hawkmoth_fmus, ssp)


def test_an_export_for_another_master_is_the_jacobi_variant_and_says_so(tmp_path, hawkmoth_fmus):
    sc, ssp, notes, theirs = exported_for(tmp_path, hawkmoth_fmus, "libcosim", wingbeats=2)
    assert any("Gauss-Seidel" in n and "Jacobi" in n and "differ" in n for n in notes), notes
    with zipfile.ZipFile(ssp) as z:
        ssv = z.read("resources/parameters.ssv").decode()
    assert 'name="parameters"' in ssv and "inputs_at_step_end" in ssv
    back = load_scenario(import_ssp(ssp, tmp_path / "back" / "x.toml"), FlapFsiLibrary(build(hawkmoth_fmus)))
    assert back.scheme == "jacobi"
    assert all(value is False for params in back.parameters.values() for var, value in params
               if var.name == "inputs_at_step_end")
    (tmp_path / "j").mkdir()
    _, _, same, _ = exported_for(tmp_path / "j", hawkmoth_fmus, "flapfsi", wingbeats=2)
    assert same == []                                             # for flapfsi: the scenario as it is


def test_an_export_for_fmpy_leaves_out_the_booleans_it_would_read_as_true(tmp_path, hawkmoth_fmus):
    sc, ssp, notes, _ = exported_for(tmp_path, hawkmoth_fmus, "fmpy", wingbeats=2)
    with zipfile.ZipFile(ssp) as z:
        ssv = z.read("resources/parameters.ssv").decode()
    assert "inputs_at_step_end" not in ssv and 'Q_step_mean' in ssv     # false is the default; true is kept
    assert any("every Boolean" in n for n in notes), notes


def test_tables_travel_inside_the_fmus_for_other_masters(tmp_path, hawkmoth_fmus):
    """Another master cannot resolve a path inside the archive: the table FMU carries the table as
    its own default instead, and the export names no file."""
    sc, ssp, notes, q = exported_for(tmp_path, hawkmoth_fmus, "libcosim", name="hover_cfd_table", wingbeats=2)
    with zipfile.ZipFile(ssp) as z:
        assert "resources/files/paper_table4_cfd.csv" not in z.namelist()
        assert "table" not in [p.split(".")[-1] for p in z.read("resources/parameters.ssv").decode().split('name="')[1:]]
        inner = zipfile.ZipFile(z.open("resources/TableLoad.fmu"))
        assert inner.read("resources/table.csv") == (REPO / "scenarios" / "tables" / "paper_table4_cfd.csv").read_bytes()
    assert np.all(np.isfinite(q)) and abs(q[0]) > 1e-6


@pytest.mark.integration
def test_the_export_for_libcosim_runs_there_as_in_flapfsi(tmp_path, hawkmoth_fmus):
    sc, ssp, _, flapfsi_q = exported_for(tmp_path, hawkmoth_fmus, "libcosim")
    np.testing.assert_allclose(foreign_run(LIBCOSIM, ssp, sc.n_steps), flapfsi_q, rtol=1e-8)


ECOS_PLAIN = r"""
import ctypes, json, sys
from pathlib import Path
ctypes.CDLL(str(Path(sys.prefix) / "lib" / "libtbb.so.12"), mode=ctypes.RTLD_GLOBAL)   # from the tbb package
from ecospy import EcosSimulation
with EcosSimulation(ssp_path=sys.argv[1], step_size=float(sys.argv[3])) as sim:
    sim.init(parameter_set="parameters")
    sim.step(int(sys.argv[2]))
    print("RESULT " + json.dumps([sim.get_real("structure::q[1]"), sim.get_real("structure::q[2]")]))
"""


@pytest.mark.integration
def test_the_export_for_ecos_runs_there_as_in_flapfsi(tmp_path, hawkmoth_fmus):
    """ecospy 0.7.2 reads every parameter type from the set it is told (the Integer/Boolean bug
    of 0.7.0 does not reproduce): the plain recipe, with the set's name the export gives. The air
    is thinner than the FMU's default, so a set not applied would show."""
    sc, ssp, notes, flapfsi_q = exported_for(tmp_path, hawkmoth_fmus, "ecos", **{"rho = 1.2": "rho = 0.9"})
    assert any('parameter_set="parameters"' in n for n in notes), notes
    np.testing.assert_allclose(foreign_run(ECOS_PLAIN, ssp, sc.n_steps, sc.step), flapfsi_q, rtol=1e-8)


@pytest.mark.integration
def test_the_export_for_fmpy_runs_there_as_in_flapfsi(tmp_path, hawkmoth_fmus):
    """FMPy 0.3 starts every input at 0 and labels a row with its step's start: after 25
    wingbeats the start-up difference has died out (e^-18); stop half a step early."""
    sc, ssp, _, flapfsi_q = exported_for(tmp_path, hawkmoth_fmus, "fmpy")
    np.testing.assert_allclose(foreign_run(FMPY, ssp, sc.stop, sc.step), flapfsi_q, rtol=1e-8)


@pytest.mark.integration
@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_forward_flight_starts_in_other_masters_from_the_outputs_its_parameters_give(tmp_path, hawkmoth_fmus, master):
    """libcosim and Ecos start the aerodynamics from the outputs read in initialization mode: with
    V_inf read as (0, 0, 0) there (the defaults' value) forward flight's first wingbeat was 1.3 %
    off (alpha0 = 50 deg: 2.1 %). Two wingbeats, as flapfsi runs the same archive."""
    sc, ssp, _, flapfsi_q = exported_for(tmp_path, hawkmoth_fmus, master, name="forward_flight", wingbeats=2,
                                         **{'alpha0 = "60 deg"': 'alpha0 = "50 deg"'})
    script = LIBCOSIM if master == "libcosim" else ECOS_PLAIN
    theirs = foreign_run(script, ssp, sc.n_steps) if master == "libcosim" else foreign_run(script, ssp, sc.n_steps,
                                                                                              sc.step)
    np.testing.assert_allclose(theirs, flapfsi_q, rtol=1e-8)


@pytest.mark.parametrize("name", ["hover_bilateral", "hover_bilateral_explicit"])
def test_a_two_way_scenario_is_refused_for_masters_that_cannot_iterate_it(tmp_path, hawkmoth_fmus, name, capsys):
    """Exported Jacobi-style, the two-way BET diverged in every master within 16 steps
    ("structure diverged at t = 0.0068 s"): the export for them is refused and says what runs;
    the export for flapfsi says that only flapfsi iterates it, and flapfsi runs it."""
    path = scenario_copy(tmp_path, name, **{"wingbeats = 25": "wingbeats = 1"})
    for master in ("libcosim", "ecos", "fmpy", "omsimulator"):
        out = tmp_path / f"{master}.ssp"
        assert main(["--build-dir", build(hawkmoth_fmus), "ssp", "export", str(path), "--for", master,
                     "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "couples its FMUs both ways" in err and "structure.ddq -> aero.ddq" in err and "Export it for flapfsi" in err
        assert not out.exists() and not list(tmp_path.glob(f"{master}.ssp*"))
    assert main(["--build-dir", build(hawkmoth_fmus), "ssp", "export", str(path), "--out", str(tmp_path / "f.ssp")]) == 0
    assert "another master steps it without iterating" in capsys.readouterr().err
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(tmp_path / "f.ssp"), "--out", str(tmp_path / "r")]) == 0


def test_the_export_notes_name_the_archive_where_it_was_written_and_give_their_imports(tmp_path, hawkmoth_fmus):
    path = scenario_copy(tmp_path, "hover", **{"wingbeats = 25": "wingbeats = 1"})
    notes = []
    out = tmp_path / "sub" / "h.ssp"
    export_ssp(load_scenario(path, FlapFsiLibrary(build(hawkmoth_fmus))), out, master="fmpy", on_note=notes.append)
    text = "\n".join(notes)
    assert f"simulate_ssp('{out}'" in text and "from fmpy.ssp.simulation import simulate_ssp" in text
    assert "0.089 %" in text and "11 %" not in text


def _component_bound(ssp, out, per_file: bool):
    """``ssp`` with its parameter values bound per component only, as OMSimulator-style tools
    write them: inline sets (``per_file`` false) or one .ssv file per component, names without
    the component's."""
    files = {}

    def edit(root):
        system = root.find("ssd:System", NS)
        system.remove(system.find("ssd:ParameterBindings", NS))
        for comp in system.findall("ssd:Elements/ssd:Component", NS):
            binding = comp.find("ssd:ParameterBindings/ssd:ParameterBinding", NS)
            if binding is None or not per_file:
                continue
            values = binding.find("ssd:ParameterValues", NS)
            name = f"resources/{comp.get('name')}.ssv"
            files[name] = ET.tostring(values.find("ssv:ParameterSet", NS), encoding="UTF-8", xml_declaration=True)
            binding.remove(values)
            binding.set("source", name)
    first = rewrite(ssp, out.with_name("tmp_" + out.name), edit)
    with zipfile.ZipFile(first) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            if item.filename != "resources/parameters.ssv":
                dst.writestr(item, src.read(item))
        for name, data in files.items():
            dst.writestr(name, data)
    return out


@pytest.mark.parametrize("per_file", [False, True], ids=["inline", "ssv per component"])
def test_parameters_bound_per_component_are_read(tmp_path, hawkmoth_fmus, per_file, capsys):
    """Before, such an archive imported with exit 0 and no word, and ran the FMUs' defaults (14 %
    and 58 % of the amplitude off). Thinner air and another damping, so defaults would show."""
    sc, ssp = exported(tmp_path, hawkmoth_fmus, "hover", **{"wingbeats = 25": "wingbeats = 2", "rho = 1.2": "rho = 0.9",
                                                            "zeta = 0.05": "zeta = 0.08"})
    theirs = _component_bound(ssp, tmp_path / "theirs.ssp", per_file)
    with zipfile.ZipFile(theirs) as z:
        assert "resources/parameters.ssv" not in z.namelist()
    back = load_scenario(import_ssp(theirs, tmp_path / "back" / "h.toml"), FlapFsiLibrary(build(hawkmoth_fmus)))
    given = {(i, v.name): x for i, ps in back.parameters.items() for v, x in ps}
    assert given[("aero", "rho")] == 0.9 and given[("structure", "zeta[2]")] == 0.08
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(theirs), "--out", str(tmp_path / "a")]) == 0
    assert main(["--build-dir", build(hawkmoth_fmus), "run", str(ssp), "--out", str(tmp_path / "b")]) == 0
    np.testing.assert_array_equal(read_results(tmp_path / "a")[1], read_results(tmp_path / "b")[1])


def test_parameters_bound_twice_differently_or_by_a_mapping_are_refused_by_name(tmp_path, hawkmoth_fmus, capsys):
    _, ssp = exported(tmp_path, hawkmoth_fmus, "hover", **{"wingbeats = 25": "wingbeats = 2"})

    def other_rho(root):
        comp = next(c for c in root.iter(f"{{{NS['ssd']}}}Component") if c.get("name") == "aero")
        p = next(p for p in comp.iter(f"{{{NS['ssv']}}}Parameter") if p.get("name") == "rho")
        next(iter(p)).set("value", "0.6")

    def mapping(root):
        comp = next(c for c in root.iter(f"{{{NS['ssd']}}}Component") if c.get("name") == "aero")
        ET.SubElement(comp.find("ssd:ParameterBindings/ssd:ParameterBinding", NS), f"{{{NS['ssd']}}}ParameterMapping")
    for edit, words in ((other_rho, "binds aero.rho = 0.6, but"), (mapping, "ParameterMapping")):
        bad = rewrite(ssp, tmp_path / "bad.ssp", edit)
        assert main(["--build-dir", build(hawkmoth_fmus), "ssp", "import", str(bad), "--out", str(tmp_path / "x.toml")]) == 2
        err = capsys.readouterr().err
        assert words in err and "Component 'aero'" in err and "Traceback" not in err
        assert not (tmp_path / "x.toml").exists()
