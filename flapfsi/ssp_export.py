"""A scenario written as an SSP 1.0 archive (``flapfsi ssp export``, docs/ssp.md): its FMUs,
connections, parameter values and what other masters need of it."""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import tomli_w

from flapfsi.fmus.build import file_parameters
from flapfsi.orchestrator.outputs import OutputError, check_output_path
from flapfsi.orchestrator.scenario import Scenario, read_toml
from flapfsi.ssp import (
    ANNOTATION,
    BASE_UNITS,
    DATA_FOLDER,
    KIND,
    MASTERS,
    PARAMETER_SET,
    PARAMETERS,
    SCHEMES,
    SspError,
    _q,
)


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
        shipped = file_parameters(sc.fmus[inst].model_description.coSimulation.modelIdentifier)
        result[inst] = []
        for var, value in pairs:
            if var.name in shipped and value in entries:
                buffer = io.BytesIO()
                with zipfile.ZipFile(sc.fmu_files[inst]) as src, zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as dst:
                    for item in src.infolist():
                        if item.filename != f"resources/{shipped[var.name]}":
                            dst.writestr(item, src.read(item.filename))
                    dst.write(entries[value], f"resources/{shipped[var.name]}")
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
