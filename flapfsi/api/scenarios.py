"""Scenarios: load one (a file or a dict), change it, see what its FMUs are given."""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from flapfsi.library import DEFAULT_BUILD, FlapFsiLibrary
from flapfsi.orchestrator import scenario as _scenario

BUILD = DEFAULT_BUILD                   # where the API builds and finds the built-in FMUs (make fmus's)
MAX_WORKERS = 1024                      # local sweep workers


def _build_root(build_dir) -> Path:
    return Path(build_dir) if build_dir is not None else BUILD


class Scenario(_scenario.Scenario):
    """A checked scenario: its FMUs, parameters, time grid, coupling and outputs.

    Made by `load_scenario`. Every ``with_*`` returns a new scenario, loaded again through every
    check of a scenario file (the same `ScenarioError` for a bad value); the scenario itself
    does not change.

    Attributes
    ----------
    file : Path
        The scenario file (for a dict: the name its relative paths start from).
    title : str
    source : dict
        The tables it was loaded from, as a scenario file writes them.
    step, stop, period : float
        Communication step, stop time and wingbeat period [s].
    """

    def with_parameters(self, parameters: dict) -> Scenario:
        """The scenario with FMU parameters changed.

        Parameters
        ----------
        parameters : dict
            ``{"instance.name": value}``, e.g. ``{"aero.rho": 0.6, "kinematics.alpha0": "50 deg"}``:
            the values a scenario file takes (numbers, ``"<x> deg"``, lists for FMI arrays).

        Returns
        -------
        Scenario
        """
        if not isinstance(parameters, dict):
            raise TypeError(f"expected a dict {{'instance.name': value}}, got {type(parameters).__name__}")
        return self.with_changes(parameters=parameters)

    def __getitem__(self, name: str):
        """A parameter's value as the run gives it (SI units: an angle in radians).

        Parameters
        ----------
        name : str
            ``"instance.parameter"``, e.g. ``sc["aero.rho"]``; an FMI array by element,
            ``sc["structure.zeta[1]"]``.

        Returns
        -------
        float, int, bool or str
        """
        inst, dot, var = str(name).partition(".")
        if not dot or inst not in self.fmus:
            raise KeyError(f"{name!r}: expected <instance>.<parameter> of one of {', '.join(self.fmus)}")
        values = self.parameters_of(inst)
        if var not in values:
            raise KeyError(f"{name!r}: not a parameter of {inst}; its parameters: {', '.join(values)}")
        return values[var]

    def parameters_of(self, instance: str) -> dict:
        """Every parameter of an instance as the run gives it (the FMU's defaults, overridden by
        the scenario's).

        Parameters
        ----------
        instance : str
            An instance of ``[fmus]``, e.g. ``"aero"``.

        Returns
        -------
        dict
            ``{name: value}``, FMI arrays by element.
        """
        from flapfsi.orchestrator.scenario import parameter_values
        if instance not in self.fmus:
            raise KeyError(f"{instance!r}: not an instance; the instances: {', '.join(self.fmus)}")
        return parameter_values(self, instance)

    def __repr__(self) -> str:
        return (f"<Scenario {self.title!r} from {self.file}: {', '.join(self.fmus)}; {self.n_steps} steps of "
                f"{1e3 * self.step:.4g} ms to t = {self.stop:.6g} s, {self.scheme}>")

    def __dir__(self):
        """What a user calls (tab completion): not the loader's bookkeeping."""
        hidden = {"loaded_with", "library_table", "fmu_refs", "sections", "auto_step", "implicit"}
        return sorted(n for n in set(super().__dir__()) if n not in hidden)

    def with_wing(self, wing) -> Scenario:
        """The same scenario on another wing model.

        Parameters
        ----------
        wing : str or Path
            A wing file (.npz, docs/wings.md). The built-in FMUs are built for it (about 1.5 s)
            and reused while it is unchanged.

        Returns
        -------
        Scenario
        """
        return self.with_changes(tables={"wing": {"file": str(Path(wing).resolve())}})

    def with_wingbeats(self, wingbeats: int, steps_per_wingbeat: int | None = None) -> Scenario:
        """The same scenario over another number of wingbeats.

        Parameters
        ----------
        wingbeats : int
            Periods of the flap frequency to run (instead of ``[time] stop`` or ``wingbeats``):
            a short run for a first look, a long one for a converged steady state.
        steps_per_wingbeat : int, optional
            Instead of ``[time] step`` or ``steps_per_wingbeat``.

        Returns
        -------
        Scenario
        """
        data = copy.deepcopy(self.source)
        grid = data.setdefault("time", {})
        grid.pop("stop", None)
        grid["wingbeats"] = wingbeats
        if steps_per_wingbeat is not None:
            grid.pop("step", None)
            grid["steps_per_wingbeat"] = steps_per_wingbeat
        return self._reloaded(data)

    def with_flight(self, up=None, body_mass: float | None = None, source: str | None = None) -> Scenario:
        """The scenario with its ``[flight]`` table changed (what lift and weight support mean).

        Parameters
        ----------
        up : sequence of 3 float, optional
            The vertical in XYZ: lift is ``F . up``.
        body_mass : float, optional
            The body's mass [kg], for the weight support of two wings and the specific power.
        source : str, optional
            Where the mass comes from.

        Returns
        -------
        Scenario
        """
        if up is not None and not isinstance(up, str) and hasattr(up, "__iter__"):
            up = [c.item() if hasattr(c, "item") else c for c in up]       # numpy numbers as Python's
        values = {k: v for k, v in (("up", up),
                                    ("body_mass", body_mass), ("body_mass_source", source)) if v is not None}
        return self.with_changes(tables={"flight": values})

    def _reloaded(self, data: dict) -> Scenario:
        library, data_dirs = self.loaded_with
        out = _scenario.load_scenario(self.file, library, data_dirs=data_dirs, data=data)
        return Scenario(**{name: getattr(out, name) for name in out.__dataclass_fields__})


