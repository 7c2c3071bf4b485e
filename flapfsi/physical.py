"""What the wing does, in the units researchers measure (docs/conventions.md, "Physical results").

From the last wingbeat of a run's recorded outputs: the aerodynamic force in XYZ (``F = R F_w``) and
its lift, the weight it supports, the aerodynamic and inertial power, the tip deflection and the
elastic twist, and the closure of the modes' energy balance. ``PhysicalResults`` is a summary
section of the master (``Master(sc, sections=[...])``): summary.json gets a ``physical`` entry.

The formulas are those of ``flapfsi.fmus`` (``rotation``, ``inertial_power``, ``elastic_twist``,
``modal_energies``, ``WingModel.modes_at``); this module only picks the columns and the last
wingbeat, and names the results.
"""
from __future__ import annotations

import math

import numpy as np

from flapfsi.flight import Flight
from flapfsi.fmus.kinematics import rotation
from flapfsi.fmus.modal import ModalParameters, modal_energies
from flapfsi.fmus.wing import DEFAULT_PROBE_SPAN, WingModel, elastic_twist, inertial_power
from flapfsi.orchestrator.harmonics import harmonics
from flapfsi.quantities import PhysicalSummary
from flapfsi.system import ROLE_NAMES, roles_of, scenario_wing, structure_of

GRAVITY = 9.81             # m/s^2, the convention's g
def instance_roles(sc) -> dict[str, str | None]:
    """Which instance drives the wing, loads it and carries its structure, as declared
    (flapfsi.system.roles_of); None for a role the scenario lacks."""
    roles = roles_of(sc)
    aero = roles.get("aero")
    if aero is not None and not {"F_w", "M_w", "P_aero"} <= set(sc.fmus[aero].names("output")):
        roles.pop("aero")         # an aerodynamic FMU that gives no wing loads (a modal table): none to report
    return {role: roles.get(role) for role in ROLE_NAMES}


def _modal_force_columns(sc, structure: str, n: int) -> list[str]:
    """The columns of the aerodynamic modal force at the sampled instants: the ``Q`` output of the
    instance that feeds the structure's ``Q`` (the structure may be fed its step mean ``Q_mean``,
    half a step behind the sample: the balance would close only to 14 % at 100 steps a
    wingbeat, against 0.4 %), or whatever is connected if that instance has no ``Q``."""
    for c in sc.connections:
        if c.target == structure and c.target_vars[0].name.split("[")[0] == "Q":
            if sc.fmus[c.source].lookup("Q") is not None and len(sc.fmus[c.source].lookup("Q")) == n:
                return [f"{c.source}.Q[{i}]" for i in range(1, n + 1)]
            return [f"{c.source}.{v.name}" for v in c.source_vars]
    return []


TIP_POINTS = 11        # points along a tip chord that is not a row of nodes, leading to trailing edge


