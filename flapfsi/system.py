"""The model of a scenario's system, built once: what each instance is, the wing, the kinematics,
the aerodynamic model, the structure, the flight data and the time grid.

It is the one place that reads roles and parameters out of a scenario: every role is declared,
by the FMU library (``fmus.build.ROLES``: the built-in FMUs) or by the scenario
(``[fmus.<instance>] role = "aero"`` for an FMU of another origin), never guessed from names.
Studies (direct solution, reference, harmonic balance, Floquet, tables, UVLM), physical results
and figures take a ``SystemModel`` (``Scenario.system``), not the FMUs' parameter lists.
"""
from __future__ import annotations

import io

import numpy as np

from flapfsi.flight import Flight
from flapfsi.fmus.aero_registry import aero_model
from flapfsi.fmus.build import role_of_model
from flapfsi.fmus.kinematics import FourierKinematics, default_parameters, kinematics_table
from flapfsi.fmus.wing import WingModel
from flapfsi.library import ROLE_NAMES
from flapfsi.orchestrator.scenario import Scenario, parameter_values
from flapfsi.studies.model import Structure, SystemModel


class SystemModelError(ValueError):
    """A scenario whose system cannot be modelled (a role given twice, a role unknown)."""


def declared_role(sc: Scenario, inst: str):
    """``(role, aero model)`` of an instance: the scenario's ``role``, else the FMU library's; None
    for an instance with neither."""
    said = (sc.source.get("fmus", {}).get(inst) or {}).get("role")
    built = role_of_model(sc.fmus[inst].model_description.modelName)
    if said is not None:
        if said not in ROLE_NAMES:
            raise SystemModelError(f"{sc.file}: [fmus.{inst}] role: {said!r}; expected one of {', '.join(ROLE_NAMES)}")
        return said, built.aero_model if built is not None and built.role == said else None
    return (built.role, built.aero_model) if built is not None else (None, None)


def roles_of(sc: Scenario) -> dict[str, str]:
    """Role -> instance, each role at most once."""
    roles = {}
    for inst in sc.fmus:
        role, _ = declared_role(sc, inst)
        if role is None:
            continue
        if role in roles:
            raise SystemModelError(f"{sc.file}: two {role} instances ({roles[role]}, {inst}); give one of them "
                              f"another role in [fmus.<instance>] role")
        roles[role] = inst
    return roles


def _vector(values: dict, name: str, n: int) -> np.ndarray:
    return np.array([values[f"{name}[{k + 1}]"] for k in range(n)], dtype=float)


def carried_wing(sc, inst: str) -> WingModel | None:
    """The wing an instance's FMU carries (its resources/wing.npz: what the run used), or None.
    Kept by the digest of those bytes (flapfsi.orchestrator.filecache.KNOWN): a sweep's cases run
    the same FMU files unpacked anew, and reading the wing and building its thin-plate spline cost
    each case about 11 ms."""
    import hashlib

    from flapfsi.library import fmu_wing_bytes, fmu_wing_digest
    from flapfsi.orchestrator.filecache import KNOWN
    try:
        key = fmu_wing_digest(sc.fmu_files[inst])
    except OSError:                # no FMU file there (any more): no carried wing, as unreadable ones
        return None
    if key is None:
        return None
    wing = KNOWN.get("carried wing", key)
    if wing is None:
        data = fmu_wing_bytes(sc.fmu_files[inst])
        if data is None:           # replaced since its digest was taken
            return None
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            wing = WingModel.from_arrays({k: npz[k] for k in npz.files}, origin=f"{sc.fmu_files[inst]}:resources/wing.npz")
        # kept by the digest of what was read: the file may be new since its digest was taken
        KNOWN.put("carried wing", hashlib.sha256(data).hexdigest(), wing, limit=16)
    return wing


def scenario_wing(sc: Scenario, roles: dict[str, str] | None = None) -> WingModel | None:
    """The wing of a scenario: the one its structure (else its aerodynamic) FMU carries, what the
    run uses; else its [wing] (the library checked that every FMU carrying a wing carries that
    one); None without either. Read once while its file is unchanged."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.filecache import KNOWN
    roles = roles_of(sc) if roles is None else roles
    carried = next((w for w in (carried_wing(sc, roles[r]) for r in ("structure", "aero") if roles.get(r)) if w), None)
    if carried is not None:
        return carried
    path = FlapFsiLibrary.wing_path(sc.library_table, sc.file.parent)
    return KNOWN.of_file("wing read", path, WingModel.load) if path.is_file() else None


def structure_of(sc: Scenario, roles: dict[str, str], wing: WingModel | None) -> Structure | None:
    """The structure FMU's modal parameters as the run gives them (None without one or a wing, or
    for a structure FMU that has not all of them)."""
    if "structure" not in roles or wing is None:
        return None
    s, n = parameter_values(sc, roles["structure"]), wing.n_modes
    if not all(f"{name}[{n}]" in s for name in ("f_n", "zeta", "q0", "dq0")):
        return None
    return Structure(*(_vector(s, name, n) for name in ("f_n", "zeta", "q0", "dq0")))


def system_model(sc: Scenario, wing: WingModel | None = None) -> SystemModel:
    """The scenario's ``SystemModel``; ``wing``: the one to use (default ``scenario_wing``)."""
    roles = roles_of(sc)
    wing = wing if wing is not None else scenario_wing(sc, roles)
    kinematics, U = None, np.zeros(3)
    if "kinematics" in roles:
        k = parameter_values(sc, roles["kinematics"])
        if k.get("table"):
            kinematics = kinematics_table(k["table"], k["f"])
        elif all(p in k for p in ("f",)):
            kinematics = FourierKinematics({p: k[p] for p in default_parameters() if p in k})
        U = _vector(k, "U", 3) if "U[1]" in k else np.zeros(3)
    aero, kind, two_way = None, None, False
    if "aero" in roles:
        values = parameter_values(sc, roles["aero"])
        _, kind = declared_role(sc, roles["aero"])
        if kind is not None and wing is not None:
            aero = aero_model(kind, wing, values)
        two_way = bool(values.get("two_way", False))
    structure = structure_of(sc, roles, wing)
    return SystemModel(roles=roles, wing=wing, kinematics=kinematics, aero=aero, structure=structure,
                       flight=Flight.from_table(sc.sections.get("flight", {})), time=sc.time, two_way=two_way,
                       U=U)
