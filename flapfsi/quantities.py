"""The physical results of a run, typed: one name per quantity, its unit and where summary.json
keeps it (docs/conventions.md, "Physical results").

``PhysicalSummary`` is what flapfsi.physical computes and writes into the summary (``to_summary``:
the values grouped, ``physical[group][key]``, the field's ``path``), and what the printout, a
sweep's table (its columns), the report (its rows) and ``Run.physical_summary`` iterate.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


def quantity(path: tuple, unit: str, text: str, report: tuple | None = None, sweep: bool = False,
             printed: tuple | None = None):
    """A field of PhysicalSummary: ``path`` in summary.json's ``physical`` (an element of a list
    by its index), ``unit``, ``text`` (what it is), ``report`` = (label, scale, format) of its row
    in the report page, ``sweep``: a column of a sweep's table, ``printed`` = (label, scale, unit,
    format) of its place in ``flapfsi run``'s printout, on the line of its group (``path[0]``)."""
    return field(default=None, metadata={"path": path, "unit": unit, "text": text, "report": report, "sweep": sweep,
                                         "printed": printed})



def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, list) else x


def _lists(x):
    return [_lists(v) for v in x] if isinstance(x, tuple) else x


@dataclass(frozen=True)
class PhysicalSummary:
    """The physical results over a run's last wingbeat, one wing (None where not recorded)."""

    window_s: tuple | None = quantity(("window_s",), "s", "the last wingbeat's first and last instant")
    instances: dict | None = quantity(("instances",), "-", "the instance of each role (kinematics, aero, structure)")
    force_frame: str | None = quantity(("force", "frame"), "-", "the frame and wing the forces are of")
    body_mass_source: str | None = quantity(("lift", "body_mass_source"), "-", "where the body mass is from")
    power_wings: str | None = quantity(("power", "wings"), "-", "how many wings the powers are of")

    lift_up: tuple | None = quantity(("lift", "up"), "1", "the unit vector up, in XYZ ([flight] up)",
                                     printed=("lift F . up", "up", 1.0, "", "{:g}"))
    lift_mean_N: float | None = quantity(("lift", "mean_N"), "N", "mean lift F . up",
                                         ("mean lift F . up [mN]", 1e3, "{:.3g}"), sweep=True,
                                         printed=("lift F . up", "mean", 1e3, "mN", "{:.3g}"))
    lift_max_N: float | None = quantity(("lift", "max_N"), "N", "largest lift", printed=("lift F . up", "max", 1e3, "mN", "{:.3g}"))
    lift_min_N: float | None = quantity(("lift", "min_N"), "N", "smallest lift", printed=("lift F . up", "min", 1e3, "mN", "{:.3g}"))
    lift_mean_horizontal_N: float | None = quantity(
        ("lift", "mean_horizontal_N"), "N", "|mean F| across up", printed=("lift F . up", "mean across up", 1e3, "mN", "{:.3g}"))
    body_mass_kg: float | None = quantity(("lift", "body_mass_kg"), "kg", "the body mass ([flight] body_mass)",
                                          printed=("body", "mass", 1e3, "g", "{:.3g}"))
    weight_N: float | None = quantity(("lift", "weight_N"), "N", "the body's weight",
                                      printed=("body", "weight", 1e3, "mN", "{:.3g}"))
    weight_support: float | None = quantity(("lift", "weight_support"), "1", "2 x mean lift / body weight",
                                            ("weight support, two wings [%]", 100.0, "{:.0f}"), sweep=True,
                                            printed=("body", "two wings carry", 100.0, "% of the weight", "{:.0f}"))
    force_mean_N: tuple | None = quantity(("force", "mean_N"), "N", "mean force in XYZ",
                                          printed=("force F = R F_w", "mean", 1e3, "mN", "{:.3g}"))
    force_mean_X_N: float | None = quantity(("force", "mean_N", 0), "N", "mean force along X", sweep=True)
    force_mean_Y_N: float | None = quantity(("force", "mean_N", 1), "N", "mean force along Y", sweep=True)
    force_mean_Z_N: float | None = quantity(("force", "mean_N", 2), "N", "mean force along Z", sweep=True)
    force_magnitude_of_mean_N: float | None = quantity(
        ("force", "magnitude_of_mean_N"), "N", "|mean F| in XYZ", ("|mean F| in XYZ [mN]", 1e3, "{:.3g}"),
        printed=("force F = R F_w", "|mean|", 1e3, "mN", "{:.3g}"))
    force_max_N: tuple | None = quantity(("force", "max_N"), "N", "largest force along X, Y and Z (each its own)")
    force_min_N: tuple | None = quantity(("force", "min_N"), "N", "smallest force along X, Y and Z (each its own)")
    force_peak_magnitude_N: float | None = quantity(("force", "peak_magnitude_N"), "N", "largest |F|",
                                                    printed=("force F = R F_w", "peak |F|", 1e3, "mN", "{:.3g}"))
    aero_power_mean_W: float | None = quantity(("power", "aero_mean_W"), "W", "mean aerodynamic power",
                                               ("mean aerodynamic power [mW]", 1e3, "{:.3g}"), sweep=True,
                                               printed=("aerodynamic power", "mean", 1e3, "mW", "{:.3g}"))
    aero_power_max_W: float | None = quantity(("power", "aero_max_W"), "W", "largest aerodynamic power",
                                              printed=("aerodynamic power", "max", 1e3, "mW", "{:.3g}"))
    aero_power_min_W: float | None = quantity(("power", "aero_min_W"), "W", "smallest aerodynamic power",
                                              printed=("aerodynamic power", "min", 1e3, "mW", "{:.3g}"))
    aero_specific_power_W_per_kg: float | None = quantity(
        ("power", "aero_specific_W_per_kg"), "W/kg", "2 x mean aerodynamic power / body mass",
        ("body-mass-specific aerodynamic power, two wings [W/kg]", 1.0, "{:.3g}"),
        printed=("aerodynamic power", "two wings per body mass", 1.0, "W/kg", "{:.3g}"))
    inertial_power_mean_W: float | None = quantity(("power", "inertial_mean_W"), "W", "mean inertial power",
                                                   printed=("inertial power", "mean", 1e3, "mW", "{:.2g}"))
    inertial_power_max_W: float | None = quantity(("power", "inertial_max_W"), "W", "largest inertial power",
                                                  ("maximum inertial power [mW]", 1e3, "{:.3g}"),
                                                  printed=("inertial power", "max", 1e3, "mW", "{:.3g}"))
    inertial_power_min_W: float | None = quantity(("power", "inertial_min_W"), "W", "smallest inertial power",
                                                  printed=("inertial power", "min", 1e3, "mW", "{:.3g}"))
    inertial_positive_power_mean_W: float | None = quantity(
        ("power", "inertial_positive_mean_W"), "W", "mean of the inertial power's positive part",
        ("mean positive inertial power [mW]", 1e3, "{:.3g}"),
        printed=("inertial power", "mean of its positive part", 1e3, "mW", "{:.3g}"))
    tip_chord_m: tuple | None = quantity(("deformation", "tip_chord_m"), "m",
                                         "the tip chord's ends, ((x, r), (x, r)), where the tip deflection is taken")
    tip_max_deflection_mm: float | None = quantity(
        ("deformation", "tip_max_deflection_mm"), "mm", "largest deflection over the tip chord",
        ("maximum tip deflection over the tip chord [mm]", 1.0, "{:.3g}"), sweep=True,
        printed=("tip deflection", "max", 1.0, "mm", "{:.3g}"))
    tip_max_point_m: tuple | None = quantity(("deformation", "tip_max_point_m"), "m",
                                             "where on the tip chord the largest deflection is, (x, r)",
                                             printed=("tip deflection", "at (x, r)", 1e3, "mm", "{:.3g}"))
    tip_min_deflection_mm: float | None = quantity(
        ("deformation", "tip_min_deflection_mm"), "mm", "smallest deflection over the tip chord",
        ("minimum tip deflection over the tip chord [mm]", 1.0, "{:.3g}"), sweep=True,
        printed=("tip deflection", "min", 1.0, "mm", "{:.3g}"))
    tip_min_point_m: tuple | None = quantity(("deformation", "tip_min_point_m"), "m",
                                             "where on the tip chord the smallest deflection is, (x, r)",
                                             printed=("tip deflection", "at (x, r)", 1e3, "mm", "{:.3g}"))
    tip_largest_percent_span: float | None = quantity(
        ("deformation", "tip_largest_percent_span"), "%", "largest |tip deflection| in % of the span",
        ("largest |tip deflection| [% of span]", 1.0, "{:.3g}"), printed=("tip deflection", "largest", 1.0, "% of the span", "{:.3g}"))
    twist_max_deg: float | None = quantity(("deformation", "twist_max_deg"), "deg", "largest elastic twist",
                                           ("maximum elastic twist at 90 % span [deg]", 1.0, "{:.3g}"), sweep=True,
                                           printed=("elastic twist", "max", 1.0, "deg", "{:.3g}"))
    twist_min_deg: float | None = quantity(("deformation", "twist_min_deg"), "deg", "smallest elastic twist",
                                           ("minimum elastic twist at 90 % span [deg]", 1.0, "{:.3g}"), sweep=True,
                                           printed=("elastic twist", "min", 1.0, "deg", "{:.3g}"))
    twist_station_m: float | None = quantity(("deformation", "twist_station_m"), "m", "where the twist is taken, r",
                                             printed=("elastic twist", "at r", 1e3, "mm", "{:.3g}"))
    node_mean_abs_peak_mm: float | None = quantity(
        ("deformation", "node_mean_abs_peak_mm"), "mm", "peak of the mean |W| over the nodes",
        ("peak of mean |W| over the nodes [mm] (paper Sec. 4: about 12)", 1.0, "{:.3g}"),
        printed=("mean |W|", "peak over the nodes", 1.0, "mm", "{:.3g}"))
    forcing_power_mean_W: float | None = quantity(
        ("energy", "forcing_power_mean_W"), "W", "mean power of the forcing into the modes",
        ("energy balance: forcing into the modes [mW]", 1e3, "{:.4g}"),
        printed=("energy balance", "forcing into the modes", 1e3, "mW", "{:.4g}"))
    dissipation_mean_W: float | None = quantity(("energy", "dissipation_mean_W"), "W", "mean structural dissipation",
                                                ("energy balance: dissipated [mW]", 1e3, "{:.4g}"),
                                                printed=("energy balance", "dissipated", 1e3, "mW", "{:.4g}"))
    energy_relative_difference: float | None = quantity(
        ("energy", "relative_difference"), "1", "(forcing - dissipated) / dissipated",
        ("energy balance: (forcing - dissipated) / dissipated [%]", 100.0, "{:.2g}"), sweep=True,
        printed=("energy balance", "(forcing - dissipated) / dissipated", 100.0, "%", "{:+.2g}"))

    @classmethod
    def from_summary(cls, physical: dict | None) -> PhysicalSummary:
        """The quantities of a summary's ``physical`` entry (None for those it lacks).

        Parameters
        ----------
        physical : dict or None
            summary.json's ``physical`` (`Run.physical`).

        Returns
        -------
        PhysicalSummary
        """
        values = {}
        for f in dataclasses.fields(cls):
            x = physical or {}
            for step in f.metadata["path"]:
                if isinstance(step, int):
                    x = x[step] if isinstance(x, list) and len(x) > step else None
                else:
                    x = x.get(step) if isinstance(x, dict) else None
            values[f.name] = _tuples(x)
        return cls(**values)

    def to_summary(self) -> dict:
        """summary.json's ``physical``: each value given at its ``path``, a group (``force``,
        ``lift`` ...) only where it has one; an element of a list is its list's.

        Returns
        -------
        dict
        """
        out: dict = {}
        for f in dataclasses.fields(self):
            value, path = getattr(self, f.name), f.metadata["path"]
            if value is None or isinstance(path[-1], int):
                continue
            group = out
            for step in path[:-1]:
                group = group.setdefault(step, {})
            group[path[-1]] = _lists(value)
        return out

    @classmethod
    def fields(cls, which: str | None = None) -> list[dataclasses.Field]:
        """Every field, or those with ``which`` in their metadata.

        Parameters
        ----------
        which : {None, "sweep", "report", "printed"}
            The sweep table's columns, the report's rows, the printout's quantities; None: all.

        Returns
        -------
        list of dataclasses.Field
            Each with ``metadata``: ``path``, ``unit``, ``text`` and those three.
        """
        return [f for f in dataclasses.fields(cls) if which is None or f.metadata.get(which)]

    def given(self, which: str | None = None) -> dict:
        """The quantities that have a value.

        Parameters
        ----------
        which : {None, "sweep", "report", "printed"}
            As `fields`.

        Returns
        -------
        dict
            ``{name: value}``.
        """
        return {f.name: getattr(self, f.name) for f in self.fields(which) if getattr(self, f.name) is not None}

    def printed(self) -> list[str]:
        """The printout's lines (``flapfsi run``): a line for each of the fields' ``printed`` lines
        with a quantity given, each quantity ``label value unit`` as its field says.

        Returns
        -------
        list of str
        """
        lines: dict[str, list[str]] = {}
        for f in self.fields("printed"):
            line, label, scale, unit, fmt = f.metadata["printed"]
            value = getattr(self, f.name)
            if value is None:
                continue
            text = ("(" + ", ".join(fmt.format(scale * v) for v in value) + ")" if isinstance(value, tuple)
                    else fmt.format(scale * value))
            lines.setdefault(line, []).append(f"{label} {text}" + (f" {unit}" if unit else ""))
        return [f"    {line:<19}{', '.join(items)}" for line, items in lines.items()]


# Its fields documented from their metadata: the unit and text are written once, in the field.
PhysicalSummary.__doc__ += "\n\n    Parameters\n    ----------\n" + "".join(
    f"    {f.name} : {f.type.split(' |')[0]} or None\n"
    f"        {(f.metadata['text'][0].upper() + f.metadata['text'][1:]).replace('|', chr(92) + '|')} "
    f"[{f.metadata['unit']}].\n"
    for f in dataclasses.fields(PhysicalSummary))
