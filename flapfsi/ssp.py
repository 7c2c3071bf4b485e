"""The whole system as one standard file: SSP 1.0 (System Structure and Parameterization).

``export_ssp`` writes a scenario as an ``.ssp`` archive: ``SystemStructure.ssd`` (components,
their connectors with FMI types and units, one connection per array element, the default
experiment, OpenModelica's fixed-step master annotation and this project's own), the FMUs under
``resources/``, and ``resources/parameters.ssv`` with the scenario's parameter values. It is
validated against the SSP 1.0 schemas that FMPy ships.

``import_ssp`` reads such an archive back into a scenario (TOML data plus the FMUs extracted
beside it): this project's exports exactly, and third-party SSPs that give their step size in the
OpenModelica or flapfsi annotation (or on the command line). What it cannot use it refuses,
naming the element.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import tomllib
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import tomli_w

from flapfsi.fmus.wing import ZIP_READ_ERRORS
from flapfsi.orchestrator.outputs import OutputError, check_output_path, special_file, write_atomic
from flapfsi.orchestrator.scenario import Scenario, read_toml, written_reference

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FLAPFSI = "https://flapfsi.example/ssp/scenario"        # our annotation's namespace (a name, not fetched)
ANNOTATION = "org.flapfsi.scenario"
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "oms": OMS, "osp": OSP, "flapfsi": FLAPFSI}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

PARAMETERS = "resources/parameters.ssv"
DATA_FOLDER = "resources/files"       # tables the parameters name, inside the archive
KIND = {"input": "input", "output": "output", "parameter": "parameter", "calculatedParameter": "calculatedParameter"}
# SI base-unit exponents of the units our FMUs use that SSP can express (integer exponents only;
# the modal units m.sqrt(kg), N/sqrt(kg) cannot be, and are left without a unit element).
BASE_UNITS = {"rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
              "Hz": {"s": -1}, "m/s": {"m": 1, "s": -1}, "kg/m3": {"kg": 1, "m": -3}, "N": {"kg": 1, "m": 1, "s": -2},
              "s": {"s": 1}, "m": {"m": 1}, "1": {}}


class SspError(ValueError):
    """An SSP that cannot be read or used: names the file and the element."""

    def __init__(self, file, where: str, message: str):
        self.file, self.where = str(file), where
        super().__init__(f"{file}: {where}: {message}")


def _q(ns: str, tag: str) -> str:
    return f"{{{NS[ns]}}}{tag}"


MAX_SSP_ENTRIES = 1000               # files in an archive
MAX_SSP_BYTES = 1 << 30              # their total size, uncompressed (the hover SSP's is 1.3 MB)
MAX_XML_BYTES = 16 << 20             # an .ssd or .ssv (the hover SSP's are 30 kB)


def plain_entry(name: str) -> bool:
    """A zip entry's name that stays inside the folder it is extracted into: relative, forward
    slashes, no '..' (each reader adds its rule for ':', a drive or device letter)."""
    return not (name.startswith("/") or "\\" in name or ".." in name.split("/"))


class Archive:
    """An SSP archive from someone else, read within bounds: checked before anything is extracted
    (a zip, at most MAX_SSP_ENTRIES entries of at most MAX_SSP_BYTES in all, plain names, no
    encryption, stored or deflated) and read with the declared sizes and CRC enforced. Every
    failure is an SspError naming the archive and the entry."""

    def __init__(self, ssp: Path):
        self.ssp = Path(ssp)
        try:                     # a device (/dev/zero), FIFO or socket is never read: it has no end
            kind = special_file(self.ssp, follow_links=True)
            st = os.stat(self.ssp)
        except OSError as exc:
            raise SspError(self.ssp, "(file)", f"cannot be read ({exc.strerror or exc})") from None
        if kind is not None:
            raise SspError(self.ssp, "(file)", f"not a regular file ({kind}): an SSP archive is a zip file")
        if st.st_size > MAX_SSP_BYTES:
            raise SspError(self.ssp, "(file)", f"{st.st_size / 2 ** 20:.0f} MiB: an SSP may be at most "
                           f"{MAX_SSP_BYTES >> 20} MiB")
        try:
            self.zip = zipfile.ZipFile(self.ssp)
            infos = self.zip.infolist()
        except ZIP_READ_ERRORS as exc:
            raise SspError(self.ssp, "(file)", f"not an SSP archive ({getattr(exc, 'strerror', None) or exc})") from None
        if len(infos) > MAX_SSP_ENTRIES:
            raise SspError(self.ssp, "(file)", f"{len(infos)} entries: an SSP may hold at most {MAX_SSP_ENTRIES}")
        total = sum(i.file_size for i in infos)
        if total > MAX_SSP_BYTES:       # before anything is extracted
            raise SspError(self.ssp, "(file)", f"{total / 2 ** 20:.0f} MiB uncompressed: an SSP may hold at most "
                           f"{MAX_SSP_BYTES >> 20} MiB")
        self.infos = {}
        for info in infos:
            name = info.filename
            parts = name.split("/")
            if not plain_entry(name) or "." in parts or ":" in parts[0]:
                raise SspError(self.ssp, f"entry {name!r}", "not a plain path inside the archive")
            if info.flag_bits & 0x1:
                raise SspError(self.ssp, f"entry {name!r}", "encrypted: cannot be read")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise SspError(self.ssp, f"entry {name!r}", f"compression method {info.compress_type}: "
                               f"only stored and deflated entries are read")
            self.infos[name] = info

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.zip.close()

    def namelist(self) -> list[str]:
        return list(self.infos)

    def read(self, name: str, limit: int | None = None) -> bytes:
        """An entry's bytes; at most ``limit`` (default MAX_XML_BYTES: the .ssd and .ssv)."""
        limit = MAX_XML_BYTES if limit is None else limit
        info = self.infos[name]
        if info.file_size > limit:
            raise SspError(self.ssp, f"entry {name!r}", f"{info.file_size / 2 ** 20:.0f} MiB: larger than "
                           f"{limit >> 20} MiB, the most such an entry may be")
        try:
            with self.zip.open(info) as fh:
                data = fh.read(limit + 1)
        except ZIP_READ_ERRORS as exc:
            raise SspError(self.ssp, f"entry {name!r}", f"damaged ({exc})") from None
        if len(data) != info.file_size:
            raise SspError(self.ssp, f"entry {name!r}", f"holds {len(data)} bytes where the archive says "
                           f"{info.file_size}: damaged")
        return data

    def extract(self, name: str, target: Path) -> Path:
        """Copy an entry to ``target`` (written beside it and renamed: never half a file)."""
        try:
            return write_atomic(target, self.read(name, limit=MAX_SSP_BYTES))
        except OutputError as exc:
            raise SspError(self.ssp, f"entry {name!r}", str(exc)) from None


