"""Sweeps of scenarios on Dask, and their table."""
from __future__ import annotations

import copy
from pathlib import Path

from flapfsi.api.scenarios import MAX_WORKERS, _build_root, _whole
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator import scenario as _scenario


class SweepTable:
    """A sweep's results: one row per case (``rows``, dicts of the results.csv columns, numbers as
    floats), the ``counts`` of the run (cases, done, failed, skipped, wall_time_s, interrupted),
    its ``folder``, and whether it ``compared`` a second model (Fig. 9: flapfsi.sweeps.sweep_plot)."""

    def __init__(self, folder: Path, counts: dict, compared: bool = False):
        import csv
        self.folder, self.counts, self.compared = Path(folder), counts, compared
        with open(self.folder / "results.csv", newline="") as fh:
            self.rows = [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(fh)]

    def column(self, name: str) -> list:
        """One column of results.csv over the cases (None where a case has no value).

        Parameters
        ----------
        name : str
            E.g. ``"lift_mean_N"``, ``"structure.q[2]|3w|mag"``, ``"param:kinematics.alpha0"``.

        Returns
        -------
        list
        """
        return [row.get(name) for row in self.rows]

    def to_pandas(self):
        """results.csv as a ``pandas.DataFrame`` (pandas must be installed).

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd
        return pd.read_csv(self.folder / "results.csv")

    def __len__(self) -> int:
        return len(self.rows)

    def __repr__(self) -> str:
        c = self.counts
        return (f"<SweepTable {self.folder}: {len(self.rows)} rows; {c.get('done', '?')} done, "
                f"{c.get('failed', '?')} failed, {c.get('skipped', '?')} skipped of {c.get('cases', '?')} cases>")


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None if text == "" else text


def sweep(sweep_file, out, *, workers: int | None = None, scheduler: str | None = None, restart: bool = False,
          retry_failed: bool = True, build_dir=None, progress=None, announce=None, base_dir=None) -> SweepTable:
    """Run a sweep on Dask (docs/sweeps.md).

    Each case's row holds its parameters (the numbers the run uses: angles in radians; the base
    case, which varies nothing, the base scenario's), harmonics and physical results (with the
    base scenario's ``[flight]``). Finished cases in ``out`` are kept, so the same call goes on
    after an interruption. Dask pays when the cases outweigh starting its cluster (a few seconds
    for a local one): for a handful of short cases, a loop of `run` is faster.

    Parameters
    ----------
    sweep_file : str, Path or dict
        The sweep .toml (its base scenario, parameters and mode), or its tables as a dict
        (``{"base": "hover.toml", "sweep": {"mode": ..., "parameters": {...}}}``), written into
        ``out`` as ``sweep.toml``.
    out : str or Path
        The sweep folder: results.csv, sweep.json, a folder per case.
    workers : int, optional
        Worker processes of a local cluster (default: the cores).
    scheduler : str, optional
        Address of a running Dask scheduler instead, e.g. ``"tcp://10.0.0.5:8786"``.
    restart : bool
        Discard the finished cases of a different study found in ``out``.
    retry_failed : bool
        Run again the cases that failed before.
    build_dir : str or Path, optional
        Where the built-in FMUs are (default `BUILD`).
    progress : callable, optional
        ``progress(counts, elapsed_s, left_s)`` as cases finish.
    announce : callable, optional
        ``announce(text)`` for what the sweep says before it starts (the cluster's address).
    base_dir : str or Path, optional
        For a dict: where its relative paths (``base``, ``compare``, files) start (default: the
        current folder).

    Returns
    -------
    SweepTable
        ``counts["interrupted"]`` is set for an interrupted sweep (every finished case kept).

    Raises
    ------
    ScenarioError
        A bad sweep file or base scenario.
    SchedulerError
        A scheduler that does not answer.
    """
    from flapfsi.flight import flight_problems
    from flapfsi.orchestrator.sweep import load_sweep, run_sweep
    from flapfsi.sweeps import WingMetrics
    if isinstance(sweep_file, dict):
        sweep_file = _sweep_file_of(sweep_file, Path(out), Path(base_dir or Path.cwd()))
    if workers is not None:
        _whole("workers", workers, 1, MAX_WORKERS)
    sw = load_sweep(sweep_file)
    flight = _scenario.read_toml(sw.base).get("flight", {})
    for key, msg in flight_problems(flight if isinstance(flight, dict) else {"up": flight}):
        raise _scenario.ScenarioError(sw.base, f"[flight] {key}", msg)
    library = FlapFsiLibrary(_build_root(build_dir))
    counts = run_sweep(sw, Path(out), library, workers=workers, scheduler=scheduler, progress=progress,
                       retry_failed=retry_failed, restart=restart, case_metrics=WingMetrics(flight),
                       announce=announce)
    return SweepTable(Path(out), counts, compared=sw.compare is not None)


def _sweep_file_of(tables: dict, out: Path, base_dir: Path) -> Path:
    """A sweep given as a dict, written as ``<out>/sweep.toml`` with its relative paths made
    absolute from ``base_dir`` (the file is the study's record, as a sweep file is)."""
    import tomli_w

    from flapfsi.orchestrator.outputs import make_folder, write_atomic
    data = copy.deepcopy(tables)
    for key in ("base", "compare"):
        if isinstance(data.get(key), str):
            data[key] = str((base_dir / data[key]).resolve())
    params = (data.get("sweep") or {}).get("parameters") if isinstance(data.get("sweep"), dict) else None
    for spec in (params or {}).values():
        if isinstance(spec, list):
            spec[:] = [str((base_dir / v).resolve()) if isinstance(v, str) and (base_dir / v).is_file() else v
                       for v in spec]
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError) as exc:
        raise _scenario.ScenarioError(out / "sweep.toml", "(dict)", f"not a sweep's tables: {exc}") from None
    make_folder(out)
    write_atomic(out / "sweep.toml", text)
    return out / "sweep.toml"


# --- references and studies -----------------------------------------------------------------
