"""A UVLM solve made a distributed table (``flapfsi table from-uvlm``), cached by what it depends on."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapfsi.fmus.aero_table import read_table
from flapfsi.orchestrator.outputs import write_atomic
from flapfsi.uvlm import MAX_SECONDS, UvlmCase, UvlmError, UvlmLoads, UvlmSettings, force_centre, periodicity, solve


def write_uvlm_table(loads: UvlmLoads, case: UvlmCase, path: Path, change: float, settings: UvlmSettings) -> Path:
    """The last wingbeat as a distributed table (docs/tables.md), its header saying how it was made."""
    S = loads.F_N.shape[0] // 2
    P = loads.x.size
    info = loads.info
    lines = ["# flapfsi aerodynamic table", "# form: distributed",
             f"# description: UVLM panel loads of {Path(case.source).name or 'a scenario'}, last of "
             f"{settings.wingbeats} wingbeats: normal force of each panel at its centroid (wing frame)",
             f"# source: {info['solver']} (pterasoftware {info['pterasoftware']}), made by flapfsi table from-uvlm",
             f"# panels: {info['panels']}; {settings.steps_per_wingbeat} steps per wingbeat; "
             f"{'free' if settings.free_wake else 'prescribed'} wake, {settings.wake_wingbeats or 'all'} wingbeats kept",
             f"# free stream: {info['free_stream']}",
             f"# flight: f = {case.f:g} Hz, rho = {case.rho:g} kg/m3, U = {list(case.U)} m/s; kinematics: "
             + (f"table {case.kinematics.source}" if hasattr(case.kinematics, "spline") else "Fourier series "
                + json.dumps({k: v for k, v in sorted(case.kinematics.parameters.items()) if v})),
             f"# periodicity: harmonics at w and 3w of the last wingbeat within {100 * change:.2g} % of the one before "
             f"(tolerance {100 * settings.tolerance:g} %)" + ("" if change <= settings.tolerance else " -- NOT PERIODIC"),
             f"# settings: {json.dumps(info['settings'], sort_keys=True)}",
             "wingbeat_fraction,x,y,F_N"]
    frac = np.repeat(np.arange(S) / S, P)
    data = np.column_stack([frac, np.tile(loads.x, S), np.tile(loads.y, S), loads.F_N[S:].ravel()])
    # positions to 0.1 nm and forces to 12 digits: far below the solver's own accuracy
    lines += [f"{f:.17g},{x:.10g},{y:.10g},{F:.12g}" for f, x, y, F in data.tolist()]
    return _write_atomic(Path(path), "\n".join(lines) + "\n")


def _write_atomic(path: Path, text: str) -> Path:
    """orchestrator.outputs.write_atomic into a folder made if missing: an interrupted or failed
    write never leaves half a table (a failure is an OutputError naming the file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, text)
    return path


@dataclass
class UvlmTable:
    path: Path
    change: float
    periodic: bool
    r_F: float
    seconds: float
    cached: bool
    note: str


def make_table(case: UvlmCase, settings: UvlmSettings, out: Path, cache_dir: Path | None = None,
               allow_long: bool = False, on_estimate=None) -> UvlmTable:
    """Solve (or take from ``cache_dir``) and write the table to ``out``; the table is read back
    by the table FMU's reader as a check. A solve estimated beyond MAX_SECONDS is refused unless
    ``allow_long``; ``on_estimate(seconds)`` hears the estimate before it starts."""
    import importlib.metadata
    settings.check()
    version = importlib.metadata.version("pterasoftware")
    key = case.identity(settings, version)
    cached = cache_dir is not None and (Path(cache_dir) / f"{key}.csv").is_file()
    if not cached:
        estimate = settings.estimated_seconds()
        if estimate > MAX_SECONDS and not allow_long:
            raise UvlmError(f"this solve would take about {estimate / 3600:.3g} h here (more than "
                            f"{MAX_SECONDS / 3600:g} h, and memory to match): use fewer panels, steps or wingbeats, "
                            f"keep less wake (--wake-wingbeats), or ask for it with --allow-long")
        if on_estimate is not None:
            on_estimate(estimate)
    t0 = time.perf_counter()
    if cached:
        _write_atomic(Path(out), (Path(cache_dir) / f"{key}.csv").read_text())
        meta = json.loads((Path(cache_dir) / f"{key}.json").read_text())
        change, r_F, note = meta["change"], meta["r_F"], meta["note"]
    else:
        loads = solve(case, settings)
        change, r_F, note = periodicity(loads, case.wing), force_centre(loads), loads.info["free_stream"]
        write_uvlm_table(loads, case, out, change, settings)
        if cache_dir is not None:      # the summary first: a table in the cache always has one
            _write_atomic(Path(cache_dir) / f"{key}.json", json.dumps({"change": change, "r_F": r_F, "note": note}))
            _write_atomic(Path(cache_dir) / f"{key}.csv", Path(out).read_text())
    read_table(out, case.wing)                       # the table FMU can replay it
    return UvlmTable(Path(out), change, change <= settings.tolerance, r_F, time.perf_counter() - t0, cached, note)