class Deformation:
    """The deflection ``W`` (Eq. 7) along the tip chord (the outermost station's nodes from the
    leading to the trailing edge, or ``TIP_POINTS`` points there) and the elastic twist at 90 % of the span (the
    default probes' station), from the modal coordinates."""

    def __init__(self, wing: WingModel):
        y_tip = wing.y_tip
        row = np.flatnonzero(np.abs(wing.y - wing.y.max()) <= 1e-9 * wing.span)
        if row.size >= 2 and abs(wing.y.max() - y_tip) <= 1e-9 * wing.span:     # the outermost row of nodes
            x = np.sort(wing.x[row])
        else:                                                # else points along the chord, interpolated
            x = np.linspace(float(wing.x_le(y_tip)), float(wing.x_te(y_tip)), TIP_POINTS)
        self.tip_chord = np.column_stack([x, np.full(x.size, y_tip)])      # (x, y) [m]
        y = wing.y_root + DEFAULT_PROBE_SPAN * wing.span
        self.twist_station = y
        self.chord = float(wing.chord(y))
        self._phi_tip = wing.modes_at(x, np.full(x.size, y_tip))
        self._phi_twist = wing.modes_at([float(wing.x_le(y)), float(wing.x_te(y))], [y, y])
        self._phi_nodes = wing.phi

    def __call__(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(deflection along the tip chord [m], (instants, points); elastic twist [rad]) per
        row of ``q``."""
        q = np.atleast_2d(q)
        edges = q @ self._phi_twist.T                 # LE, TE at the twist station
        return q @ self._phi_tip.T, elastic_twist(edges[:, 0], edges[:, 1], self.chord)

    def node_mean_abs(self, q) -> np.ndarray:
        """The mean of |W| over the wing's nodes, per row of ``q``: the paper's "average"
        displacement (Sec. 4: about 1.2 cm at its maximum, for its hover case)."""
        return np.abs(np.atleast_2d(q) @ self._phi_nodes.T).mean(axis=1)


class PhysicalResults:
    """A summary section (orchestrator.master.SummarySection) of a wing scenario."""

    name = "physical"

    def __init__(self, sc, wing: WingModel, flight: Flight | None = None):
        self.sc, self.wing, self.flight = sc, wing, flight if flight is not None else Flight()
        self.period = sc.period
        self.roles = roles = instance_roles(sc)
        k, a, s = roles["kinematics"], roles["aero"], roles["structure"]
        n = wing.n_modes
        self.angles = [f"{k}.{x}" for x in ("alpha", "beta", "gamma")] if k else []
        self.Omega = [f"{k}.Omega[{i}]" for i in (1, 2, 3)] if k else []
        self.dOmega = [f"{k}.dOmega[{i}]" for i in (1, 2, 3)] if k else []
        self.F_w = [f"{a}.F_w[{i}]" for i in (1, 2, 3)] if a else []
        self.P_aero = [f"{a}.P_aero"] if a else []
        self.q = [f"{s}.q[{i}]" for i in range(1, n + 1)] if s else []
        self.dq = [f"{s}.dq[{i}]" for i in range(1, n + 1)] if s else []
        self.Q_inertial = [f"{s}.Q_inertial[{i}]" for i in range(1, n + 1)] if s else []
        self.Q = _modal_force_columns(sc, s, n) if s else []
        self.columns = (self.angles + self.Omega + self.dOmega + self.F_w + self.P_aero + self.q + self.dq
                        + self.Q_inertial + self.Q)
        self.deformation = Deformation(wing)
        structure = structure_of(sc, {"structure": s} if s else {}, wing)
        self.modal = ModalParameters.from_wing(wing, f_n=None if structure is None else structure.f_n.tolist(),
                                               zeta=None if structure is None else structure.zeta.tolist())

    def _mean(self, t, x) -> float:
        return harmonics(t, x, self.period, ())["mean"]

    def series(self, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Per instant, what the recorded ``values`` (column -> array) allow: ``F`` (n, 3) in XYZ,
        ``lift`` and ``horizontal`` (|F - lift up|) with ``up``, ``P_aero``, ``P_inertial``,
        ``tip_chord`` deflection [m] along the tip chord (instants, points), ``tip`` at its point
        that deflects most, ``twist`` [rad]; SI units."""
        def have(cols):
            return bool(cols) and all(c in values for c in cols)

        def stack(cols):
            return np.column_stack([values[c] for c in cols])
        out = {}
        if have(self.angles) and have(self.F_w):
            out["F"] = F = np.array([rotation(a) @ f for a, f in zip(stack(self.angles), stack(self.F_w))])
            if self.flight.up is not None:
                out["lift"] = lift = F @ self.flight.up
                out["horizontal"] = np.linalg.norm(F - np.outer(lift, self.flight.up), axis=1)
        if have(self.P_aero):
            out["P_aero"] = values[self.P_aero[0]]
        if have(self.Omega) and have(self.dOmega):
            out["P_inertial"] = inertial_power(self.wing.inertia_tensor, stack(self.Omega), stack(self.dOmega))
        if have(self.q):
            out["tip_chord"], out["twist"] = self.deformation(stack(self.q))
            # the tip chord's point that deflects most over these instants
            out["tip"] = out["tip_chord"][:, int(np.argmax(np.abs(out["tip_chord"]).max(axis=0)))]
            out["node_mean_abs"] = self.deformation.node_mean_abs(stack(self.q))
        if have(self.q) and have(self.dq) and have(self.Q_inertial) and have(self.Q) and have(self.Omega):
            q, dq, Om = stack(self.q), stack(self.dq), stack(self.Omega)
            softening = (Om[:, 0] ** 2 + Om[:, 1] ** 2)[:, None] * q
            out["forcing_power"] = np.sum((stack(self.Q) + stack(self.Q_inertial) + softening) * dq, axis=1)
            out["dissipation"] = modal_energies(self.modal, q, dq)[2]
        return out

    def __call__(self, t: np.ndarray, values: dict[str, np.ndarray]) -> dict:
        """summary.json's ``physical``: the quantities of flapfsi.quantities.PhysicalSummary the
        recorded ``values`` over the last wingbeat ``t`` allow."""
        return self.quantities(t, values).to_summary()

    def quantities(self, t: np.ndarray, values: dict[str, np.ndarray]) -> PhysicalSummary:
        """The physical results over the last wingbeat ``t``, typed (None where not recorded)."""
        x = self.series(values)
        mean = self._mean
        q = {"window_s": (float(t[0]), float(t[-1])), "instances": self.roles}
        if "F" in x:
            F = x["F"]
            means = [mean(t, F[:, j]) for j in range(3)]
            q.update(force_mean_N=tuple(means), force_mean_X_N=means[0], force_mean_Y_N=means[1],
                     force_mean_Z_N=means[2], force_max_N=tuple(float(F[:, j].max()) for j in range(3)),
                     force_min_N=tuple(float(F[:, j].min()) for j in range(3)),
                     force_magnitude_of_mean_N=float(np.linalg.norm(means)),
                     force_peak_magnitude_N=float(np.linalg.norm(F, axis=1).max()), force_frame="XYZ, one wing")
        if "lift" in x:
            lift = x["lift"]
            q.update(lift_up=tuple(self.flight.up.tolist()), lift_mean_N=mean(t, lift), lift_max_N=float(lift.max()),
                     lift_min_N=float(lift.min()), lift_mean_horizontal_N=float(np.linalg.norm(
                         [mean(t, F[:, j] - lift * self.flight.up[j]) for j in range(3)])))
            if self.flight.body_mass is not None:
                weight = self.flight.body_mass * GRAVITY
                q.update(body_mass_kg=self.flight.body_mass, weight_N=weight,
                         body_mass_source=self.flight.body_mass_source, weight_support=2.0 * q["lift_mean_N"] / weight)
        if "P_aero" in x:
            q.update(aero_power_mean_W=mean(t, x["P_aero"]), aero_power_max_W=float(x["P_aero"].max()),
                     aero_power_min_W=float(x["P_aero"].min()))
            if self.flight.body_mass is not None:
                q["aero_specific_power_W_per_kg"] = 2.0 * q["aero_power_mean_W"] / self.flight.body_mass
        if "P_inertial" in x:
            P_in = x["P_inertial"]
            q.update(inertial_power_mean_W=mean(t, P_in), inertial_power_max_W=float(P_in.max()),
                     inertial_power_min_W=float(P_in.min()), inertial_positive_power_mean_W=mean(t, np.maximum(P_in, 0.0)))
        if "P_aero" in x or "P_inertial" in x:
            q["power_wings"] = "one wing; the specific power counts two"
        if "tip" in x:
            d, W, twist = self.deformation, x["tip_chord"], x["twist"]
            at_max, at_min = np.unravel_index(np.argmax(W), W.shape)[1], np.unravel_index(np.argmin(W), W.shape)[1]
            q.update(tip_chord_m=(tuple(float(v) for v in d.tip_chord[0]), tuple(float(v) for v in d.tip_chord[-1])),
                     tip_max_deflection_mm=1e3 * float(W.max()), tip_min_deflection_mm=1e3 * float(W.min()),
                     tip_max_point_m=tuple(float(v) for v in d.tip_chord[at_max]),
                     tip_min_point_m=tuple(float(v) for v in d.tip_chord[at_min]),
                     tip_largest_percent_span=100.0 * float(np.abs(W).max()) / self.wing.span,
                     twist_station_m=d.twist_station, twist_max_deg=math.degrees(float(twist.max())),
                     twist_min_deg=math.degrees(float(twist.min())),
                     node_mean_abs_peak_mm=1e3 * float(x["node_mean_abs"].max()))
        if "forcing_power" in x:
            # Eq. 18 over a periodic wingbeat: the mean power of the forcing into the modes equals
            # the mean structural dissipation
            a, b = mean(t, x["forcing_power"]), mean(t, x["dissipation"])
            # signed: (forcing - dissipated) / dissipated, negative when less goes in than is dissipated
            q.update(forcing_power_mean_W=a, dissipation_mean_W=b, energy_relative_difference=(a - b) / max(abs(b), 1e-300))
        return PhysicalSummary(**q)


def for_scenario(sc, flight: Flight | None = None) -> PhysicalResults | None:
    """The physical results of a scenario of flapfsi's wing FMUs, or None when it has neither a
    wing structure nor wing loads. The wing is the one the structure (or load) FMU carries, else
    the scenario's [wing]; ``flight`` defaults to its [flight] table."""
    roles = instance_roles(sc)
    if roles["structure"] is None and roles["aero"] is None:
        return None
    wing = scenario_wing(sc)
    flight = flight if flight is not None else Flight.from_table(sc.sections.get("flight", {}))
    return PhysicalResults(sc, wing, flight)
