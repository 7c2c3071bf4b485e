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
they need flapfsi's orchestrator, fmpy and numpy. Finished cases are written one by one,
atomically, to ``<out>/cases/<id>.json``; running the sweep again skips them.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .scenario import ANGLE, ScenarioError, load_scenario, read_toml

MODES = ("one-at-a-time", "factorial", "latin-hypercube")


@dataclass
class Case:
    id: str
    values: dict          # parameter -> value as written (number or "x deg")


@dataclass
class Sweep:
    file: Path
    base: Path
    compare: Path | None
    mode: str
    parameters: dict      # parameter -> list of values, or {"min", "max"}
    cases: list[Case]


def _number(value) -> float:
    if isinstance(value, str):
        m = ANGLE.match(value)
        if m:
            return math.radians(float(m["value"]))
    return float(value)


def load_sweep(path) -> Sweep:
    file = Path(path)
    data = read_toml(file)
    for k in data:
        if k not in ("base", "compare", "sweep", "title", "description"):
            raise ScenarioError(file, k, "unknown key; expected base, compare, sweep")
    if not isinstance(data.get("base"), str):
        raise ScenarioError(file, "base", "expected the path of the base scenario")
    base = (file.parent / data["base"]).resolve()
    compare = (file.parent / data["compare"]).resolve() if "compare" in data else None
    for key, p in (("base", base), ("compare", compare)):
        if p is not None and not p.is_file():
            raise ScenarioError(file, key, f"no such scenario file {p}")
    sw = data.get("sweep", {})
    for k in sw:
        if k not in ("mode", "samples", "seed", "parameters"):
            raise ScenarioError(file, f"[sweep] {k}", "unknown key; expected mode, samples, seed, parameters")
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
        try:
            [_number(v) for v in (spec if isinstance(spec, list) else spec.values())]
        except (TypeError, ValueError):
            raise ScenarioError(file, f"[sweep.parameters] {name}", f"values must be numbers or \"<x> deg\", got {spec!r}") from None
    names = list(params)
    if mode == "one-at-a-time":
        combos = [{}] + [{n: v} for n in names for v in params[n]]
    elif mode == "factorial":
        combos = [dict(zip(names, vs)) for vs in itertools.product(*(params[n] for n in names))]
    else:
        from scipy.stats import qmc
        samples = sw.get("samples")
        if not isinstance(samples, int) or samples < 1:
            raise ScenarioError(file, "[sweep] samples", "latin-hypercube needs samples = <positive integer>")
        u = qmc.LatinHypercube(d=len(names), seed=int(sw.get("seed", 0))).random(samples)
        combos = []
        for row in u:
            c = {}
            for n, x in zip(names, row):
                spec = params[n]
                lo, hi = (_number(spec["min"]), _number(spec["max"])) if isinstance(spec, dict) else \
                    (min(map(_number, spec)), max(map(_number, spec)))
                c[n] = lo + x * (hi - lo)
            combos.append(c)
    cases = []
    for i, c in enumerate(combos):
        digest = hashlib.sha256(json.dumps(c, sort_keys=True).encode()).hexdigest()[:8]
        cases.append(Case(f"case-{i:04d}-{digest}", c))
    return Sweep(file, base, compare, mode, params, cases)


# --- what travels to the workers ------------------------------------------------------------
def _apply(data: dict, name: str, value, file: Path) -> None:
    """Set ``instance.parameter`` (an FMU parameter) or ``time.key`` / ``coupling.key`` ..."""
    head, _, rest = name.partition(".")
    if head in data.get("fmus", {}):
        data["fmus"][head].setdefault("parameters", {})[rest] = value
    elif head in ("time", "coupling", "output", "wing"):
        data.setdefault(head, {})[rest] = value
    else:
        raise ScenarioError(file, f"[sweep.parameters] {name}",
                            f"expected instance.parameter (instances: {', '.join(data.get('fmus', {}))}) or time.<key>")


_BYTES: dict = {}


