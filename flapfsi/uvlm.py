"""Distributed aerodynamic loads from an unsteady vortex-lattice method, for the table FMU.

Ptera Software (``pterasoftware``, an unsteady ring vortex-lattice method for flapping wings)
solves the scenario's wing — its planform, thin and flat — in the scenario's kinematics. Its
panel forces (Kutta-Joukowski on each ring's legs plus the unsteady Bernoulli term, which carries
the added mass) are turned into the wing frame and written, one row per panel and instant of the
last wingbeat, as a *distributed* table (docs/tables.md): the table FMU projects each panel's
normal force on the modes at the panel's own centroid (Eq. 16 with the distributed load) and
drives the same structure FMU.

Frames (docs/conventions.md): Ptera's geometry axes (x aft, y along the right wing, z up) are
XYZ, and its wing axes, set by intrinsic x-y'-z'' angles about a rotation point put on the
hinge, are the wing frame xyz: ``R = R_X(alpha) R_y(beta) R_z(gamma)`` exactly (tested on
panel centroids). Each angle moves as ``base + amp f(2 pi t / T)`` with Ptera's custom spacing
function ``f``: ``base`` the angle at t = 0, ``amp`` half its range over the wingbeat and ``f`` the
scenario's own angle history, so any periodic kinematics (Fourier series with means and
harmonics, or a measured table) is followed exactly.

Hover: Ptera needs a free stream. It gets the smallest one the settings name, as an advance ratio
``J = V / (2 Phi f R)`` (``Phi = 2 alpha0``, ``R`` the tip radius, as forward flight), blowing
along the stroke-plane normal X in the direction the wing drives the air (opposite to the mean
aerodynamic force along X from the BET): a slow climb, the nearest case to hover that keeps the
wake moving away. The table's header says so. Forward flight: the free stream is ``-U``.

Periodicity: the solver runs ``wingbeats`` wingbeats; the modal forces' harmonics at w and 3w of
the last wingbeat are compared with those of the one before, and their largest change, relative
to each mode's largest harmonic, is reported against ``tolerance`` (not periodic: a warning in
the header, and the command exits 1 unless asked to keep it).
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from flapfsi.fmus.aero_models import AeroCoefficients, BetModel, spanwise_force_centre
from flapfsi.fmus.kinematics import rotation
from flapfsi.fmus.wing import WingModel
from flapfsi.orchestrator.harmonics import as_complex, harmonics

CACHE_FORMAT = 2            # bump when the table a case gives changes
SECONDS_PER_INTERACTION = 50e-9     # fitted to docs/benchmarks.md's solves (40 to 57 ns over 7 cases)
MAX_SECONDS = 2 * 3600              # longer solves are refused unless asked for (--allow-long)


class UvlmError(ValueError):
    """A scenario or setting the UVLM table cannot be made from, with what to change."""


@dataclass(frozen=True)
class UvlmSettings:
    """The solver's settings (``flapfsi table from-uvlm`` options)."""

    chordwise: int = 6              # panels along the chord
    spanwise: int = 16              # panels along the span (one per planform strip of equal width)
    wingbeats: int = 5              # wingbeats solved; the last is the table
    steps_per_wingbeat: int = 40    # time steps per wingbeat
    advance_ratio: float = 0.05     # hover only: the free stream Ptera needs, J = V / (2 Phi f R)
    wake_wingbeats: int = 2         # wake kept behind the wing, in wingbeats (0: all of it)
    free_wake: bool = True          # False: Ptera's prescribed wake (convected by the free stream only)
    tolerance: float = 0.03         # periodicity of the last wingbeat against the one before

    LIMITS = {"chordwise": (1, 40), "spanwise": (2, 200), "wingbeats": (2, 60),
              "steps_per_wingbeat": (12, 400), "advance_ratio": (0.005, 2.0), "wake_wingbeats": (0, 60),
              "tolerance": (1e-6, 1.0)}

    def estimated_seconds(self) -> float:
        """The solve's time on the 2-core machine of docs/benchmarks.md: each step costs about
        SECONDS_PER_INTERACTION per pair of vortex rings (bound and wake, free wake: every ring
        moves every other), the wake growing by a spanwise row per step up to what is kept."""
        bound, steps = self.chordwise * self.spanwise, self.wingbeats * self.steps_per_wingbeat
        kept = steps if self.wake_wingbeats == 0 else self.wake_wingbeats * self.steps_per_wingbeat
        k = np.arange(steps, dtype=float)
        rings = bound + self.spanwise * np.minimum(k, kept)
        return float(SECONDS_PER_INTERACTION * np.sum(rings * rings)) + 1.0

    def check(self) -> UvlmSettings:
        for name, (lo, hi) in self.LIMITS.items():
            value = getattr(self, name)
            integer = isinstance(lo, int) and not isinstance(value, bool)
            if integer and (not isinstance(value, int) or isinstance(value, bool)):
                raise UvlmError(f"{name} = {value!r}: expected a whole number from {lo} to {hi}")
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
                raise UvlmError(f"{name} = {value!r}: expected {lo} .. {hi}" + _WHY.get(name, ""))
        return self


