"""How a flapfsi slave's variables are read and set: plans of value references, outputs derived
when read, every call guarded."""
from __future__ import annotations

import math

from pythonfmu.enums import Fmi2Status


class Access:
    """FlapFsiSlave's get and set: direct accessors per value reference, and the outputs that follow."""

    # pythonfmu's get_real/set_real check every variable's type on every call; these look the
    # accessor up directly (an unknown or non-Real reference still raises, as there).
    def refresh(self) -> None:
        """Bring outputs that depend directly on the inputs up to date (before fmi2GetReal)."""

    def _plan(self, vrs, inputs_only: bool):
        """The value references ``vrs`` as runs of one attribute: ``(attribute, start, stop,
        first, last)`` says ``values[first:last]`` are ``self.<attribute>[start:stop]`` (``start``
        None: a scalar). None if a reference is not a Real (or, with ``inputs_only``, not an input)."""
        segments = []
        for j, vr in enumerate(vrs):
            where = self._where.get(vr)
            if where is None or (inputs_only and not where[2]):
                return None
            attr, index, _ = where
            last = segments[-1] if segments else None
            if (index is not None and last is not None and last[0] == attr and last[1] is not None
                    and last[2] == index):
                segments[-1] = (attr, last[1], index + 1, last[3], j + 1)
            else:
                segments.append((attr, index, None if index is None else index + 1, j, j + 1))
        return segments

    def derive_outputs(self, attrs: tuple[str, ...], compute) -> None:
        """The outputs bound to ``attrs`` are worked out by ``compute()`` only when a master reads
        one of them (a run that does not record them pays nothing); ``outputs_changed()`` after
        every evaluation makes them stale."""
        self._derived_vrs = frozenset(vr for vr, (attr, _, _) in self._where.items() if attr in attrs)
        self._derived_compute = compute

    def outputs_changed(self) -> None:
        self._derived_fresh = False

    def _initial_outputs(self) -> None:
        """The outputs at the start time from what is set so far (initialization mode only). A
        combination that does not initialise yet (parameters still being set) leaves them as they
        were: fmi2ExitInitializationMode says what is wrong."""
        self._init_current = True
        try:
            self.check_ranges()
            self.initialize()
            self.initialized = True
            self._derived_fresh = False
        except Exception:  # noqa: BLE001 - see the docstring
            self.initialized = False

    def get_real(self, vrs):
        # Runs of array elements are read with one tolist() each (a master reads the same
        # references every step, so the plan is made once).
        try:
            if self._initializing and not self._init_current:
                self._initial_outputs()
            if self.inputs_changed:        # first: the derived outputs follow what refresh() worked out
                self.refresh()
                self.inputs_changed = False
            key = tuple(vrs)
            if not self._derived_fresh and self._derived_vrs:
                wants = self._wants_derived.get(key)
                if wants is None:
                    wants = self._wants_derived[key] = not self._derived_vrs.isdisjoint(key)
                if wants and self.initialized:
                    self._guard("fmi2GetReal", self._derived_compute)
                    self._derived_fresh = True
            plan = self._get_plans.get(key)
            if plan is None:
                plan = self._plan(key, inputs_only=False)
                if plan is None:            # an unknown reference: the message names it
                    get = self._real_get
                    return [get[vr]() for vr in vrs]
                self._get_plans[key] = plan
            out = []
            for attr, start, stop, _, _ in plan:
                value = getattr(self, attr)
                if start is None:
                    out.append(float(value))
                else:
                    out += value[start:stop].tolist()
            return out
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.log(f"{self.instance_name}: fmi2GetReal: {self._describe(exc, vrs)}", Fmi2Status.error)
            return [math.nan] * len(vrs)

    def _get_typed(self, what: str, getter, vrs, default):
        """pythonfmu's typed getters raise on an unknown or mistyped reference (fmi2Fatal): log it
        (the launcher then returns fmi2Error) and give the host default values."""
        if self._initializing and not self._init_current:
            self._initial_outputs()
        try:
            return getter(vrs)
        except Exception as exc:  # noqa: BLE001 - the host must get a message, not a crash
            self.log(f"{self.instance_name}: {what}: {self._describe(exc, vrs)}", Fmi2Status.error)
            return [default] * len(vrs)

    def get_integer(self, vrs):
        return self._get_typed("fmi2GetInteger", super().get_integer, vrs, 0)

    def get_boolean(self, vrs):
        return self._get_typed("fmi2GetBoolean", super().get_boolean, vrs, False)

    def get_string(self, vrs):
        return self._get_typed("fmi2GetString", super().get_string, vrs, "")

    def set_real(self, vrs, values):
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None and key not in self._set_plans:
            plan = self._set_plans[key] = self._plan(key, inputs_only=True)
        if plan is not None:                # inputs only: one slice assignment per run
            try:
                for attr, start, stop, first, last in plan:
                    if start is None:
                        setattr(self, attr, float(values[first]))
                    else:
                        getattr(self, attr)[start:stop] = values[first:last]
                self.inputs_changed = True
                self._init_current = False
                return
            except Exception:  # noqa: BLE001 - the per-variable path below names the culprit
                pass
        put = self._real_set
        for vr, value in zip(vrs, values):
            try:
                put[vr](value)
            except Exception as exc:  # noqa: BLE001
                self.log(f"{self.instance_name}: fmi2SetReal: {self._describe(exc, [vr])}",
                         Fmi2Status.error)

    def _describe(self, exc, vrs) -> str:
        if isinstance(exc, KeyError):
            vr = exc.args[0]
            var = self.vars.get(vr)
            return (f"value reference {vr} names no variable of this FMU" if var is None
                    else f"{var.name} cannot be set or read here")
        return str(exc)

    def set_integer(self, vrs, values):
        self._guard("fmi2SetInteger", super().set_integer, vrs, values)

    def set_boolean(self, vrs, values):
        self._guard("fmi2SetBoolean", super().set_boolean, vrs, values)

    def set_string(self, vrs, values):
        self._guard("fmi2SetString", super().set_string, vrs, values)