def load_scenario(source, *, wing=None, base_dir=None, data_dirs=(), build_dir=None) -> Scenario:
    """A scenario from a ``.toml`` file or from a dict of the same tables (docs/scenarios.md).

    Parameters
    ----------
    source : str, Path or dict
        The scenario file, or its tables (``{"fmus": {...}, "time": {...}, ...}``).
    wing : str or Path, optional
        A wing model instead of the scenario's ``[wing] file``.
    base_dir : str or Path, optional
        For a dict: where its relative paths start (default: the current folder).
    data_dirs : sequence of paths
        Folders besides the scenario's own that the files it names may lie in.
    build_dir : str or Path, optional
        Where the built-in FMUs are built and found (default `BUILD`: the source checkout's
        ``build/fmus``, where ``make fmus`` built them, whatever the current folder; for an
        installed flapfsi ``~/.cache/flapfsi/fmus``).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Naming the file, the key and what is wrong, as ``flapfsi run`` prints it.
    """
    import os
    import re
    library = FlapFsiLibrary(_build_root(build_dir))
    if isinstance(source, dict):
        base = Path(base_dir or Path.cwd()).resolve()
        bad = [k for k in _all_keys(source) if not isinstance(k, str)]
        if bad:
            raise _scenario.ScenarioError(base / "scenario.toml", repr(bad[0]), "a key of a scenario's tables must be "
                                          "text, as in a TOML file")
        data = copy.deepcopy(source)
        # The file's name (its runs' default folder) from the title, never its folder: the dict's
        # relative paths start at base_dir, whatever the title says.
        title = data.get("title")
        stem = re.sub(r"[^A-Za-z0-9._ -]+", "_", title).strip(" ._")[:80] if isinstance(title, str) else ""
        path = base / f"{stem or 'scenario'}.toml"
    elif isinstance(source, (str, os.PathLike)):
        path = Path(source)
        data = _scenario.read_toml(path)
    else:
        raise TypeError(f"expected a scenario file (str or Path) or a dict of its tables, got {type(source).__name__}")
    if wing is not None:
        data["wing"] = {**data.get("wing", {}), "file": str(Path(wing).resolve())}
    sc = _scenario.load_scenario(path, library, data_dirs=data_dirs, data=data)
    return Scenario(**{name: getattr(sc, name) for name in sc.__dataclass_fields__})


def _whole(name: str, value, lo: int, hi: int) -> int:
    """An argument that must be a whole number from lo to hi, or a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{name} = {value!r}: expected a whole number from {lo} to {hi}")
    return int(value)


def _all_keys(tables):
    """Every key of nested tables (dicts inside dicts and lists)."""
    if isinstance(tables, dict):
        for key, value in tables.items():
            yield key
            yield from _all_keys(value)
    elif isinstance(tables, list):
        for value in tables:
            yield from _all_keys(value)