_WHY = {"steps_per_wingbeat": " (fewer steps cannot follow a stroke; Ptera's wake rings would be longer than "
                              "the chord)",
        "advance_ratio": " (hover needs a small free stream for the wake to leave the wing; 0 cannot run)",
        "chordwise": " (one panel is a lumped vortex at quarter chord; more than 40 costs hours)",
        "spanwise": " (at least two panels; the cost grows with the square of the panel count)"}


@dataclass(frozen=True)
class UvlmCase:
    """What the UVLM takes from a scenario: the wing, the flap frequency, the air density, the
    kinematics (flapfsi.fmus.kinematics: Fourier or table) and the hinge velocity ``U`` (XYZ)."""

    wing: WingModel
    wing_digest: str
    f: float
    rho: float
    kinematics: object
    U: tuple = (0.0, 0.0, 0.0)
    source: str = ""

    @property
    def period(self) -> float:
        return 1.0 / self.f

    @property
    def hover(self) -> bool:
        return not any(self.U)

    def angle_history(self, samples: int = 512) -> np.ndarray:
        """(samples, 3): roll, pitch and yaw over one wingbeat from t = 0."""
        return np.array([self.kinematics.angles(i * self.period / samples)[0] for i in range(samples)])

    def identity(self, settings: UvlmSettings, version: str) -> str:
        """Everything the table depends on, as a digest (the cache key)."""
        motion = hashlib.sha256(np.round(self.angle_history(256), 12).tobytes()).hexdigest()
        text = json.dumps({"wing": self.wing_digest, "f": self.f, "rho": self.rho, "motion": motion,
                           "U": self.U, "settings": asdict(settings), "pterasoftware": version,
                           "format": CACHE_FORMAT}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]


def case_from_scenario(sc) -> UvlmCase:
    """The UVLM case of a one-way BET scenario (its wing, kinematics, density and flight speed)."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.studies.reference import NotOneWayScenario, one_way_model
    try:
        m = one_way_model(sc)
    except NotOneWayScenario as exc:
        raise UvlmError(f"{exc}: the UVLM takes its wing, kinematics and air from a scenario with the "
                        f"built-in kinematics, bet and structure FMUs (like scenarios/hover.toml)") from None
    if float(m.kinematics.f) <= 0:
        raise UvlmError(f"{sc.file}: kinematics.f = {m.kinematics.f!r} Hz: the flap frequency must be positive")
    path = FlapFsiLibrary.wing_path(sc.library_table, sc.file.parent)
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    U = tuple(float(u) for u in (m.U if m.U is not None else (0.0, 0.0, 0.0)))
    return UvlmCase(wing=m.wing, wing_digest=digest, f=float(m.kinematics.f), rho=float(m.aero.coef.rho),
                    kinematics=m.kinematics, U=U, source=str(sc.file))


def free_stream(case: UvlmCase, settings: UvlmSettings) -> tuple[np.ndarray, str]:
    """The air's velocity relative to the hinge (XYZ) the UVLM runs in, and what it stands for."""
    if case.rho <= 0:
        raise UvlmError(f"rho = {case.rho!r} kg/m3: a vacuum has no air loads to compute")
    if not case.hover:
        return -np.asarray(case.U, dtype=float), "forward flight: the free stream is -U"
    roll = case.angle_history()[:, 0]
    stroke = float(roll.max() - roll.min())             # Phi, peak to peak (2 alpha0 for one sine)
    tip_speed = 2.0 * stroke * case.f * case.wing.y_tip
    if tip_speed <= 0:
        raise UvlmError("hover without a roll stroke: no stroke to scale the free stream by")
    V = settings.advance_ratio * tip_speed
    direction = -math.copysign(1.0, _mean_force_X(case))
    return np.array([direction * V, 0.0, 0.0]), (
        f"hover approximated: Ptera Software needs a free stream; {V:.4g} m/s (advance ratio "
        f"{settings.advance_ratio:g}) along {'+' if direction > 0 else '-'}X, the stroke-plane normal, in the "
        f"direction the wing drives the air (a slow climb)")


def _mean_force_X(case: UvlmCase) -> float:
    """The wingbeat-mean aerodynamic force along X by the BET (its sign says where hover's wake goes)."""
    k = case.kinematics
    model = BetModel(case.wing, AeroCoefficients(rho=case.rho), 20)
    total = 0.0
    for t in np.arange(100) / (100 * case.f):
        angles, Om, dOm = k.state(t)
        loads = model.strip_loads(Om, dOm)
        total += (rotation(angles) @ np.array([0.0, 0.0, float(loads.dF_N.sum())]))[0]
    return total


