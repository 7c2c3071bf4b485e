"""The scenario's ``[flight]`` table: the vertical and the body's mass (docs/conventions.md)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_BODY_MASS = 1e-9              # kg: a fairyfly is a few micrograms
MAX_BODY_MASS = 100.0      # kg: beyond any flier this tool is for; a unit slip (grams as kg) above
FLIGHT_KEYS = ("up", "body_mass", "body_mass_source")


@dataclass(frozen=True)
class Flight:
    """The scenario's ``[flight]`` table: the vertical ``up`` (unit vector in XYZ) and the insect's
    ``body_mass`` (kg), with where that value comes from."""

    up: np.ndarray | None = None
    body_mass: float | None = None
    body_mass_source: str = ""

    @classmethod
    def from_table(cls, table: dict) -> Flight:
        up = table.get("up")
        if up is not None:           # scaled first: |up| of 1e200 overflows the norm to inf (zero lift)
            up = np.asarray(up, dtype=float)
            up = up / np.abs(up).max()
            up = up / float(np.linalg.norm(up))
        mass = table.get("body_mass")
        return cls(up, None if mass is None else float(mass), str(table.get("body_mass_source", "")))


def flight_problems(table: dict) -> list[tuple[str, str]]:
    """(key, message) for each thing wrong in a ``[flight]`` table."""
    for key in table:
        if key not in FLIGHT_KEYS:
            return [(key, f"unknown key; expected {', '.join(FLIGHT_KEYS)}")]
    up = table.get("up")
    if up is not None:
        ok = (isinstance(up, list) and len(up) == 3
              and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in up))
        if not ok:
            return [("up", f"expected the vertical as three finite numbers in XYZ, e.g. [-1, 0, 0], got {up!r}")]
        if max(abs(c) for c in up) == 0:
            return [("up", "is the zero vector; expected the direction of the vertical in XYZ")]
    mass = table.get("body_mass")
    if mass is not None:
        if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not math.isfinite(mass) or mass <= 0:
            return [("body_mass", f"expected a positive number of kilograms, got {mass!r}")]
        if mass < MIN_BODY_MASS:
            return [("body_mass", f"{mass:g} kg is less than {MIN_BODY_MASS:g} kg, lighter than any insect: the "
                     f"unit is kg (a 2 g hawkmoth is 0.002)")]
        if mass > MAX_BODY_MASS:
            return [("body_mass", f"{mass:g} kg is more than {MAX_BODY_MASS:g} kg: the unit is kg (a 2 g "
                     f"hawkmoth is 0.002)")]
    source = table.get("body_mass_source")
    if source is not None and not isinstance(source, str):
        return [("body_mass_source", f"expected text saying where the mass comes from, got {source!r}")]
    return []