# --- export --------------------------------------------------------------------------------
MASTERS = ("flapfsi", "libcosim", "ecos", "fmpy", "omsimulator")
PARAMETER_SET = "parameters"          # the .ssv's and the components' sets: the name Ecos is told
SHIPPED_TABLES = {"TableLoad": "table.csv", "KinematicsDriver": "kinematics.csv"}   # read when `table` is empty
SCHEMES = {"gauss-seidel": "Gauss-Seidel", "implicit": "implicitly (iterated to convergence)"}


def export_ssp(sc: Scenario, out: Path, master: str = "flapfsi", on_note=None) -> Path:
    """Write ``sc`` as an SSP 1.0 archive at ``out`` (atomically) for ``master`` to run; return its path.

    For flapfsi the archive is the scenario as it is. Other masters step Jacobi-style with every
    input from the step's start: the archive is the scenario's Jacobi variant (and says so through
    ``on_note`` when the scenario is not Jacobi), its tables inside the FMUs that read them, and
    what else that master needs (FMPy: no Boolean it would read as true). ``on_note(text)`` gets
    what a user of that master must know."""
    if master not in MASTERS:
        raise SspError(out, "master", f"unknown master {master!r}: one of {', '.join(MASTERS)}")
    note = on_note or (lambda text: None)
    data = read_toml(sc.file)
    out = Path(out)
    names = _resource_names(sc)
    files = _data_files(sc)
    values = {inst: [(var, files.get(x, x) if var.type == "String" else x) for var, x in ps]
              for inst, ps in sc.parameters.items()}
    scheme, packed = sc.scheme, {}
    if master == "flapfsi" and _feedback(sc):
        note(f"{out} couples its FMUs both ways and carries the {sc.scheme} coupling in flapfsi's annotation: "
             f"flapfsi run {out} iterates it; another master steps it without iterating and diverges (export "
             f"with --for MASTER to be told what runs there)")
    if master != "flapfsi":
        _refuse_feedback(sc, master, out)
        scheme, values = "jacobi", _jacobi_values(sc, values, master, out, note)
        values, packed, files = _tables_into_fmus(sc, values, files)
        for inst in packed:                 # its own copy: another instance may share the FMU file
            if any(names[o] == names[inst] for o in names if o != inst):
                names[inst] = f"{Path(names[inst]).stem}_{inst}.fmu"
        if master == "fmpy":
            values = _without_default_booleans(sc, values, out, note)
        note(MASTER_NOTES[master].format(file=str(out), stop=repr(sc.stop), step=repr(sc.step),
                                         early=repr(sc.stop - sc.step / 2), set=PARAMETER_SET))
    ssd = _system_structure(sc, data, names, values, scheme)
    ssv = _parameter_set(values)
    part = out.with_name(out.name + ".part")
    try:
        check_output_path(out)
        check_output_path(part)
    except OutputError as exc:
        raise SspError(out, "(export)", str(exc)) from None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            z.writestr(PARAMETERS, ssv)
            written = set()
            for inst, path in sc.fmu_files.items():
                entry = f"resources/{names[inst]}"
                if entry in written:
                    continue
                if inst in packed:
                    z.writestr(entry, packed[inst])
                else:
                    z.write(path, entry)
                written.add(entry)
            for path, entry in files.items():
                z.write(path, entry)
        part.replace(out)
    except OSError as exc:
        raise SspError(out, "(export)", f"cannot write the archive ({exc.strerror or exc})") from None
    finally:                          # failed or interrupted: no .part is left behind
        part.unlink(missing_ok=True)
    return out


