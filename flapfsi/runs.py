"""A run's results in memory, for a run just made or read back (``load_run``, the one reader of a
run folder): what the figures, tables and report read of it. The API's ``flapfsi.Run`` is this
class with its figures (flapfsi.api.running)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from flapfsi.orchestrator.recorder import read_results


class RunData:
    """A run's time series by variable name, its summary, harmonics and physical results.

    ``run["structure.q[1]"]`` is one column; ``run["structure.q"]`` an FMI array's elements as
    columns (instants, n); ``run.time`` the instants.

    Attributes
    ----------
    columns : list of str
        The recorded variables, as results.csv names them.
    summary : dict
        summary.json: time grid, coupling, wall time, warnings, harmonics, physical results.
    folder : Path or None
        The run folder (None for a run kept in memory only).
    scenario : Scenario or None
        What was run, when `run` made it.
    """

    def __init__(self, names: list[str], data: np.ndarray | None, summary: dict, folder: Path | None = None,
                 scenario=None):
        self.columns = list(names[1:])
        self.names = list(names)            # ``time`` and the columns, as results.csv heads them
        self._names, self._loaded, self.summary, self.folder = self.names, data, summary, folder
        self.scenario = scenario            # the Scenario it was made of, when flapfsi.run made it
        self._file = None                   # results.csv as it was when this Run was made (lazy rows)
        if data is None and folder is not None:
            from flapfsi.orchestrator.filecache import fingerprint
            self._file = fingerprint((Path(folder) / "results.csv").stat())

    @property
    def _data(self) -> np.ndarray:
        """The rows, read from the folder when first wanted: a long run's summary costs no memory
        for its results (a million steps are about 400 MB as numbers). A results.csv replaced
        since (another run into the same folder) is refused, never read as this run's."""
        if self._loaded is None:
            from flapfsi.orchestrator.filecache import fingerprint
            from flapfsi.orchestrator.outputs import OutputError
            path = Path(self.folder) / "results.csv"
            try:
                if fingerprint(path.stat()) != self._file:
                    raise OutputError(f"{path} changed since this Run was made (another run into {self.folder}?): "
                                      f"load it again with flapfsi.load_run")
                self._loaded = read_results(self.folder)[1]
            except (OSError, ValueError) as exc:
                raise OutputError(f"{self.folder}: results.csv cannot be read ({getattr(exc, 'strerror', None) or exc})"
                                  ) from None
        return self._loaded

    @property
    def data(self) -> np.ndarray:
        """Every row, the time first (instants, 1 + columns)."""
        return self._data

    @property
    def label(self) -> str:
        """What a figure calls the run: its title, or its folder's name."""
        return self.summary.get("title") or (Path(self.folder).name if self.folder is not None else "run")

    @property
    def period(self) -> float | None:
        """The period [s] of a periodic run (its wingbeat), None without one."""
        p = self.summary.get("period")
        return float(p) if isinstance(p, int | float) and not isinstance(p, bool) and p > 0 else None

    def column(self, name: str) -> np.ndarray:
        """One recorded column by its exact name.

        Parameters
        ----------
        name : str
            As results.csv heads it (``"time"``, ``"structure.q[1]"``).

        Returns
        -------
        numpy.ndarray
        """
        return self._data[:, self._names.index(name)]

    def matching(self, pattern: str) -> list[str]:
        """Columns ``<instance>.<pattern>``, in order (``pattern`` a regular expression)."""
        rx = re.compile(rf"^[^.]+\.{pattern}\Z")
        return [n for n in self._names if rx.match(n)]

    def last_wingbeat(self) -> tuple[np.ndarray, slice]:
        """The last whole period recorded: its fraction ``t/T`` (0 .. 1, both ends) and its rows.

        Raises
        ------
        OutputError
            A run without a period, or whose samples do not cover its last period evenly.
        """
        from flapfsi.orchestrator.harmonics import last_period_window
        from flapfsi.orchestrator.outputs import OutputError
        if self.period is None:
            raise OutputError(f"{self.folder}: summary.json has no period (a positive number of seconds)")
        t = self.column("time")
        rows = last_period_window(t, self.period)
        if rows is None:
            raise OutputError(f"{self.folder}: the samples do not cover the last wingbeat evenly")
        return np.round((t[rows] - t[rows.start]) / self.period, 12), rows     # 0 and 1 exactly, not 1e-16 off

    @property
    def time(self) -> np.ndarray:
        """The recorded instants [s], one per row (``run["aero.Q[1]"]`` has the same length)."""
        return self._data[:, 0]

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._names:
            return self._data[:, self._names.index(name)]
        elements = [n for n in self._names if n.startswith(name + "[") and n.endswith("]")]
        if not elements:
            raise KeyError(f"{name!r} is not recorded; recorded: {', '.join(self.columns)}")
        elements.sort(key=lambda n: int(n[len(name) + 1:-1]))
        return self._data[:, [self._names.index(n) for n in elements]]

    def __contains__(self, name: str) -> bool:
        try:
            self[name]
        except KeyError:
            return False
        return True

    @property
    def harmonics(self) -> dict:
        """Every harmonic of the summary: ``{variable: {"mean", "orders": {"n": {"magnitude",
        "phase"}}}}`` over the last wingbeat."""
        return self.summary.get("harmonics", {})

    def harmonic(self, name: str, order: int) -> complex:
        """One harmonic of a variable over the last wingbeat.

        Parameters
        ----------
        name : str
            A variable of the scenario's ``[output] harmonics``, by element (``"structure.q[2]"``).
        order : int
            ``n`` of ``n`` times the flap frequency (one of ``[output] orders``).

        Returns
        -------
        complex
            ``X_n = |X_n| e^{i phase}``, the complex amplitude (docs/conventions.md).
        """
        import cmath
        if name not in self.harmonics:
            raise KeyError(f"{name!r} has no harmonics; those with: {', '.join(self.harmonics) or 'none'}")
        orders = self.harmonics[name]["orders"]
        if str(order) not in orders:
            raise KeyError(f"{name!r}: no order {order}; orders: {', '.join(orders)}")
        h = orders[str(order)]
        return cmath.rect(h["magnitude"], h["phase"])

    @property
    def physical_summary(self):
        """The physical results as typed quantities, one name each.

        Returns
        -------
        flapfsi.quantities.PhysicalSummary
        """
        from flapfsi.quantities import PhysicalSummary
        return PhysicalSummary.from_summary(self.physical)

    @property
    def physical(self) -> dict:
        """Forces, lift, power, deflection, twist and the energy balance (docs/conventions.md)."""
        return self.summary.get("physical", {})

    def to_pandas(self):
        """The time series as a ``pandas.DataFrame`` indexed by time (pandas must be installed).

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd
        return pd.DataFrame(self._data[:, 1:], index=pd.Index(self.time, name="time"), columns=self.columns)

    def __repr__(self) -> str:
        where = f" in {self.folder}" if self.folder else ""
        return f"<Run {self.summary.get('title', '')!r}: {len(self.time)} rows of {len(self.columns)} columns{where}>"


def load_run(folder, cls: type | None = None) -> RunData:
    """The one reader of a run folder: a ``cls`` (default ``RunData``; the API's ``Run``) of its
    summary and its results' header, the rows read when first wanted; OutputError for a folder
    that holds no readable run (flapfsi.api.running.load_run documents it for users)."""
    import json

    from flapfsi.orchestrator.outputs import OutputError
    folder = Path(folder)
    for name in ("summary.json", "results.csv"):
        if not (folder / name).is_file():
            raise OutputError(f"{folder}: no {name}: not a run folder (flapfsi run and flapfsi.run(scenario, out) "
                              f"write one)")
    try:
        summary = json.loads((folder / "summary.json").read_text())
        with open(folder / "results.csv") as fh:          # the rows are read when first wanted
            names = fh.readline(1 << 20).rstrip("\n").split(",")
    except (OSError, ValueError) as exc:
        raise OutputError(f"{folder}: not a readable run ({getattr(exc, 'strerror', None) or exc})") from None
    if not isinstance(summary, dict):
        raise OutputError(f"{folder / 'summary.json'}: not a run's summary (a JSON object is expected)")
    if names[:1] != ["time"]:
        raise OutputError(f"{folder / 'results.csv'}: not a run's results (its first column is not time)")
    return (cls or RunData)(names, None, summary, folder)