def _file_bytes(path) -> tuple[bytes, str]:
    """A file's bytes and their digest, read once while the file is unchanged."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _BYTES:
        data = p.read_bytes()
        _BYTES[key] = (data, hashlib.sha256(data).hexdigest())
    return _BYTES[key]


def package_scenario(path: Path, overrides: dict, library, sweep_file: Path) -> dict:
    """The case's scenario as TOML text with FMUs and files by name, and the bytes of those files."""
    import tomli_w
    data = tomllib.loads(Path(path).read_text())
    for name, value in overrides.items():
        _apply(data, name, value, sweep_file)
    sc_file = Path(path)
    # resolve what the case's scenario needs, by the normal loader (checks the case too)
    tmp = Path(tempfile.mkdtemp(prefix="flapfsi_case_"))
    case_toml = tmp / sc_file.name
    for inst, spec in data.get("fmus", {}).items():
        for k, v in spec.get("parameters", {}).items():
            if isinstance(v, str) and (sc_file.parent / v).is_file():
                spec["parameters"][k] = str((sc_file.parent / v).resolve())
    if "wing" in data and "file" in data["wing"]:
        data["wing"]["file"] = str((sc_file.parent / data["wing"]["file"]).resolve())
    case_toml.write_text(tomli_w.dumps(data))
    sc = load_scenario(case_toml, library)
    files = {}
    for inst in data["fmus"]:
        key = f"fmu_{inst}.fmu"
        files[key] = _file_bytes(sc.fmu_files[inst])
        data["fmus"][inst]["fmu"] = key
        for k, v in list(data["fmus"][inst].get("parameters", {}).items()):
            if isinstance(v, str) and Path(v).is_absolute() and Path(v).is_file():
                fk = f"file_{inst}_{k}{Path(v).suffix}"
                files[fk] = _file_bytes(v)
                data["fmus"][inst]["parameters"][k] = fk
    data.pop("wing", None)
    return {"toml": tomli_w.dumps(data), "files": files}