MASTER_NOTES = {
    "libcosim": "libcosim: CosimExecution.from_ssp_file({file!r}) takes the step from the archive; step it "
                "to t = {stop} s",
    "ecos": 'Ecos: EcosSimulation(ssp_path={file!r}, step_size={step}), then sim.init(parameter_set="{set}") '
            "(without that name Ecos runs the FMUs' defaults, silently)",
    "fmpy": "FMPy: from fmpy.ssp.simulation import simulate_ssp; from fmpy.ssp.ssd import read_ssv; "
            "simulate_ssp({file!r}, stop_time={early}, step_size={step}, parameter_set=read_ssv({file!r}, "
            "resource='resources/parameters.ssv')): it starts every input at 0 and labels each row with its "
            "step's start, so stop half a step early and let the start-up die out",
    "omsimulator": "OMSimulator: its command line ignores the archive's stop time (OMSimulator "
                   "--stopTime={stop} {file}), its Python API the fixed step (call setFixedStepSize with {step})",
}


def _feedback(sc: Scenario) -> list[str]:
    """The connections of the first feedback loop between FMUs (two-way coupling), or none."""
    from flapfsi.orchestrator.graph import strongly_connected_components
    edges = {(c.source, c.target) for c in sc.connections if c.source != c.target}
    loops = [set(comp) for comp in strongly_connected_components(list(sc.fmus), edges) if len(comp) > 1]
    return sorted(c.text for c in sc.connections if loops and c.source in loops[0] and c.target in loops[0])


def _refuse_feedback(sc: Scenario, master: str, out: Path) -> None:
    """A feedback loop between FMUs (two-way coupling) cannot go to a master that steps it
    Jacobi-style without iterating: flapfsi's two-way BET diverges so within 16 steps (the added
    mass fed back through ddq), in libcosim, Ecos, FMPy and flapfsi alike."""
    fed = _feedback(sc)
    if fed:
        raise SspError(out, "(export)", f"{sc.file.name} couples its FMUs both ways ({'; '.join(fed)}): {master} "
                       f"steps a feedback loop Jacobi-style without iterating it, and flapfsi's two-way scenarios "
                       f"diverge that way within 16 steps. Export it for flapfsi (the default: flapfsi run of the "
                       f"archive iterates it as the scenario says), or export the scenario's one-way form (no "
                       f"connection back from the structure, aero two_way = false)")


def _jacobi_values(sc: Scenario, values: dict, master: str, out: Path, note) -> dict:
    """The parameter values of the scenario's Jacobi variant: every FMU that can take its inputs
    at the step's end is told to take them at its start, as a Jacobi master gives them."""
    changed = []
    result = {}
    for inst, pairs in values.items():
        result[inst] = []
        for var, value in pairs:
            if var.name == "inputs_at_step_end" and value in (True, 1, "true"):
                value = False
                changed.append(f"{inst}.inputs_at_step_end")
            result[inst].append((var, value))
    if sc.scheme != "jacobi":
        how = SCHEMES.get(sc.scheme, sc.scheme)
        note(f"{sc.file.name} is stepped {how}; {master} steps every FMU from the outputs of the step before "
             f"(Jacobi): {out} is the scenario's Jacobi variant (inputs at the step's start"
             + (", no iterations" if sc.scheme == "implicit" else "") + f"), and its results differ from "
             f"flapfsi run {sc.file.name} (hover's q_1 and q_2 over the last wingbeat by up to 0.089 % and 1.6 % "
             f"of their amplitudes). flapfsi run {out} runs the same variant here; a scenario with "
             "scheme = \"jacobi\" exports unchanged")
    elif changed:
        note(f"{', '.join(changed)} set false: a Jacobi master gives each FMU its inputs at the step's start")
    return result