@dataclass
class UvlmLoads:
    """The panels of the last two wingbeats: centroids ``x``, ``y`` in the wing frame (panels,;
    chordwise rows of ``spanwise`` panels), normal forces ``F_N`` (instants, panels) at
    ``fractions`` of a wingbeat (0 .. 2); ``info`` what the run was."""

    fractions: np.ndarray
    x: np.ndarray
    y: np.ndarray
    F_N: np.ndarray
    spanwise: int
    info: dict = field(default_factory=dict)


def solve(case: UvlmCase, settings: UvlmSettings) -> UvlmLoads:
    """Run Ptera Software's unsteady ring VLM on the case; the panel loads of the last two wingbeats."""
    import importlib.metadata

    import pterasoftware as ps
    settings.check()
    S, W = settings.steps_per_wingbeat, settings.wingbeats
    air, note = free_stream(case, settings)
    V = float(np.linalg.norm(air))
    alpha = math.degrees(math.atan2(air[2], air[0]))
    beta = -math.degrees(math.asin(max(-1.0, min(1.0, air[1] / V))))
    plane = _airplane(ps, case.wing, settings, np.degrees(_base_and_amplitude(case)[0]))
    movement = _movement(ps, plane, case, settings, V, alpha, beta)
    problem = ps.problems.UnsteadyProblem(movement=movement, only_final_results=False)
    solver = ps.unsteady_ring_vortex_lattice_method.UnsteadyRingVortexLatticeMethodSolver(unsteady_problem=problem)
    t0 = time.perf_counter()
    solver.run(prescribed_wake=not settings.free_wake, calculate_streamlines=False, show_progress=False)
    wall = time.perf_counter() - t0
    steps = solver.steady_problems
    first = (W - 2) * S
    x, y, F = None, None, []
    k = case.kinematics
    for i in range(first, W * S):
        R = rotation(k.angles(i * case.period / S)[0])
        panels = steps[i].airplanes[0].wings[0].panels.ravel()
        forces = np.array([p.forces_GP1 for p in panels])
        F.append(forces @ R[:, 2])                       # the wing-normal component
        if x is None:
            centroids = np.array([(p.Frpp_GP1_CgP1 + p.Flpp_GP1_CgP1 + p.Blpp_GP1_CgP1 + p.Brpp_GP1_CgP1) / 4
                                  for p in panels]) @ R   # R^T applied to each row: the wing frame
            x, y = centroids[:, 0], centroids[:, 1]
    info = {"solver": "Ptera Software UnsteadyRingVortexLatticeMethodSolver",
            "pterasoftware": importlib.metadata.version("pterasoftware"),
            "panels": f"{settings.chordwise} chordwise x {settings.spanwise} spanwise, uniform, flat plate",
            "settings": asdict(settings), "free_stream_m_s": air.tolist(), "free_stream": note,
            "solve_s": wall}
    return UvlmLoads(fractions=np.arange(2 * S) / S, x=x, y=y, F_N=np.array(F), spanwise=settings.spanwise, info=info)


def _airplane(ps, wing: WingModel, settings: UvlmSettings, angles_deg=(0.0, 0.0, 0.0)):
    """The planform as a flat Ptera wing: one cross section per strip edge, its leading edge at
    ``(x_LE, y)`` of the wing frame (the hinge at the origin), turned by ``angles_deg`` (the
    movement's base angles)."""
    y = np.linspace(wing.y_root, wing.y_tip, settings.spanwise + 1)
    x_le, chord = wing.x_le(y), wing.x_te(y) - wing.x_le(y)
    if np.any(chord <= 0):
        j = int(np.argmax(chord <= 0))
        raise UvlmError(f"the wing's chord is {chord[j]:.3g} m at y = {y[j]:.4g} m: Ptera Software needs a positive "
                        f"chord at every cross section")
    sections = []
    for j in range(y.size):
        last = j == y.size - 1
        sections.append(ps.geometry.wing_cross_section.WingCrossSection(
            airfoil=ps.geometry.airfoil.Airfoil(name="naca0012"),   # its camber line is flat: a thin plate
            num_spanwise_panels=None if last else 1, chord=float(chord[j]),
            Lp_Wcsp_Lpp=(0.0, 0.0, 0.0) if j == 0 else (float(x_le[j] - x_le[j - 1]), float(y[j] - y[j - 1]), 0.0),
            spanwise_spacing=None if last else "uniform"))
    plane_wing = ps.geometry.wing.Wing(wing_cross_sections=sections, name=wing.name or "wing",
                                       Ler_Gs_Cgs=(float(x_le[0]), float(y[0]), 0.0),
                                       angles_Gs_to_Wn_ixyz=tuple(float(a) for a in angles_deg), symmetric=False,
                                       num_chordwise_panels=settings.chordwise, chordwise_spacing="uniform")
    return ps.geometry.airplane.Airplane(wings=[plane_wing], name="flapfsi")


