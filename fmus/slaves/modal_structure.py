"""Modal structure FMU: Eq. 18 with modal damping, integrated inside the FMU."""
from __future__ import annotations

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from ..modal import MAX_SUBSTEPS, SAMPLES_PER_PERIOD, ModalIntegrator, ModalParameters
from ..wing import F_N_RANGE, ZETA_RANGE
from ._base import FlapFsiSlave, all_finite, require, require_finite

DEFLECTION_LIMIT = 1000.0   # spans: an elastic deflection no linear plate model describes (hover: 0.7 span)


class ModalStructure(FlapFsiSlave):
    description = ("Modal response of a flapping wing, Eq. 18: centrifugal softening, Euler and "
                   "centrifugal forcing, aerodynamic modal forces, modal damping")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)
    # Hidden state: the integrator's time, response and last input samples.
    STATE = FlapFsiSlave.STATE | {
        "integrator.t": "f8?", "integrator.q": "f8[]?", "integrator.dq": "f8[]?", "integrator.ddq": "f8[]?",
        "integrator.Q_inertial": "f8[]?", "integrator.sample_t": "f8[]?", "integrator.samples": "f8[,]?",
        "integrator.Q_means.ends": "f8[]?", "integrator.Q_means.means": "f8[,]?",
        "integrator.Q_means.start_value": "f8[]?"}
    _HIDDEN = tuple((name, name.split(".", 1)[1]) for name in STATE if name.startswith("integrator."))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.wing = self.carried_wing()
        n = self.wing.n_modes
        # The inputs are views of one row, the integrator's sample (restoring a state writes
        # into them, never rebinds them).
        self._u = np.zeros(6 + n)
        self.integrator = None
        self._warned_step = None
        self._phi_max = np.abs(self.wing.phi).max(axis=0).tolist()     # a mode's largest deflection per unit q

        self.vector("f_n", "parameter", "fixed", "Hz", "Natural frequency", min=F_N_RANGE[0], max=F_N_RANGE[1],
                    why="a natural frequency of a wing mode", start=self.wing.f_n.copy())
        self.vector("zeta", "parameter", "fixed", "1", "Modal damping ratio", min=ZETA_RANGE[0], max=ZETA_RANGE[1],
                    why="a damping ratio: 0 undamped, 1 critical", start=self.wing.zeta.copy())
        self.vector("q0", "parameter", "fixed", "m.sqrt(kg)", "Initial modal response", min=-1.0, max=1.0,
                    why="modal responses of insect wings are of order 1e-4", start=np.zeros(n))
        self.vector("dq0", "parameter", "fixed", "m.sqrt(kg)/s", "Initial modal velocity", min=-1e4, max=1e4,
                    why="modal velocities of insect wings are of order 0.1", start=np.zeros(n))
        self.integer("input_order", "fixed",
                     "Degree of the polynomial through the last input samples used within a step (0, 1 or 2)",
                     min=0, max=2, why="0 holds the inputs, 1 is linear, 2 quadratic", start=2)
        self.integer("substeps", "fixed", "Least number of RK4 substeps per communication step (more are "
                     "taken where a mode needs them to stay stable)", min=1, max=MAX_SUBSTEPS,
                     why="each substep costs time; the FMU adds substeps itself where a mode needs them", start=1)
        self.boolean("inputs_at_step_end", "fixed",
                     "Inputs set before doStep(t, h) are the values at t + h (Gauss-Seidel master); "
                     "false: at t (FMI semantics)", start=False)
        self.boolean("Q_step_mean", "fixed",
                     "Q is the mean over the communication step that ends at its sample time (an aerodynamic "
                     "FMU's Q_mean output, docs/coupling.md); false: its value at that instant", start=False)
        u = self._u
        self.vector("Omega", "input", "continuous", "rad/s", "Angular velocity in the wing frame", start=u[0:3])
        self.vector("dOmega", "input", "continuous", "rad/s2", "Time derivative of Omega", start=u[3:6])
        self.vector("Q", "input", "continuous", "N/sqrt(kg)", "Aerodynamic modal force", start=u[6:])
        self.vector("q", "output", "continuous", "m.sqrt(kg)", "Modal response", start=np.zeros(n))
        self.vector("dq", "output", "continuous", "m.sqrt(kg)/s", "Modal velocity", start=np.zeros(n))
        self.vector("ddq", "output", "continuous", "m.sqrt(kg)/s2", "Modal acceleration", start=np.zeros(n))
        self.vector("Q_inertial", "output", "continuous", "N/sqrt(kg)",
                    "Inertial-elastic modal force: dOmega.b_k - Omega_z*(Omega.a_k)", start=np.zeros(n))
        # W at the wing's probes (Eq. 7), worked out only when a master reads it
        self.probe_names, probe_x, probe_y = self.wing.probes()
        self._probes = (probe_x, probe_y)
        self._probe_modes = None
        self.W = np.zeros(len(self.probe_names))       # derived when read: no state
        for i, name in enumerate(self.probe_names):
            self.real(f"W[{i + 1}]", "output", "continuous", "m", f"Elastic deflection (Eq. 7) along +z at {name} "
                      f"(x = {probe_x[i]:.6g} m, y = {probe_y[i]:.6g} m)", attr="W", index=i)
        self.derive_outputs(("W",), self._deflection)

    def _check_deflection(self, t: float) -> None:
        """The divergence guard, whatever drives the structure: a wing whose elastic deflection
        exceeds DEFLECTION_LIMIT spans has left every regime Eq. 18 describes (a table's Q of 1e300
        gave q = 1.7e295, reported as a result)."""
        q = self.integrator.q
        reach = sum(abs(x) * p for x, p in zip(q.tolist(), self._phi_max))     # floats: a hot path
        if not reach <= DEFLECTION_LIMIT * self.wing.span:
            k = int(np.argmax(np.abs(q) * self._phi_max))
            raise ValueError(f"diverged at t = {t:.9g} s: q[{k + 1}] = {float(q[k]):.3g} m.sqrt(kg) deflects the wing by "
                             f"up to {reach:.3g} m, more than {DEFLECTION_LIMIT:g} spans "
                             f"({DEFLECTION_LIMIT * self.wing.span:.3g} m); its loads are not a wing's")

    def _inputs(self) -> np.ndarray:
        if not all_finite(self._u):
            require_finite(Omega=self.Omega, dOmega=self.dOmega, Q=self.Q)
        return self._u

    def _publish(self) -> None:
        it = self.integrator
        self.q[:], self.dq[:], self.ddq[:], self.Q_inertial[:] = it.q, it.dq, it.ddq, it.Q_inertial
        self.outputs_changed()

    def _deflection(self) -> None:
        """W at the probes, Eq. 7 with the wing's interpolation of the modes."""
        if self._probe_modes is None:
            self._probe_modes = self.wing.modes_at(*self._probes)
        self.W[:] = self._probe_modes @ self.q

    def state_part(self, name: str):
        if not name.startswith("integrator."):
            return super().state_part(name)
        if self.integrator is None:
            return None
        sub = name.split(".", 1)[1]
        if sub.startswith("Q_means."):
            means = self.integrator.Q_means
            return None if means is None else np.array(getattr(means, sub.split(".", 1)[1]), dtype=float)
        value = getattr(self.integrator, sub)
        return np.array(value, dtype=float) if sub == "sample_t" else value

    def restore_part(self, values: dict, trusted: bool = False) -> None:
        super().restore_part(values, trusted)
        if values["integrator.t"] is None:
            self.integrator = None
            return
        hidden = {short: values[name] for name, short in self._HIDDEN}
        if not (trusted and self.integrator is not None):
            self._check_hidden(hidden)
            if self.integrator is None or self._integrator_config != self._config():
                self.integrator = self._make_integrator()   # else reused: an implicit master restores every iteration
        self.integrator.set_state(hidden)

    def _check_hidden(self, hidden: dict) -> None:
        """The integrator's fields of a state from elsewhere fit this wing and these settings."""
        n = self.wing.n_modes
        for k in ("q", "dq", "ddq", "Q_inertial"):
            if hidden[k] is None or hidden[k].shape != (n,):
                raise ValueError(f"field 'integrator.{k}': expected {n} values")
        samples, times = hidden["samples"], hidden["sample_t"]
        if samples is None or times is None or samples.shape[1:] != (3 * n,) or samples.shape[0] != times.size:
            raise ValueError("fields 'integrator.samples', 'integrator.sample_t': inconsistent shapes")
        cells = [hidden[f"Q_means.{k}"] for k in ("ends", "means", "start_value")]
        if self.Q_step_mean and (any(c is None for c in cells) or cells[1].shape[1:] != (n,)
                                 or cells[2].shape != (n,) or cells[0].size != cells[1].shape[0] + 1):
            raise ValueError("fields 'integrator.Q_means.*': missing or inconsistent shapes")

    def _config(self) -> tuple:
        return (self.f_n.tobytes(), self.zeta.tobytes(), self.input_order, self.substeps,
                self.inputs_at_step_end, self.Q_step_mean)

    def _make_integrator(self) -> ModalIntegrator:
        self._integrator_config = self._config()
        params = ModalParameters.from_wing(self.wing, f_n=self.f_n, zeta=self.zeta)
        return ModalIntegrator(params, self.q0, self.dq0, input_order=self.input_order,
                               substeps=self.substeps, inputs_at_step_end=self.inputs_at_step_end,
                               Q_step_mean=self.Q_step_mean)

    def initialize(self) -> None:
        require_finite(f_n=self.f_n, zeta=self.zeta, q0=self.q0, dq0=self.dq0)
        for k, (f, z) in enumerate(zip(self.f_n, self.zeta)):
            require(f > 0, f"f_n[{k + 1}] = {float(f)!r} Hz: natural frequencies must be positive")
            require(z >= 0, f"zeta[{k + 1}] = {float(z)!r}: damping ratios cannot be negative")
        require(self.input_order in (0, 1, 2), f"input_order = {self.input_order!r}: expected 0, 1 or 2")
        require(self.substeps >= 1, f"substeps = {self.substeps!r}: expected at least 1")
        self.integrator = self._make_integrator()
        self.integrator.start(self.start_time, self._inputs())
        self._publish()

    def advance(self, t: float, h: float) -> None:
        if h != self._warned_step:
            self._warn_coarse(h)
        self.integrator.step(t, h, self._inputs())
        self._check_deflection(t + h)         # also catches a restored state's diverged response
        self._publish()

    def _warn_coarse(self, h: float) -> None:
        """Say once per step size when a mode gets fewer than SAMPLES_PER_PERIOD communication
        samples per period: it is integrated stably, but its inputs are sampled too coarsely."""
        self._warned_step = h
        for k, f in enumerate(self.f_n):
            per_period = 1.0 / (float(f) * h)
            if per_period < SAMPLES_PER_PERIOD:
                self.log(f"{self.instance_name}: a communication step of {h:.4g} s gives mode {k + 1} "
                         f"({float(f):.4g} Hz) {per_period:.3g} samples per period (fewer than "
                         f"{SAMPLES_PER_PERIOD}): its response will be inaccurate; use a step below "
                         f"{1.0 / (SAMPLES_PER_PERIOD * float(f)):.3g} s", Fmi2Status.warning)