def _tables_into_fmus(sc: Scenario, values: dict, files: dict):
    """Another master cannot resolve a path inside the archive: a built-in FMU that reads a table
    from its own resources when its ``table`` parameter is empty gets the table there (a copy of
    the FMU) and no parameter. Returns the values, the copies' bytes by instance, the files left."""
    import io
    entries = {entry: path for path, entry in files.items()}
    packed, used = {}, set()
    result = {}
    for inst, pairs in values.items():
        model = sc.fmus[inst].model_description.coSimulation.modelIdentifier
        result[inst] = []
        for var, value in pairs:
            if var.name == "table" and model in SHIPPED_TABLES and value in entries:
                buffer = io.BytesIO()
                with zipfile.ZipFile(sc.fmu_files[inst]) as src, zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as dst:
                    for item in src.infolist():
                        if item.filename != f"resources/{SHIPPED_TABLES[model]}":
                            dst.writestr(item, src.read(item.filename))
                    dst.write(entries[value], f"resources/{SHIPPED_TABLES[model]}")
                packed[inst] = buffer.getvalue()
                continue
            if var.type == "String" and value in entries:
                used.add(value)
            result[inst].append((var, value))
    return result, packed, {path: entry for path, entry in files.items() if entry in used}


def _without_default_booleans(sc: Scenario, values: dict, out: Path, note) -> dict:
    """FMPy's simulate_ssp sets every Boolean it is given to true: leave out those at their
    default false; a false the FMU does not default to cannot be said to FMPy at all."""
    left, result = [], {}
    for inst, pairs in values.items():
        result[inst] = []
        for var, value in pairs:
            if var.type == "Boolean" and value not in (True, 1, "true"):
                if str(var.start).lower() not in ("false", "0"):
                    raise SspError(out, f"{inst}.{var.name}", "false, but FMPy sets every Boolean given to true and "
                                   "the FMU's default is true: this scenario cannot be said to FMPy")
                left.append(f"{inst}.{var.name}")
                continue
            result[inst].append((var, value))
    if left:
        note(f"FMPy sets every Boolean it is given to true: {', '.join(left)} (false, their default) left out")
    return result


def _data_files(sc: Scenario) -> dict[str, str]:
    """The files the scenario's String parameters name (tables) -> their entry in the archive:
    they travel inside it, never as a path of this machine."""
    files, taken = {}, set()
    library = sc.loaded_with[0]
    for inst, values in sc.parameters.items():
        declared = library.file_parameters(sc.fmus[inst]) if library is not None else set()
        for var, value in values:
            if var.name not in declared:     # a String names a file only where the library says so
                continue
            if var.type == "String" and value and Path(value).is_absolute() and Path(value).is_file() and value not in files:
                name, n = Path(value).name, 2
                while name in taken:
                    name, n = f"{Path(value).stem}_{n}{Path(value).suffix}", n + 1
                taken.add(name)
                files[value] = f"{DATA_FOLDER}/{name}"
    return files


def _resource_names(sc: Scenario) -> dict[str, str]:
    """instance -> FMU file name under resources/ (one file per distinct FMU)."""
    by_path, names = {}, {}
    for inst, path in sc.fmu_files.items():
        key = Path(path).resolve()
        if key not in by_path:
            name = Path(path).name
            taken = set(by_path.values())
            stem, n = Path(name).stem, 2
            while name in taken:
                name, n = f"{stem}_{n}.fmu", n + 1
            by_path[key] = name
        names[inst] = by_path[key]
    return names


def _used_variables(sc: Scenario) -> dict[str, dict[str, object]]:
    """instance -> {variable name: Variable} of every connector the SSD declares: connected and
    recorded variables, and parameters the scenario sets."""
    used = {inst: {} for inst in sc.fmus}
    for c in sc.connections:
        for v in c.source_vars:
            used[c.source][v.name] = v
        for v in c.target_vars:
            used[c.target][v.name] = v
    for inst, var in sc.record:
        used[inst][var.name] = var
    for inst, params in sc.parameters.items():
        for var, _ in params:
            used[inst][var.name] = var
    return used


