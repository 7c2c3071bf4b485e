"""Parameter sweeps of a scenario on Dask (dask.distributed).

A sweep file (TOML) names a base scenario and what to vary::

    base = "hover.toml"                     # relative to the sweep file
    compare = "hover_bilateral_explicit.toml"   # optional: a second model run in every case
    [sweep]
    mode = "one-at-a-time"                  # or "factorial", or "latin-hypercube"
    samples = 20                            # latin-hypercube only
    seed = 1                                # latin-hypercube only
    [sweep.parameters]                      # "instance.parameter", or "time.<key>" etc.
    "kinematics.alpha0" = ["48.75 deg", "60 deg", "71.25 deg"]   # lists of values
    "kinematics.f" = { min = 15.0, max = 35.0 }                  # ranges (latin-hypercube)

one-at-a-time: the base case, then each parameter through its values with the others at the
base; factorial: every combination; latin-hypercube: ``samples`` points of the ranges.

Each case is an independent co-simulation on a worker. The FMU files and any file a scenario
names (tables) travel with the tasks as bytes, so workers need not share this machine's disk;
they need flapfsi's orchestrator, fmpy and numpy. A worker process writes each distinct file
once, under a name that ends in its digest. Finished cases are written one by one,
atomically, to ``<out>/cases/<id>.json``; running the sweep again skips them.
"""
from __future__ import annotations

import atexit
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
import threading
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .filecache import KNOWN, fingerprint
from .outputs import write_atomic
from .scenario import ScenarioError, angle, load_scenario, read_toml, scenario_identity
from .schema import SWEEP
from .schema import check as check_structure

MODES = ("one-at-a-time", "factorial", "latin-hypercube")
WORK_DIR = ".work"      # a local cluster's workers' folder inside the sweep's, removed at the end


@dataclass
class Case:
    id: str
    values: dict          # parameter -> value as written (number or "x deg")


@dataclass
class Sweep:
    """A sweep file, read and checked; its cases are made one at a time (``cases()``), so a
    sweep of any size costs no memory before it runs."""

    file: Path
    base: Path
    compare: Path | None
    mode: str
    parameters: dict      # parameter -> list of values, or {"min", "max"}
    samples: int = 0      # latin-hypercube
    seed: int = 0

    @property
    def case_count(self) -> int:
        lists = [len(v) for v in self.parameters.values()]
        if self.mode == "one-at-a-time":
            return 1 + sum(lists)
        if self.mode == "factorial":
            return math.prod(lists)
        return self.samples

    def values_of(self, i: int) -> dict:
        """The parameter values of case ``i`` (0 <= i < case_count)."""
        names = list(self.parameters)
        if self.mode == "one-at-a-time":
            if i == 0:
                return {}
            i -= 1
            for n in names:
                if i < len(self.parameters[n]):
                    return {n: self.parameters[n][i]}
                i -= len(self.parameters[n])
            raise IndexError(i)
        if self.mode == "factorial":
            out = {}
            for n in reversed(names):                # the last parameter varies fastest
                values = self.parameters[n]
                i, j = divmod(i, len(values))
                out[n] = values[j]
            return {n: out[n] for n in names}
        out = {}
        for d, n in enumerate(names):
            spec = self.parameters[n]
            lo, hi = (_number(spec["min"]), _number(spec["max"])) if isinstance(spec, dict) else \
                (min(map(_number, spec)), max(map(_number, spec)))
            out[n] = lo + latin_hypercube_point(i, d, self.samples, self.seed) * (hi - lo)
        return out

    def cases(self):
        for i in range(self.case_count):
            yield self.case(i)

    def case(self, i: int) -> Case:
        values = self.values_of(i)
        digest = hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:8]
        return Case(f"case-{i:04d}-{digest}", values)


def _blake(*parts) -> int:
    return int.from_bytes(hashlib.blake2b(repr(parts).encode(), digest_size=8).digest(), "little")