def _movement(ps, plane, case: UvlmCase, settings: UvlmSettings, V: float, alpha: float, beta: float):
    base = plane.wings[0]
    T = case.period
    amps, spacings = [], []
    for j, (eta0, amp) in enumerate(zip(*_base_and_amplitude(case))):
        amps.append(math.degrees(amp))
        spacings.append(_spacing(case, j, eta0, amp) if amp else "sine")
    wing_movement = ps.movements.wing_movement.WingMovement(
        base_wing=base,
        wing_cross_section_movements=[ps.movements.wing_cross_section_movement.WingCrossSectionMovement(
            base_wing_cross_section=s) for s in base.wing_cross_sections],
        ampAngles_Gs_to_Wn_ixyz=tuple(amps),
        periodAngles_Gs_to_Wn_ixyz=tuple(T if a else 0.0 for a in amps),
        spacingAngles_Gs_to_Wn_ixyz=tuple(spacings),
        phaseAngles_Gs_to_Wn_ixyz=(0.0, 0.0, 0.0),
        rotationPointOffset_Gs_Ler=(-float(case.wing.x_le(np.array([case.wing.y_root]))[0]),
                                    -float(case.wing.y_root), 0.0))
    airplane_movement = ps.movements.airplane_movement.AirplaneMovement(base_airplane=plane,
                                                                        wing_movements=[wing_movement])
    op = ps.operating_point.OperatingPoint(rho=max(case.rho, 1e-9), vCg__E=V, alpha=alpha, beta=beta)
    kwargs = {}
    if settings.wake_wingbeats:
        kwargs["max_wake_rows"] = settings.wake_wingbeats * settings.steps_per_wingbeat
    return ps.movements.movement.Movement(
        airplane_movements=[airplane_movement],
        operating_point_movement=ps.movements.operating_point_movement.OperatingPointMovement(base_operating_point=op),
        delta_time=T / settings.steps_per_wingbeat, num_steps=settings.wingbeats * settings.steps_per_wingbeat,
        **kwargs)


def _base_and_amplitude(case: UvlmCase) -> tuple[np.ndarray, np.ndarray]:
    """Per angle, its value at t = 0 and half its range over the wingbeat (radians); a range
    below 1e-12 rad is a fixed angle."""
    history = case.angle_history()
    amp = 0.5 * (history.max(axis=0) - history.min(axis=0))
    return history[0], np.where(amp > 1e-12, amp, 0.0)


def _spacing(case: UvlmCase, j: int, eta0: float, amp: float):
    """Ptera's custom spacing for angle ``j``: ``(eta(t) - eta(0)) / amp`` at ``x = 2 pi t / T``
    (0 at the start and after a period, half-range 1, as Ptera requires)."""
    k, T = case.kinematics, case.period

    def spacing(x: float) -> float:
        return float((k.angles(x / (2.0 * math.pi) * T)[0][j] - eta0) / amp)
    return spacing


def periodicity(loads: UvlmLoads, wing: WingModel) -> float:
    """Largest change of a mode's harmonics at w and 3w from the wingbeat before the last to the
    last, relative to that mode's largest harmonic (each wingbeat's samples closed periodically)."""
    Q = wing.modal_forces_at(loads.x, loads.y, loads.F_N)       # Eq. 16, (instants, modes)
    S = loads.F_N.shape[0] // 2
    t = np.arange(S + 1) / S
    worst = 0.0
    for k in range(Q.shape[1]):
        before, last = (as_complex(harmonics(t, np.r_[q, q[:1]], 1.0, (1, 3))) for q in (Q[:S, k], Q[S:, k]))
        scale = max(abs(last[1]), abs(last[3]), 1e-300)
        worst = max(worst, max(abs(before[n] - last[n]) for n in (1, 3)) / scale)
    return worst


def force_centre(loads: UvlmLoads) -> float:
    """The spanwise force centre ``r_F`` of the last wingbeat's spanwise load (panels summed
    along the chord), by the BET's definition (flapfsi.fmus.aero_models.spanwise_force_centre)."""
    return spanwise_force_centre(*spanwise_load(loads))


def spanwise_load(loads: UvlmLoads) -> tuple[np.ndarray, np.ndarray]:
    """``(r, dF_N)``: the spanwise columns' radii (n,) and their normal force per instant of the
    last wingbeat (instants, n)."""
    S = loads.F_N.shape[0] // 2
    n = loads.spanwise
    return loads.y.reshape(-1, n).mean(axis=0), loads.F_N[S:].reshape(S, -1, n).sum(axis=1)
