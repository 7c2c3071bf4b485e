"""An SSP 1.0 archive read back as a scenario (``flapfsi ssp import``, docs/ssp.md), its
entries checked before anything is extracted."""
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
from flapfsi.orchestrator.outputs import write_atomic
from flapfsi.orchestrator.scenario import written_reference
from flapfsi.ssp import ANNOTATION, DATA_FOLDER, NS, Archive, SspError, plain_entry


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