def _permute(i: int, n: int, key) -> int:
    """A seeded pseudo-random permutation of range(n) evaluated at i, without building it: a
    four-round Feistel network on the smallest even number of bits covering n, with cycle walking."""
    half = max(1, ((n - 1).bit_length() + 1) // 2)
    mask = (1 << half) - 1
    x = i
    while True:
        left, right = x >> half, x & mask
        for r in range(4):
            left, right = right, left ^ (_blake(key, r, right) & mask)
        x = (left << half) | right
        if x < n:
            return x


def latin_hypercube_point(i: int, dimension: int, n: int, seed: int) -> float:
    """Coordinate ``dimension`` of point ``i`` of an ``n``-point Latin hypercube in [0, 1): each
    dimension's strata are a seeded permutation of the points (so every stratum holds exactly
    one), and the position within the stratum is uniform, from the seed, the point and the
    dimension."""
    stratum = _permute(i, n, (seed, dimension))
    return (stratum + _blake("u", seed, dimension, i) / 2.0 ** 64) / n


def _number(value) -> float:
    """A sweep value as a number: ``"60 deg"`` in radians, or the number itself."""
    if isinstance(value, str):
        radians = angle(None, "", value)
        if radians is not None:
            return radians
    return float(value)


def _names_file(file: Path, value) -> bool:
    return isinstance(value, str) and angle(None, "", value) is None and (Path(file).parent / value).is_file()


def load_sweep(path) -> Sweep:
    file = Path(path)
    data = read_toml(file)
    check_structure(file, data, SWEEP)
    if "base" not in data:
        raise ScenarioError(file, "base", "expected the path of the base scenario")
    base = (file.parent / data["base"]).resolve()
    compare = (file.parent / data["compare"]).resolve() if "compare" in data else None
    for key, p in (("base", base), ("compare", compare)):
        if p is not None and not p.is_file():
            raise ScenarioError(file, key, f"no such scenario file {p}")
    sw = data.get("sweep", {})
    mode = sw.get("mode", "one-at-a-time")
    if mode not in MODES:
        raise ScenarioError(file, "[sweep] mode", f"unknown mode {mode!r}; expected one of {', '.join(MODES)}")
    params = sw.get("parameters", {})
    if not isinstance(params, dict) or not params:
        raise ScenarioError(file, "[sweep.parameters]", "expected a table of parameter = [values] or {min, max}")
    for name, spec in params.items():
        ok = (isinstance(spec, list) and spec) or (isinstance(spec, dict) and set(spec) == {"min", "max"})
        if not ok:
            raise ScenarioError(file, f"[sweep.parameters] {name}", "expected a list of values or { min = .., max = .. }")
        if mode != "latin-hypercube" and isinstance(spec, dict):
            raise ScenarioError(file, f"[sweep.parameters] {name}", f"ranges are for latin-hypercube; {mode} needs a list")
        if isinstance(spec, list):            # files (a kinematics table, a wing) by absolute path
            spec[:] = [str((file.parent / v).resolve()) if _names_file(file, v) else v for v in spec]
        try:
            for v in (spec if isinstance(spec, list) else spec.values()):
                if isinstance(v, list) and mode != "latin-hypercube" and v:   # a whole FMI array per case
                    [_number(x) for x in v]
                elif not (isinstance(v, str) and Path(v).is_absolute() and Path(v).is_file()):
                    _number(v)
        except (TypeError, ValueError):
            raise ScenarioError(file, f"[sweep.parameters] {name}", f"values must be numbers, \"<x> deg\", (for an "
                                f"array parameter) lists of them, or files next to the sweep file, got {spec!r}") from None
    samples, seed = 0, 0
    if mode == "latin-hypercube":
        samples, seed = sw.get("samples"), sw.get("seed", 0)
        if samples is None or samples < 1:
            raise ScenarioError(file, "[sweep] samples", "latin-hypercube needs samples = <positive integer>")
    return Sweep(file, base, compare, mode, params, samples, seed)


# --- what travels to the workers ------------------------------------------------------------
def _apply(data: dict, name: str, value, file: Path, section: str | None) -> None:
    """Set ``instance.parameter`` (an FMU parameter) or ``time.key`` / ``coupling.key`` / the
    FMU library's section (e.g. ``wing.file``)."""
    head, _, rest = name.partition(".")
    if head in data.get("fmus", {}):
        data["fmus"][head].setdefault("parameters", {})[rest] = value
    elif head in ("time", "coupling", "output") or (section and head == section):
        data.setdefault(head, {})[rest] = value
    else:
        extra = f", {section}.<key>" if section else ""
        raise ScenarioError(file, f"[sweep.parameters] {name}",
                            f"expected instance.parameter (instances: {', '.join(data.get('fmus', {}))}), "
                            f"time.<key>, coupling.<key>{extra}")


def _file_bytes(path) -> tuple[bytes, str]:
    """A file's bytes and their digest, read once while the file is unchanged."""
    def read(p: Path):
        data = p.read_bytes()
        return data, hashlib.sha256(data).hexdigest()
    return KNOWN.of_file("bytes and sha256", path, read)


def package_scenario(path: Path, overrides: dict, library, sweep_file: Path) -> dict:
    """The case's scenario as TOML text with FMUs and files by name, and the bytes and sha256 of
    those files (``files``: name -> (bytes, digest); the name ends in the digest's start)."""
    import tomli_w
    data = read_toml(Path(path))
    section = getattr(library, "section", None)
    for name, value in overrides.items():
        _apply(data, name, value, sweep_file, section)
    sc_file = Path(path)
    named = [spec.get("parameters", {}) for spec in data.get("fmus", {}).values()]
    named += [data[section]] if section and isinstance(data.get(section), dict) else []
    for table in named:                       # files next to the scenario: by absolute path
        for k, v in table.items():
            if isinstance(v, str) and (sc_file.parent / v).is_file():
                table[k] = str((sc_file.parent / v).resolve())
    # resolve what the case's scenario needs, by the normal loader (checks the case too)
    with tempfile.TemporaryDirectory(prefix="flapfsi_case_") as tmp:
        case_toml = Path(tmp) / sc_file.name
        case_toml.write_text(tomli_w.dumps(data))
        sc = load_scenario(case_toml, library)
    files = {}

    def add(stem: str, path) -> str:         # named by content too: a worker keeps it once
        data, digest = _file_bytes(path)
        name = f"{stem}-{digest[:16]}{Path(path).suffix}"
        files[name] = (data, digest)
        return name
    for inst in data["fmus"]:
        data["fmus"][inst]["fmu"] = add(f"fmu_{inst}", sc.fmu_files[inst])
        for k, v in list(data["fmus"][inst].get("parameters", {}).items()):
            if isinstance(v, str) and Path(v).is_absolute() and Path(v).is_file():
                data["fmus"][inst]["parameters"][k] = add(f"file_{inst}_{k}", v)
    for name in (section, *getattr(library, "extra_sections", ())) if section else ():
        data.pop(name, None)                  # the workers get FMU files, not the library's tables
    return {"toml": tomli_w.dumps(data), "files": files}


def study_identity(sweep: Sweep, library) -> str:
    """What a sweep's results depend on besides each case's values: the sweep file and the
    identities of its base and compared scenarios (scenario.scenario_identity). A changed study
    has another identity."""
    h = hashlib.sha256(Path(sweep.file).read_bytes())
    for path in (sweep.base, sweep.compare):
        if path is not None:
            h.update(b"\0" + scenario_identity(path, tomllib.loads(Path(path).read_text()), library).encode())
    return h.hexdigest()[:16]


MAX_STORED = 64          # files kept; beyond, the least recently used go


class SweepWorker:
    """What a process that runs sweep cases keeps from one case to the next: its InstancePool,
    the folder of the cases' files and which of them it wrote (path -> (digest, fingerprint))."""

    def __init__(self):
        self.pool = None
        self.folder: Path | None = None
        self.stored: dict = {}
        self.lock = threading.Lock()


# A module-level cache (one of three, docs/architecture.md): Dask runs cases as functions in a
# worker process, so the process is the worker whose lifetime this shares.
_WORKER = SweepWorker()


def case_files_folder(where=None) -> Path:
    """The folder where this process keeps the files of the cases it runs, each once (made on
    first use inside ``where``, a worker's own folder, or the temporary folder; removed at exit)."""
    if _WORKER.folder is None:
        _WORKER.folder = Path(tempfile.mkdtemp(prefix="flapfsi_case_files_", dir=where))
        atexit.register(shutil.rmtree, _WORKER.folder, True)
    return _WORKER.folder


def _store(folder: Path, files: dict) -> None:
    """Each of a case's files in ``folder`` under its name, written only if this process has not
    already written those bytes there (unchanged since): most cases of a sweep run the same FMUs,
    and a file that stays put is digested and read once (KNOWN). Bytes that are not those of
    their digest are refused."""
    stored = _WORKER.stored
    for name, (data, digest) in files.items():
        if Path(name).name != name or name.startswith("."):
            raise ValueError(f"{name!r}: a case's file must have a plain name")
        path = folder / name
        known = stored.pop(path, None)
        try:
            st = path.stat()
            unchanged = known == (digest, fingerprint(st))
        except OSError:
            unchanged = False
        if not unchanged:
            if hashlib.sha256(data).hexdigest() != digest:
                raise ValueError(f"{name}: its bytes are not those of their digest {digest[:16]}...")
            part = folder / f".{name}.part"
            part.write_bytes(data)            # scratch space: no fsync; the rename keeps it whole
            os.replace(part, path)
            st = path.stat()
        stored[path] = (digest, fingerprint(st))       # the most recent last
    current = {folder / name for name in files}
    for old in [p for p in stored if p not in current][:max(len(stored) - MAX_STORED, 0)]:
        del stored[old]
        old.unlink(missing_ok=True)


def _pool():
    if _WORKER.pool is None:
        from .fmi import InstancePool
        _WORKER.pool = InstancePool()
        atexit.register(_WORKER.pool.close)
    return _WORKER.pool


def run_case(package: dict, case_id: str, case_metrics=None) -> dict:
    """On a worker: write the files, run the scenario, return the harmonics of its summary
    (``<variable>|<n>w|mag`` and ``|phase``), what ``case_metrics(result, scenario)`` adds, and
    the case's stepping and wall time. ``case_metrics.sections(scenario)``, where it exists, gives
    the summary sections the run computes (``result.summary``); the run writes no results.csv."""
    from .master import Master
    t0 = time.perf_counter()
    out = {}
    try:                   # inside the worker's own folder: a local cluster's lies in the sweep's
        from distributed import get_worker
        where = get_worker().local_directory
    except (ImportError, ValueError):
        where = None
    folder = case_files_folder(where)
    with tempfile.TemporaryDirectory(prefix=f"flapfsi_{case_id}_", dir=where) as tmp:
        tmp = Path(tmp)
        with _WORKER.lock:
            _store(folder, package["files"])
        # beside its files, which it names by name (and may name nothing outside its folder)
        fd, case_toml = tempfile.mkstemp(prefix=".case_", suffix=".toml", dir=folder)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(package["toml"])
            sc = load_scenario(case_toml)
        finally:
            os.unlink(case_toml)
        # The case keeps its summary, not its rows: what the table gets is worked out from the
        # last period in memory (summary sections), so no results file is written.
        sections = case_metrics.sections(sc) if hasattr(case_metrics, "sections") else ()
        result = Master(sc, pool=_pool(), sections=sections, keep_rows=False).run(tmp / "run")
        for var, h in result.summary["harmonics"].items():
            for n, z in h["orders"].items():
                out[f"{var}|{n}w|mag"] = z["magnitude"]
                out[f"{var}|{n}w|phase"] = z["phase"]
        if case_metrics is not None:
            out.update(case_metrics(result, sc))
        out["stepping_s"] = result.summary["wall_time"]["stepping_s"]
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _case_task(packages: dict, case_id: str, case_metrics=None) -> dict:
    row = {"case": case_id, "status": "ok", "message": ""}
    try:
        for model, package in packages.items():
            for k, v in run_case(package, f"{case_id}_{model}", case_metrics).items():
                row[k if model == "base" else f"{model}:{k}"] = v
    except Exception as exc:  # noqa: BLE001 - a failing case is recorded and the sweep goes on
        row["status"], row["message"] = "failed", f"{type(exc).__name__}: {exc}"
    return row


def _read_case(path: Path) -> dict | None:
    """A finished case's record, or None if there is none (or it is unreadable: run it again)."""
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and "status" in row else None


def _finished_case_files(out: Path, sweep: Sweep) -> list[Path]:
    """The case files in ``out/cases`` that are cases of ``sweep``, in case order: listed from the
    folder (a million-case study interrupted after a few thousand is written in a moment, not
    after a look-up of every case it has)."""
    found = []
    try:
        names = os.listdir(out / "cases")
    except FileNotFoundError:
        return []
    for name in names:
        m = re.fullmatch(r"case-(\d+)-[0-9a-f]{8}\.json", name)
        if m and int(m[1]) < sweep.case_count and name == f"{sweep.case(int(m[1])).id}.json":
            found.append((int(m[1]), out / "cases" / name))
    return [path for _, path in sorted(found)]


def write_table(out: Path, sweep: Sweep) -> Path:
    """results.csv of every finished case, streamed (two passes over the case files: the columns,
    then the rows), written beside and renamed into place."""
    import csv
    finished = _finished_case_files(out, sweep)      # the cases there are, not every case of the study
    keys: dict[str, None] = {}
    for file in finished:
        row = _read_case(file)
        if row is not None:
            keys.update(dict.fromkeys(row))
    path = out / "results.csv"
    with open(path.with_suffix(".csv.part"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(keys))
        w.writeheader()
        for file in finished:
            row = _read_case(file)
            if row is not None:
                w.writerow(row)
    os.replace(path.with_suffix(".csv.part"), path)
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
        pq.write_table(pacsv.read_csv(path), out / "results.parquet")
    except ImportError:
        pass
    return path


class SchedulerError(RuntimeError):
    """A --scheduler address that does not answer as a Dask scheduler."""


SCHEDULER_ANSWER_TIMEOUT = 10.0     # s: a scheduler's reply to "identity", even over a slow link


def check_scheduler(address: str) -> None:
    """Ask ``address`` who it is, within SCHEDULER_ANSWER_TIMEOUT seconds; SchedulerError unless it
    answers as a Dask scheduler (a plain TCP server would otherwise make the client wait for ever).
    A TCP port nothing listens on is refused at once (Dask's connect would retry it)."""
    import asyncio

    from distributed.comm import connect
    timeout = SCHEDULER_ANSWER_TIMEOUT
    unreachable = _unreachable(address)
    if unreachable:
        raise SchedulerError(f"--scheduler {address}: {unreachable}")

    async def identity():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        try:
            await comm.write({"op": "identity"})
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()
    try:
        answer = asyncio.run(identity())
    except TimeoutError:
        raise SchedulerError(f"--scheduler {address}: no answer as a Dask scheduler within {timeout:g} s") from None
    except Exception as exc:  # noqa: BLE001 - whatever a foreign server makes the client do
        reason = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        raise SchedulerError(f"--scheduler {address}: not a Dask scheduler ({reason})") from None
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise SchedulerError(f"--scheduler {address}: answered, but not as a Dask scheduler")


def _unreachable(address: str) -> str | None:
    """Why a plain TCP address cannot be reached (its port refuses), found at once; None when
    something accepts the connection, and for other transports or errors (Dask's connect decides)."""
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port
    try:
        scheme, location = parse_address(address)
        if scheme != "tcp":
            return None
        host, port = parse_host_port(location)
    except ValueError:
        return None
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return None
    except ConnectionRefusedError:
        return "connection refused: nothing listens there (start the Dask scheduler first, or check the port)"
    except OSError:
        return None


def estimate_case_seconds(sweep: Sweep, library) -> float:
    """Seconds one case takes here: the base scenario run over at most one period (or 200
    steps) in this process, scaled to its length; twice that with a compared model."""
    from .master import Master
    sc = load_scenario(sweep.base, library)
    n = min(sc.n_steps, int(round(sc.period / sc.step)) if sc.period else 200)
    short = sc.with_time(sc.time.truncated(n))
    t0 = time.perf_counter()
    Master(short, keep_rows=False).run(None)
    return (time.perf_counter() - t0) * sc.n_steps / max(n, 1) * (2 if sweep.compare else 1)


def prepare_folder(sweep: Sweep, out: Path, library, restart: bool = False) -> str:
    """Make ``out``, and make sure what it holds belongs to this study (``sweep.json``); with
    ``restart``, discard another study's results. Returns the study identity."""
    identity = study_identity(sweep, library)
    cases = out / "cases"
    record = out / "sweep.json"
    old = None
    if record.exists():
        try:
            old = json.loads(record.read_text()).get("identity")
        except (OSError, ValueError, AttributeError):
            old = "unreadable"
    finished = list(cases.glob("*.json")) if cases.is_dir() else []
    if (old is not None and old != identity) or (old is None and finished):
        if not restart:
            raise ScenarioError(sweep.file, "(study)", f"{out} holds {len(finished)} finished cases of a different "
                                f"study (the sweep file, its scenarios, or a file they name changed since); "
                                f"run with --restart to discard them, or choose another --out")
        for f in finished:
            f.unlink()
        for f in ("results.csv", "results.parquet", "sensitivity.png"):
            (out / f).unlink(missing_ok=True)
    cases.mkdir(parents=True, exist_ok=True)
    write_atomic(record, json.dumps({"identity": identity, "sweep": str(sweep.file), "base": str(sweep.base),
                                      "compare": str(sweep.compare) if sweep.compare else None,
                                      "cases": sweep.case_count}, indent=2) + "\n")
    return identity


def run_sweep(sweep: Sweep, out: Path, library, workers: int | None = None, scheduler: str | None = None,
              progress=None, stop_after: int | None = None, retry_failed: bool = True,
              restart: bool = False, announce=None, case_metrics=None) -> dict:
    """Run every case not yet finished in ``out`` (and, with ``retry_failed``, every case that
    failed before); returns counts. ``announce(text)`` hears the case count and the estimated
    time before anything is submitted. ``case_metrics(result, scenario) -> dict`` adds columns
    of the application's own from ``result.summary`` (it runs on the workers: picklable; its
    ``sections(scenario)``, if any, are computed by the run; a case keeps no time series). ``stop_after``
    interrupts (as Ctrl-C would) after that many cases, for tests. SIGINT/SIGTERM keep every finished case (counts["interrupted"])."""
    from .outputs import FolderLock, make_folder
    out = Path(out)
    make_folder(out)
    lock = FolderLock(out, f"sweep {sweep.file}")
    lock.acquire()
    counts = {"cases": sweep.case_count, "skipped": 0, "done": 0, "failed": 0, "retried": 0,
              "interrupted": False, "signal": None, "wall_time_s": 0.0}
    t_start = time.perf_counter()
    try:
        prepare_folder(sweep, out, library, restart)
        if scheduler:
            check_scheduler(scheduler)
        _run(sweep, out, library, counts, workers, scheduler, progress, stop_after, retry_failed, announce,
             case_metrics)
    except KeyboardInterrupt as exc:         # SIGINT/SIGTERM (interrupts.Interrupted): nothing finished is lost
        counts["interrupted"] = True
        counts["signal"] = getattr(exc, "signum", 2)
    finally:
        try:
            write_table(out, sweep)
        finally:
            lock.release()
    counts["wall_time_s"] = time.perf_counter() - t_start
    return counts


def column_value(value):
    """A sweep value as results.csv holds it: the number the run uses (``"<x> deg"`` in radians),
    a list as JSON text of such numbers, a file's path as text."""
    if isinstance(value, list):
        return json.dumps([column_value(v) for v in value])
    if isinstance(value, str):
        radians = angle(None, "", value)
        return value if radians is None else radians
    return value


def base_values(sweep: Sweep, library) -> dict:
    """``{"param:<name>": value}`` of the base scenario for every swept name: what the base case
    (which varies nothing) runs with, as ``column_value`` writes the others'."""
    from .scenario import parameter_values
    sc = load_scenario(sweep.base, library)
    out = {}
    for name in sweep.parameters:
        inst, _, var = name.partition(".")
        if inst in sc.fmus:                  # an FMU parameter (an FMI array: its elements in order)
            given = parameter_values(sc, inst)
            elements = [given.get(v.name) for v in sc.fmus[inst].lookup(var) or ()]
            if not elements or None in elements:
                value = None                 # no start value (an input the base leaves at 0)
            else:
                value = elements[0] if var in given else elements
        else:                                # a scenario setting such as time.wingbeats
            table = sc.source.get(inst)
            value = table.get(var) if isinstance(table, dict) else None
        out[f"param:{name}"] = None if value is None else column_value(value)
    return out


def _case_parameters(case: Case, base: dict) -> dict:
    """A row's parameter columns: the case's values, or the base scenario's for the base case."""
    return {f"param:{k}": column_value(v) for k, v in case.values.items()} if case.values else dict(base)


def _todo(sweep: Sweep, out: Path, counts: dict, retry_failed: bool):
    """The cases to run, lazily: not finished, or failed before (when retrying)."""
    for case in sweep.cases():
        row = _read_case(out / "cases" / f"{case.id}.json")
        if row is not None and (row["status"] == "ok" or not retry_failed):
            counts["skipped"] += 1
            continue
        if row is not None:
            counts["retried"] += 1
        yield case


def _run(sweep, out, library, counts, workers, scheduler, progress, stop_after, retry_failed, announce,
         case_metrics) -> None:
    from distributed import Client, as_completed
    n_workers = workers or os.cpu_count() or 1
    todo = _todo(sweep, out, counts, retry_failed)
    try:
        base = base_values(sweep, library)
    except ScenarioError:               # a base that does not load: each case says why
        base = {}
    if announce is not None:
        per_case = estimate_case_seconds(sweep, library)
        where = f"on {scheduler}" if scheduler else f"on {n_workers} local worker{'s' * (n_workers > 1)}"
        announce(f"{sweep.case_count} cases, about {per_case:.2g} s each here; "
                 f"at most {human_seconds(per_case * sweep.case_count / n_workers)} {where} "
                 f"(finished cases are skipped)")
    t_start = time.perf_counter()
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="30s")
        n_workers = max(len(client.scheduler_info().get("workers", {})), 1)
    else:
        cluster = _quiet_cluster(n_workers, out / WORK_DIR)
        client = Client(cluster)
    try:
        futures, shared, finished = {}, {}, 0
        pending = as_completed()
        window = 4 * n_workers               # cases in flight: memory stays bounded for any sweep size

        def submit_next() -> bool:
            for case in todo:
                pk = {}
                try:
                    for model, path in (("base", sweep.base), ("compare", sweep.compare)):
                        if path is not None:
                            pk[model] = package_scenario(path, case.values, library, sweep.file)
                except Exception as exc:  # noqa: BLE001 - refused before running: one failed case
                    text = str(exc) if isinstance(exc, ScenarioError | ValueError) else f"{type(exc).__name__}: {exc}"
                    row = {"case": case.id, "status": "failed", "message": text, **_case_parameters(case, base)}
                    write_atomic(out / "cases" / f"{case.id}.json", json.dumps(row))
                    counts["failed"] += 1
                    continue
                # FMU bytes are the same for most cases: ship each distinct file once
                for model in pk.values():
                    for name, (data, key) in list(model["files"].items()):
                        if key not in shared:
                            shared[key] = client.scatter(data, broadcast=True)
                        model["files"][name] = (shared[key], key)
                fut = client.submit(_case_task, pk, case.id, case_metrics, key=case.id, pure=False)
                futures[fut] = case
                pending.add(fut)
                return True
            return False

        while len(futures) < window and submit_next():
            pass
        for fut in pending:
            case = futures.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker that died is one failed case
                row = {"case": case.id, "status": "failed", "message": f"{type(exc).__name__}: {exc}"}
            row.update(_case_parameters(case, base))
            write_atomic(out / "cases" / f"{case.id}.json", json.dumps(row))
            counts["done" if row["status"] == "ok" else "failed"] += 1
            finished += 1
            submit_next()
            if progress:
                elapsed = time.perf_counter() - t_start
                left = counts["cases"] - counts["skipped"] - counts["done"] - counts["failed"]
                progress(counts, elapsed, elapsed / finished * left if finished else None)
            if stop_after is not None and finished >= stop_after:
                raise KeyboardInterrupt
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
            shutil.rmtree(out / WORK_DIR, ignore_errors=True)


def _quiet_cluster(n_workers: int, work_dir: Path):
    """A local cluster whose processes ignore SIGINT and SIGHUP: Ctrl-C or a closed terminal
    reaches the whole process group, and the workers would each print a traceback; this process
    handles it. Its workers leave out dask's heartbeat-race message at shutdown (worker_logs)."""
    import signal

    import dask
    from distributed import LocalCluster
    # SIGHUP too: a closed terminal reaches the whole group; this process stops the cluster
    quiet = [signal.SIGINT] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in quiet} if _main_thread() else {}
    scratch = Path(work_dir) / "tmp"          # the workers' temporary files (unpacked FMUs, case folders)
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        # Dask's statistical profiler keeps a second's call-stack tree for an hour: 73 kB a case
        # of worker memory in a long sweep (10^4 cases: 98 -> 455 MB a worker); its logs keep
        # 10^3-10^4 entries per kind and the system monitor an hour of samples (~2.7 kB a case
        # more, 23 Python objects). Sweeps need none of them: each case's record is its JSON file.
        preload = list(dask.config.get("distributed.worker.preload", None) or []) + [f"{__package__}.worker_logs"]
        # temporary-directory: the scheduler's and nannies' scratch space (else dask-scratch-space
        # and its lock files, left in the system's temporary folder) goes into work_dir too.
        with dask.config.set({"temporary-directory": str(work_dir),
                              "distributed.worker.profile.enabled": False,
                              "distributed.admin.log-length": 100, "distributed.admin.low-level-log-length": 100,
                              "distributed.admin.system-monitor.log-length": 120,
                              "distributed.worker.preload": preload}):
            return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                dashboard_address=":0", silence_logs=40,        # no fixed port
                                local_directory=str(work_dir),                 # removed at the end
                                env={"TMPDIR": str(scratch)})                  # so is what a killed worker leaves
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def human_seconds(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 172800:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"
