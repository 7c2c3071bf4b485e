"""The whole system as one standard file: SSP 1.0 (System Structure and Parameterization).

What export (flapfsi.ssp_export) and import (flapfsi.ssp_import) share: the namespaces, the
archive's limits and checks (``Archive``), ``contents`` and ``schema_errors``.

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

import os
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from flapfsi.fmus.wing import ZIP_READ_ERRORS
from flapfsi.orchestrator.outputs import OutputError, special_file, write_atomic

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
SCHEMES = {"gauss-seidel": "Gauss-Seidel", "implicit": "implicitly (iterated to convergence)"}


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
