"""A flapfsi slave's FMU state: exactly its ``state_fields()`` (the variables declared, and the
hidden state its ``STATE`` lists), saved as data (fmus/slaves/_state.py)."""
from __future__ import annotations

import numpy as np
from pythonfmu.enums import Fmi2Status

from ._state import INVALID, InvalidState, OwnState, StateError, check_values, decode, encode


class SavedState:
    """FlapFsiSlave's fmi2GetFMUstate, fmi2SetFMUstate and their serialisation."""

    # --- FMU state ----------------------------------------------------------------------
    @classmethod
    def _model(cls) -> str:
        return f"{cls.__module__}.{cls.__qualname__}"

    @classmethod
    def state_fields(cls) -> dict[str, str]:
        """The FMU state's fields, name -> kind: the hidden state ``STATE`` lists, then every
        variable declared with ``state=True`` (the declarations of an instance say which: state
        is saved and read only once one exists)."""
        fields = cls.__dict__.get("_state_fields")
        if fields is None:
            fields = cls._state_fields = {**cls.STATE, **cls.__dict__.get("_declared_state", {})}
        return fields

    def _state_values(self) -> dict:
        """The fields of the state (dotted names reach into ``state_part``), arrays copied."""
        out = {}
        ndarray = np.ndarray
        for name in self.state_fields():
            value = self.state_part(name) if "." in name else getattr(self, name)
            out[name] = value.copy() if type(value) is ndarray else value
        return out

    def state_part(self, name: str):
        """The value of state field ``name``; subclasses add their hidden fields."""
        return getattr(self, name)

    def restore_part(self, values: dict, trusted: bool = False) -> None:
        """Set the fields of the state; subclasses handle their hidden fields first. ``trusted``:
        a state this instance saved, its parameters unchanged since: they are not set again, and
        no field's shape is checked (here or in subclasses' hidden fields)."""
        if trusted:
            if self._dynamic_fields is None:
                self._dynamic_fields = tuple(n for n in self.state_fields()
                                             if "." not in n and n not in self._parameter_fields)
            ndarray = np.ndarray
            for name in self._dynamic_fields:     # saved by this instance as it is: the shapes fit
                current = getattr(self, name, None)
                if type(current) is ndarray:
                    current[...] = values[name]
                else:
                    setattr(self, name, values[name])
            return
        for name in self.state_fields():
            if "." in name:
                continue
            current, value = getattr(self, name, None), values[name]
            if isinstance(current, np.ndarray):
                if value is None or value.shape != current.shape:
                    raise StateError(f"field {name!r}: shape {getattr(value, 'shape', None)}, "
                                     f"this FMU has {current.shape}")
                current[...] = value            # keep the array the FMI accessors are bound to
            else:
                setattr(self, name, value)

    def restored(self) -> None:
        """Rebuild what initialisation derives from the restored parameters."""
        self.parameters_changed = True
        self._parameter_edits += 1
        self.rewound()

    def rewound(self) -> None:
        """After a trusted restore (the parameters as they were): only what follows the state."""
        self._derived_fresh = False

    def _get_fmu_state(self):
        try:
            return OwnState(self, self._state_values(), self._parameter_edits)
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.log(f"{self.instance_name}: fmi2GetFMUstate: {exc}", Fmi2Status.error)
            return InvalidState(str(exc))

    def _set_fmu_state(self, state):
        if isinstance(state, InvalidState):
            self.log(f"{self.instance_name}: fmi2SetFMUstate: refused: {state.reason}", Fmi2Status.error)
            return
        # A state this instance saved fits it (an implicit master restores one every iteration);
        # one read from a blob may not, so the instance is kept to go back to. Saved with the
        # parameters it has now, only the state moves: nothing derived from them is rebuilt.
        own = type(state) is OwnState and state.owner is self
        trusted = own and state.edits == self._parameter_edits
        saved = None if own else self._state_values()
        try:
            self.restore_part(state, trusted)
            if trusted:
                self.rewound()
            else:
                self.restored()
        except Exception as exc:  # noqa: BLE001 - a bad state leaves the instance as it was
            if saved is None:
                self.failure = f"fmi2SetFMUstate of its own saved state failed: {exc}"
            else:
                self.restore_part(saved)
                self.restored()
            self.log(f"{self.instance_name}: fmi2SetFMUstate: refused: {exc}", Fmi2Status.error)

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        if isinstance(state, InvalidState):
            return INVALID + state.reason.encode("utf-8", "replace")
        try:
            return encode(cls._model(), cls.state_fields(), state)
        except StateError as exc:
            return INVALID + str(exc).encode("utf-8", "replace")

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes):
        """Never raises (pythonfmu would turn it into fmi2Fatal): a bad blob becomes an
        InvalidState, which the launcher refuses with fmi2Error and the reason."""
        try:
            values = decode(cls._model(), cls.state_fields(), data)
            check_values(values, {**cls.__dict__.get("_declared_limits", {}), **cls.STATE_LIMITS})
            return values
        except StateError as exc:
            return InvalidState(f"state blob refused: {exc}")
        except Exception as exc:  # noqa: BLE001
            return InvalidState(f"state blob refused: {type(exc).__name__}: {exc}")