def _system_structure(sc: Scenario, data: dict, names: dict[str, str], parameter_values: dict,
                      scheme: str) -> bytes:
    name = sc.file.stem
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name, "description": sc.title})
    bindings = ET.SubElement(system, _q("ssd", "ParameterBindings"))
    ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"source": PARAMETERS})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    units = set()
    for inst, variables in _used_variables(sc).items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": inst, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{names[inst]}"})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for var in sorted(variables.values(), key=lambda v: v.vr):
            conn = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": var.name, "kind": KIND[var.causality]})
            attrs = {}
            if var.type == "Real" and var.unit in BASE_UNITS:
                attrs["unit"] = var.unit
                units.add(var.unit)
            ET.SubElement(conn, _q("ssc", ssp_type(var.type)), attrs)
        if parameter_values.get(inst):
            # The same values again, inline per component (libcosim and Ecos read only these; Ecos
            # applies the set of the name it is asked for).
            values = ET.SubElement(ET.SubElement(ET.SubElement(comp, _q("ssd", "ParameterBindings")),
                                                 _q("ssd", "ParameterBinding")), _q("ssd", "ParameterValues"))
            _parameters(ET.SubElement(values, _q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET}),
                        [(var.name, var, value) for var, value in parameter_values[inst]])
    connections = ET.SubElement(system, _q("ssd", "Connections")) if sc.connections else None   # none: no element (SSP)
    for c in sc.connections:
        for sv, tv in zip(c.source_vars, c.target_vars):
            ET.SubElement(connections, _q("ssd", "Connection"), {
                "startElement": c.source, "startConnector": sv.name, "endElement": c.target, "endConnector": tv.name})
    notes = ET.SubElement(system, _q("ssd", "Annotations"))
    oms = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": "org.openmodelica"})
    info = ET.SubElement(ET.SubElement(oms, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", "FixedStepMaster"), {"description": "oms-ma", "stepSize": repr(sc.step),
                                                        "absoluteTolerance": "1e-4", "relativeTolerance": "1e-4"})
    ours = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": ANNOTATION})
    scenario = {k: data[k] for k in ("title", "time", "coupling", "output") if k in data}
    scenario["coupling"] = {k: v for k, v in scenario.get("coupling", {}).items() if k != "connections"
                            and (scheme == sc.scheme or k != "implicit")}
    scenario["coupling"]["scheme"] = scheme
    scenario["time"] = {**scenario.get("time", {}), "step": sc.step}
    for k in ("wingbeats", "steps_per_wingbeat", "stop", "tolerance", "tolerance_on", "first_steps_per_wingbeat",
              "max_steps_per_wingbeat"):
        scenario["time"].pop(k, None)
    scenario["time"]["stop"] = sc.stop
    ET.SubElement(ours, _q("flapfsi", "Scenario"), {"scheme": scheme, "stepSize": repr(sc.step)}).text = \
        tomli_w.dumps(scenario)
    if units:
        unit_list = ET.SubElement(root, _q("ssd", "Units"))
        for u in sorted(units):
            unit = ET.SubElement(unit_list, _q("ssc", "Unit"), {"name": u})
            ET.SubElement(unit, _q("ssc", "BaseUnit"), {k: str(v) for k, v in BASE_UNITS[u].items()})
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": repr(sc.start), "stopTime": repr(sc.stop)})
    # libcosim takes its master algorithm from here (its parser reads the "osp:" prefix literally)
    osp = ET.SubElement(ET.SubElement(experiment, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        {"type": "com.opensimulationplatform"})
    ET.SubElement(ET.SubElement(osp, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  {"baseStepSize": repr(sc.step)})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _parameters(parameter_set, items) -> set:
    """``ssv:Parameters`` of ``(name, variable, value)`` under ``parameter_set``; the units used."""
    params = ET.SubElement(parameter_set, _q("ssv", "Parameters"))
    units = set()
    for name, var, value in items:
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
        attrs = {"value": _text_value(var.type, value)}
        if var.type == "Real" and var.unit in BASE_UNITS:
            attrs["unit"] = var.unit
            units.add(var.unit)
        ET.SubElement(p, _q("ssv", ssp_type(var.type)), attrs)
    return units


def ssp_type(fmi_type: str) -> str:
    """The SSP element of an FMI 2 type: an Enumeration as the Integer FMI 2 sets it by (an SSP
    Enumeration needs a definition of its own that no FMU here has)."""
    return "Integer" if fmi_type == "Enumeration" else fmi_type


def _parameter_set(values: dict) -> bytes:
    """The .ssv of the parameter values (tables named by their entries in the archive)."""
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    units = _parameters(root, [(f"{inst}.{var.name}", var, value)
                               for inst, pairs in values.items() for var, value in pairs])
    if units:
        unit_list = ET.SubElement(root, _q("ssv", "Units"))
        for u in sorted(units):
            unit = ET.SubElement(unit_list, _q("ssc", "Unit"), {"name": u})
            ET.SubElement(unit, _q("ssc", "BaseUnit"), {k: str(v) for k, v in BASE_UNITS[u].items()})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _text_value(kind: str, value) -> str:
    if kind == "Boolean":
        return "true" if value in (True, 1, "true") else "false"
    if kind == "Real":
        return repr(float(value))
    return str(value)


def contents(ssp: Path) -> tuple[int, int, int]:
    """(components, connections, parameter values) of an archive as written."""
    with zipfile.ZipFile(ssp) as z:
        system = ET.fromstring(z.read("SystemStructure.ssd")).find("ssd:System", NS)
        values = ET.fromstring(z.read(PARAMETERS)).findall("ssv:Parameters/ssv:Parameter", NS)
    return (len(system.findall("ssd:Elements/ssd:Component", NS)),
            len(system.findall("ssd:Connections/ssd:Connection", NS)), len(values))


def schema_errors(ssp: Path) -> list[str]:
    """The SSP 1.0 schema violations of the archive's SystemStructure.ssd and .ssv files
    (schemas from FMPy's package); empty when valid."""
    import fmpy
    from lxml import etree
    schema_dir = Path(fmpy.__file__).parent / "ssp" / "schema"
    ssd_schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureDescription.xsd")))
    ssv_schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureParameterValues.xsd")))
    errors = []
    with zipfile.ZipFile(ssp) as z:
        for name in z.namelist():
            schema = ssd_schema if name.endswith(".ssd") else ssv_schema if name.endswith(".ssv") else None
            if schema is None:
                continue
            doc = etree.fromstring(z.read(name))
            if not schema.validate(doc):
                errors += [f"{name}, line {e.line}: {e.message}" for e in schema.error_log]
    return errors


# --- import --------------------------------------------------------------------------------
def import_ssp(ssp: Path, scenario_out: Path, step: float | None = None) -> Path:
    """Write the scenario of an SSP archive to ``scenario_out`` (TOML), its FMUs extracted into
    ``<scenario_out stem>_fmus/`` beside it; returns the scenario's path."""
    ssp, scenario_out = Path(ssp), Path(scenario_out)
    folder = scenario_out.with_name(scenario_out.stem + "_fmus")
    made = [p for p in [folder, *folder.parents] if not p.exists()]    # the folders the import would make
    try:
        return _import(ssp, scenario_out, folder, step)
    except BaseException:
        for path in made:                   # nothing of a refused archive stays on disk
            shutil.rmtree(path, ignore_errors=True)
        raise


def _import(ssp: Path, scenario_out: Path, folder: Path, step) -> Path:
    with Archive(ssp) as z:
        if "SystemStructure.ssd" not in z.namelist():
            raise SspError(ssp, "SystemStructure.ssd", "missing: an SSP archive has it at its top level")
        try:
            root = ET.fromstring(z.read("SystemStructure.ssd"))
        except (ET.ParseError, ValueError) as exc:
            raise SspError(ssp, "SystemStructure.ssd", f"not well-formed XML ({exc})") from None
        system = root.find("ssd:System", NS)
        if system is None:
            raise SspError(ssp, "SystemStructureDescription", "has no System")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SspError(ssp, "(import)", f"cannot make {folder} ({exc.strerror or exc})") from None
        fmus, connectors = {}, {}
        for comp in system.findall("ssd:Elements/ssd:Component", NS):
            name, source = comp.get("name"), comp.get("source") or ""
            where = f"Component {name!r}"
            if not name or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                raise SspError(ssp, where, "a component needs a name that is an identifier (letters, digits, _)")
            if name in fmus:
                raise SspError(ssp, where, "two components of this name")
            if comp.get("type", "application/x-fmu-sharedlibrary") != "application/x-fmu-sharedlibrary":
                raise SspError(ssp, where, f"type {comp.get('type')!r}: only FMUs can be run")
            if source not in z.namelist():
                raise SspError(ssp, where, f"source {source!r} is not in the archive")
            if not source.endswith(".fmu"):
                raise SspError(ssp, where, f"source {source!r} is not an .fmu file")
            target = z.extract(source, folder / Path(source).name)
            problem = _fmu_problem(target)
            if problem:
                raise SspError(ssp, where, f"source {source!r} is not a usable FMU: {problem}")
            fmus[name] = target
            connectors[name] = {c.get("name") for c in comp.findall("ssd:Connectors/ssd:Connector", NS)}
        if not fmus:
            raise SspError(ssp, "System", "has no FMU components")
        connections = []
        for i, c in enumerate(system.findall("ssd:Connections/ssd:Connection", NS), 1):
            ends = [(c.get("startElement"), c.get("startConnector")), (c.get("endElement"), c.get("endConnector"))]
            for element, connector in ends:
                if element not in fmus:
                    raise SspError(ssp, f"Connection {i} ({element}.{connector})",
                                   f"element {element!r} is not a component of the system (components: "
                                   f"{', '.join(fmus)})")
                if connector not in connectors[element]:
                    raise SspError(ssp, f"Connection {i} ({element}.{connector})",
                                   f"component {element!r} declares no connector {connector!r}")
            connections.append(f"{written_reference(*ends[0])} -> {written_reference(*ends[1])}")
        parameters = _read_parameters(ssp, z, system, fmus)
        for values in parameters.values():      # files the archive carries: extracted beside the FMUs
            for var, value in values.items():
                if isinstance(value, str) and value.startswith(DATA_FOLDER + "/") and value in z.namelist():
                    target = z.extract(value, folder / Path(value).name)
                    values[var] = os.path.relpath(target.resolve(), scenario_out.parent.resolve())
        wing = _wing(fmus, folder)
    data = _scenario_data(ssp, root, system, step)
    here = scenario_out.parent.resolve()
    data["fmus"] = {name: {"fmu": os.path.relpath(path.resolve(), here),
                           **({"parameters": parameters[name]} if parameters.get(name) else {})}
                    for name, path in fmus.items()}
    data.setdefault("coupling", {})["connections"] = _grouped(connections, _array_sizes(fmus))
    if wing is not None:
        data["wing"] = {"file": os.path.relpath(wing.resolve(), here)}
    write_atomic(scenario_out, tomli_w.dumps(data))
    return scenario_out


def _fmu_problem(path: Path) -> str | None:
    """Why an FMU file from an archive cannot be run, or None: a zip of plain names (none that
    leaves its folder or names a drive) with a model description that can be read."""
    import fmpy
    try:
        with zipfile.ZipFile(path) as fmu:
            names = fmu.namelist()
    except ZIP_READ_ERRORS as exc:
        return f"not a zip archive ({exc})"
    for name in names:
        if not plain_entry(name) or ":" in name:      # fmpy refuses a ':' anywhere
            return f"entry {name!r} is not a plain path inside the FMU"
    if "modelDescription.xml" not in names:
        return "it has no modelDescription.xml"
    try:
        fmpy.read_model_description(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises its own kinds for a bad description
        return f"its modelDescription.xml cannot be read ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
    return None


def _read_parameters(ssp, z, system, fmus) -> dict[str, dict]:
    """The parameter values the archive binds: the system's bindings (names ``<component>.<variable>``)
    and each component's own (names of its variables; OMSimulator writes an .ssv per component,
    libcosim and Ecos read inline sets), from an .ssv file or inline. A value bound twice must be
    the same; a binding flapfsi cannot read (a ParameterMapping) is refused by name."""
    out = {name: {} for name in fmus}
    bound = {}                                  # (component, variable) -> where it was bound

    def put(inst, var, value, where):
        if (inst, var) in bound and out[inst][var] != value:
            raise SspError(ssp, where, f"binds {inst}.{var} = {value!r}, but {bound[inst, var]} bound it to "
                           f"{out[inst][var]!r}")
        out[inst][var], bound[inst, var] = value, where

    for binding in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        for name, value, where in _binding_values(ssp, z, binding, "System"):
            inst, _, var = name.partition(".")
            if inst not in fmus or not var:
                raise SspError(ssp, where, f"names no component's variable (expected <component>.<variable>, "
                               f"components: {', '.join(fmus)})")
            put(inst, var, value, where)
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        inst = comp.get("name")
        for binding in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for name, value, where in _binding_values(ssp, z, binding, f"Component {inst!r}"):
                if name.startswith(inst + "."):          # some tools write the component's name too
                    name = name[len(inst) + 1:]
                put(inst, name, value, where)
    return out


def _binding_values(ssp, z, binding, owner: str):
    """``(name, value, where)`` of one ParameterBinding: its .ssv file (``source``) or its inline
    ParameterValues, names with the binding's ``prefix`` taken off."""
    source, prefix = binding.get("source"), binding.get("prefix") or ""
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise SspError(ssp, f"{owner}: ParameterBinding {source or '(inline)'!r}: ParameterMapping",
                       "parameter mappings (.ssm) are not supported: bind the values by the variables' names")
    if source is not None:
        where = f"{owner}: ParameterBinding {source!r}"
        if source not in z.namelist():
            raise SspError(ssp, where, "is not in the archive")
        try:
            ssv = ET.fromstring(z.read(source))
        except (ET.ParseError, ValueError) as exc:
            raise SspError(ssp, where, f"not well-formed XML ({exc})") from None
    else:
        where = f"{owner}: ParameterBinding (inline)"
        ssv = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        if ssv is None:
            raise SspError(ssp, where, "has neither a source (.ssv file) nor inline ParameterValues")
    for p in ssv.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name") or ""
        here = f"{where}: Parameter {name!r}"
        if prefix:
            if not name.startswith(prefix):
                raise SspError(ssp, here, f"does not start with the binding's prefix {prefix!r}")
            name = name[len(prefix):]
        value = next(iter(p), None)
        if value is None or value.get("value") is None:
            raise SspError(ssp, here, "has no value")
        kind, text = value.tag.split("}")[1], value.get("value")
        try:
            yield name, {"Real": float, "Integer": int, "Boolean": _xs_boolean, "String": str}[kind](text), here
        except (KeyError, ValueError):
            allowed = " (xs:boolean: true, false, 1 or 0)" if kind == "Boolean" else ""
            raise SspError(ssp, here, f"{kind} value {text!r} cannot be read{allowed}") from None


def _xs_boolean(text: str) -> bool:
    """An SSP Boolean: the lexical forms of XML Schema's boolean, nothing else ("yes" is no value)."""
    value = {"true": True, "1": True, "false": False, "0": False}.get(text.strip())
    if value is None:
        raise ValueError(text)
    return value


def _wing(fmus: dict, folder: Path) -> Path | None:
    """The wing the FMUs were built for (resources/wing.npz of the first FMU that carries one)."""
    for path in fmus.values():
        with zipfile.ZipFile(path) as f:
            if "resources/wing.npz" in f.namelist():
                target = folder / "wing.npz"
                target.write_bytes(f.read("resources/wing.npz"))
                return target
    return None


def _scenario_data(ssp, root, system, step) -> dict:
    ours = system.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/flapfsi:Scenario", NS)
    if ours is not None and ours.text:
        try:
            data = tomllib.loads(ours.text)
        except tomllib.TOMLDecodeError as exc:
            raise SspError(ssp, f"Annotation {ANNOTATION!r}", f"not valid TOML ({exc})") from None
        data.setdefault("coupling", {})["scheme"] = ours.get("scheme", data.get("coupling", {}).get("scheme", "jacobi"))
        if step is not None:
            data["time"]["step"] = step
        return data
    experiment = root.find("ssd:DefaultExperiment", NS)
    oms = system.find("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']//oms:FixedStepMaster", NS)
    if step is None and oms is not None and oms.get("stepSize"):
        step = _seconds(ssp, "FixedStepMaster stepSize", oms.get("stepSize"))
    if step is None:
        raise SspError(ssp, "System", "no communication step: give it with --step, or in OpenModelica's "
                       "FixedStepMaster annotation")
    start = _seconds(ssp, "DefaultExperiment startTime", experiment.get("startTime", "0")) if experiment is not None else 0.0
    if experiment is None or experiment.get("stopTime") is None:
        raise SspError(ssp, "DefaultExperiment", "no stopTime: the run needs an end")
    return {"title": system.get("description") or system.get("name") or ssp.stem,
            "time": {"start": start, "stop": _seconds(ssp, "DefaultExperiment stopTime", experiment.get("stopTime")),
                     "step": step},
            "coupling": {"scheme": "jacobi"}}


def _seconds(ssp, where: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise SspError(ssp, where, "not a number of seconds")
    return value


def _array_sizes(fmus: dict[str, Path]) -> dict[tuple[str, str], int]:
    """``{(component, base name): n}`` of each FMU's arrays ``x[1] .. x[n]`` (its model description)."""
    import fmpy
    sizes = {}
    for name, path in fmus.items():
        for v in fmpy.read_model_description(str(path)).modelVariables:
            m = re.fullmatch(r"(\w+)\[(\d+)\]", v.name)
            if m:
                sizes[(name, m.group(1))] = max(sizes.get((name, m.group(1)), 0), int(m.group(2)))
    return sizes


def _grouped(connections: list[str], sizes: dict[tuple[str, str], int]) -> list[str]:
    """Element connections ``a.x[1] -> b.y[1]`` ... ``a.x[n] -> b.y[n]`` as one ``a.x -> b.y``
    where they connect the whole of both arrays (``sizes``), element k to element k, in whatever
    order the SSD lists them; every other connection as it is. The wiring never changes."""
    pattern = re.compile(r"^(\w+)\.(\w+)\[(\d+)\] -> (\w+)\.(\w+)\[(\d+)\]\Z")
    pairs: dict[tuple, list] = {}
    for c in connections:
        m = pattern.match(c)
        if m:
            pairs.setdefault((m[1], m[2], m[4], m[5]), []).append((int(m[3]), int(m[6])))
    whole = {key for key, got in pairs.items()
             if sizes.get(key[:2]) == sizes.get(key[2:]) == len(got)
             and sorted(got) == [(k, k) for k in range(1, len(got) + 1)]}
    out, written = [], set()
    for c in connections:
        m = pattern.match(c)
        key = (m[1], m[2], m[4], m[5]) if m else None
        if key not in whole:
            out.append(c)
        elif key not in written:
            out.append(f"{key[0]}.{key[1]} -> {key[2]}.{key[3]}")
            written.add(key)
    return out