def run_case(package: dict, case_id: str) -> dict:
    """On a worker: write the files, run the scenario, return harmonics and timing."""
    from .harmonics import harmonics
    from .master import Master
    t0 = time.perf_counter()
    out = {}
    with tempfile.TemporaryDirectory(prefix=f"flapfsi_{case_id}_") as tmp:
        tmp = Path(tmp)
        for name, data in package["files"].items():
            (tmp / name).write_bytes(data)
        (tmp / "case.toml").write_text(package["toml"])
        sc = load_scenario(tmp / "case.toml")
        result = Master(sc).run(tmp / "run")
        T = sc.period
        for col in result.columns:
            base = col.split(".", 1)[1].split("[")[0]
            if base in ("Q", "Q_inertial", "q"):
                h = harmonics(result.time, result.column(col), T, (1, 3))
                for n in ("1", "3"):
                    out[f"{col}|{n}w|mag"] = h["orders"][n]["magnitude"]
                    out[f"{col}|{n}w|phase"] = h["orders"][n]["phase"]
        fn = [c for c in result.columns if c.endswith(".F_N")]
        al = [c for c in result.columns if c.endswith(".alpha")]
        be = [c for c in result.columns if c.endswith(".beta")]
        if fn and al and be:
            last = result.time >= result.time[-1] - T + 0.5 * sc.step
            lift = result.column(fn[0]) * np.cos(result.column(al[0])) * np.cos(result.column(be[0]))
            out["mean_lift"] = float(lift[last][:-1].mean())
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _case_task(packages: dict, case_id: str) -> dict:
    row = {"case": case_id, "status": "ok", "message": ""}
    try:
        for model, package in packages.items():
            for k, v in run_case(package, f"{case_id}_{model}").items():
                row[k if model == "base" else f"{model}:{k}"] = v
    except Exception as exc:  # noqa: BLE001 - a failing case is recorded and the sweep goes on
        row["status"], row["message"] = "failed", f"{type(exc).__name__}: {exc}"
    return row


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_table(out: Path, sweep: Sweep) -> Path:
    rows = []
    for case in sweep.cases:
        f = out / "cases" / f"{case.id}.json"
        if f.exists():
            rows.append(json.loads(f.read_text()))
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    import csv
    path = out / "results.csv"
    with open(path.with_suffix(".csv.part"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    os.replace(path.with_suffix(".csv.part"), path)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
        cols = {k: [r.get(k) for r in rows] for k in keys}
        pq.write_table(pa.table(cols), out / "results.parquet")
    except ImportError:
        pass
    return path


def run_sweep(sweep: Sweep, out: Path, library, workers: int | None = None, scheduler: str | None = None,
              progress=None, stop_after: int | None = None) -> dict:
    """Run every case not yet finished in ``out``; returns counts. ``stop_after`` interrupts
    (as Ctrl-C would) after that many cases, for tests."""
    out = Path(out)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    todo = [c for c in sweep.cases if not (out / "cases" / f"{c.id}.json").exists()]
    skipped = len(sweep.cases) - len(todo)
    counts = {"cases": len(sweep.cases), "skipped": skipped, "done": 0, "failed": 0, "interrupted": False}
    try:
        return _run(sweep, out, library, todo, counts, workers, scheduler, progress, stop_after)
    except KeyboardInterrupt:              # Ctrl-C before the cluster was up: nothing was lost
        counts["interrupted"] = True
        write_table(out, sweep)
        counts["wall_time_s"] = 0.0
        return counts


def _run(sweep, out, library, todo, counts, workers, scheduler, progress, stop_after) -> dict:
    from distributed import Client, LocalCluster, as_completed
    packages = {}
    for case in todo:
        pk = {}
        for model, path in (("base", sweep.base), ("compare", sweep.compare)):
            if path is None:
                continue
            values = {k: (v if not isinstance(v, float) else float(v)) for k, v in case.values.items()}
            try:
                pk[model] = package_scenario(path, values, library, sweep.file)
            except (ScenarioError, ValueError) as exc:
                pk = str(exc)
                break
        packages[case.id] = pk
    t_start = time.perf_counter()
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="30s")
    else:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0", silence_logs=40)   # no fixed port
        client = Client(cluster)
    try:
        futures = {}
        shared = {}
        for case in todo:
            pk = packages[case.id]
            if isinstance(pk, str):                      # refused before running
                row = {"case": case.id, "status": "failed", "message": pk, **case.values}
                _write_atomic(out / "cases" / f"{case.id}.json", json.dumps(row))
                counts["failed"] += 1
                continue
            # FMU bytes are the same for most cases: ship each distinct file once
            for model in pk.values():
                for name, (data, key) in list(model["files"].items()):
                    if key not in shared:
                        shared[key] = client.scatter(data, broadcast=True)
                    model["files"][name] = shared[key]
            futures[client.submit(_case_task, pk, case.id, key=case.id, pure=False)] = case
        finished = 0
        for fut in as_completed(list(futures)):
            case = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker that died is one failed case
                row = {"case": case.id, "status": "failed", "message": f"{type(exc).__name__}: {exc}"}
            row.update({f"param:{k}": v for k, v in case.values.items()})
            _write_atomic(out / "cases" / f"{case.id}.json", json.dumps(row))
            counts["done" if row["status"] == "ok" else "failed"] += 1
            finished += 1
            if progress:
                elapsed = time.perf_counter() - t_start
                left = len(futures) - finished
                progress(counts, elapsed, elapsed / finished * left if finished else None)
            if stop_after is not None and finished >= stop_after:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        counts["interrupted"] = True
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    write_table(out, sweep)
    counts["wall_time_s"] = time.perf_counter() - t_start
    return counts


# --- Fig. 9 ---------------------------------------------------------------------------------
def _display(v):
    if isinstance(v, str) and ANGLE.match(v):
        return float(ANGLE.match(v)["value"]), "deg"
    return float(v), ""


def sweep_plot(out: Path, sweep: Sweep | None = None) -> Path:
    """Fig. 9: per varied parameter, the % magnitude difference and the phase difference at w and
    3w of Q_1 and Q_2 between the base model and the compared one."""
    import csv
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    rows = [r for r in csv.DictReader(open(out / "results.csv")) if r["status"] == "ok"]
    qcols = sorted({k.split("|")[0] for k in rows[0] if re.match(r"^[^:|]+\.Q\[\d\]\|", k)}) if rows else []
    if not rows or not any(k.startswith("compare:") for k in rows[0]):
        raise ValueError(f"{out / 'results.csv'}: no compared model in this sweep (add compare = ... to the sweep file)")
    params = [k for k in rows[0] if k.startswith("param:")]
    varied = {p: [r for r in rows if r.get(p)] for p in params}
    fig, axes = plt.subplots(2, len(params), figsize=(3.6 * len(params), 6), squeeze=False, constrained_layout=True)
    for j, p in enumerate(params):
        rs = sorted(varied[p], key=lambda r: _display(r[p])[0])
        x = [_display(r[p])[0] for r in rs]
        unit = _display(rs[0][p])[1] if rs else ""
        for q in qcols[:2]:
            for n, style in (("1", "o-"), ("3", "s--")):
                a = np.array([float(r[f"{q}|{n}w|mag"]) for r in rs])
                b = np.array([float(r[f"compare:{q}|{n}w|mag"]) for r in rs])
                pa_ = np.array([float(r[f"{q}|{n}w|phase"]) for r in rs])
                pb = np.array([float(r[f"compare:{q}|{n}w|phase"]) for r in rs])
                label = f"{q.split('.')[1]} {'w' if n == '1' else '3w'}"
                axes[0, j].plot(x, 100 * (a - b) / b, style, label=label)
                axes[1, j].plot(x, np.angle(np.exp(1j * (pb - pa_))), style, label=label)
        axes[0, j].set_title(p.split(":", 1)[1], fontsize=9)
        axes[1, j].set_xlabel(unit or "value")
        for ax in axes[:, j]:
            ax.grid(lw=0.3)
    axes[0, 0].set_ylabel("magnitude difference [%]")
    axes[1, 0].set_ylabel("phase difference [rad]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Sensitivity of the modal forces: base model against the compared one (Fig. 9)", fontsize=10)
    path = out / "sensitivity.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
