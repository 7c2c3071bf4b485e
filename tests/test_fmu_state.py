"""FMU state: save, step, restore, step again; serialized states in new instances; bad input."""
import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave
from hypothesis import given, settings
from hypothesis import strategies as st

from flapfsi.fmus.kinematics import HarmonicKinematics
from tests.support import logging_slave

H = 4e-4
KIN = HarmonicKinematics(gamma0=0.2, phi_gamma=0.7)


class Instance:
    """One FMU through fmpy's FMU2Slave, with hover-like inputs driven by time."""

    def __init__(self, fmu, unzipped, name="x"):
        self.md = fmpy.read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [self.vr[v.name] for v in self.md.modelVariables if v.causality == "output"]
        self.log = []
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(loggingOn=True, callbacks=None)

    def start(self, **params):
        s = self.slave
        s.setupExperiment(startTime=0.0)
        for name, value in params.items():
            s.setReal([self.vr[name]], [value])
        self.set_inputs(0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()

    def set_inputs(self, t):
        if not self.inputs:
            return
        _, Om, dOm = KIN.state(t)
        values = []
        for n in self.inputs:
            base, k = n[:-1].split("[")
            k = int(k)
            if base == "Omega":
                values.append(Om[k - 1])
            elif base == "dOmega":
                values.append(dOm[k - 1])
            else:                                       # Q, and the two-way inputs q, dq, ddq
                values.append(3.0 * np.sin(470.0 * t + k))
        self.slave.setReal([self.vr[n] for n in self.inputs], values)

    def run(self, k0, n):
        rows = []
        for k in range(k0, k0 + n):
            self.set_inputs(k * H)
            self.slave.doStep(k * H, H)
            rows.append(self.slave.getReal(self.outputs))
        return rows

    def free(self):
        self.slave.terminate()
        self.slave.freeInstance()


@pytest.fixture(scope="module")
def unzipped(hawkmoth_fmus, tmp_path_factory):
    return {role: fmpy.extract(str(p), str(tmp_path_factory.mktemp(role))) for role, p in hawkmoth_fmus.items()}


@pytest.mark.parametrize("role", ["kinematics", "bet", "structure", "table"])
def test_declares_state_support(hawkmoth_fmus, role):
    cs = fmpy.read_model_description(str(hawkmoth_fmus[role])).coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate


@pytest.mark.parametrize("role", ["kinematics", "bet", "structure", "table"])
@settings(max_examples=12, deadline=None)
@given(before=st.integers(0, 40), after=st.integers(1, 30), params=st.booleans())
def test_save_step_restore_is_bit_identical(hawkmoth_fmus, unzipped, role, before, after, params):
    a = Instance(hawkmoth_fmus[role], unzipped[role], "a")
    extra = {"structure": {"zeta[1]": 0.02, "q0[2]": 1e-5}, "bet": {"rho": 1.1},
             "kinematics": {"f": 27.0}, "table": {"phase": 0.3}}[role] if params else {}
    a.start(**extra)
    a.run(0, before)
    state = a.slave.getFMUstate()
    first = a.run(before, after)
    a.slave.setFMUstate(state)
    second = a.run(before, after)
    assert first == second                      # bit for bit, hidden state included
    blob = a.slave.serializeFMUstate(state)
    a.slave.freeFMUstate(state)
    b = Instance(hawkmoth_fmus[role], unzipped[role], "b")
    b.start()                                    # default parameters: the state must carry them
    restored = b.slave.deSerializeFMUstate(blob)
    b.slave.setFMUstate(restored)
    assert b.run(before, after) == first
    b.slave.freeFMUstate(restored)
    a.free()
    b.free()


@pytest.mark.parametrize("role, name, value", [("bet", "rho", 0.4), ("kinematics", "f", 31.0)])
def test_a_parameter_set_after_the_save_is_restored_with_the_state(hawkmoth_fmus, unzipped, role, name, value):
    """An instance restores a state it saved without setting its parameters again only while they
    have not been set since; a tunable one changed in between comes back with the state."""
    a = Instance(hawkmoth_fmus[role], unzipped[role], "a")
    a.start()
    a.run(0, 5)
    state = a.slave.getFMUstate()
    first = a.run(5, 10)
    a.slave.setFMUstate(state)
    a.slave.setReal([a.vr[name]], [value])
    changed = a.run(5, 10)
    a.slave.setFMUstate(state)
    assert a.slave.getReal([a.vr[name]]) != [value]
    again = a.run(5, 10)
    a.slave.setFMUstate(state)                    # and once more, nothing set in between
    assert a.run(5, 10) == again == first != changed
    a.slave.freeFMUstate(state)
    a.free()


BAD = [
    ("kinematics", {"f": -25.0}, "f = -25.0 Hz: outside 0.01 .. 1000 Hz"),
    ("kinematics", {"beta0": float("nan")}, "beta0 = nan is not finite"),
    ("bet", {"rho": -1.2}, "rho = -1.2 kg/m3: outside 0 .. 2000 kg/m3"),
    ("bet", {"Omega[2]": float("nan")}, "Omega[2] = nan is not finite"),
    ("structure", {"zeta[1]": -0.01}, "zeta[1] = -0.01: outside 0 .. 10"),
    ("structure", {"f_n[2]": 0.0}, "f_n[2] = 0.0 Hz: outside 0.01 .. 100000 Hz"),
    ("structure", {"Q[1]": float("inf")}, "Q[1] = inf is not finite"),
]


@pytest.mark.parametrize("role, params, message", BAD)
def test_bad_values_give_fmi2error_and_the_instance_can_be_reused(hawkmoth_fmus, unzipped, role, params, message):
    log = []

    def logger(env, name, status, category, text):
        log.append((status, text.decode()))

    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    md = fmpy.read_model_description(str(hawkmoth_fmus[role]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped[role], modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bad")
    s.instantiate(callbacks=cb, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    for name, value in params.items():
        s.setReal([vr[name]], [value])
    s.enterInitializationMode()
    with pytest.raises(fmpy.fmi1.FMICallException) as err:
        s.exitInitializationMode()
        s.doStep(0.0, H)
    assert err.value.status == 3                                  # fmi2Error, never fmi2Fatal
    assert any(status == 3 and message in text for status, text in log), log
    with pytest.raises(fmpy.fmi1.FMICallException) as err:       # and it stays refused
        s.doStep(0.0, H)
    assert err.value.status == 3
    s.reset()                                                     # reset, then reuse it
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, H)
    out = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    assert np.all(np.isfinite(s.getReal(out)))
    s.terminate()
    s.freeInstance()


class CreatesAFile:
    """A pickle that, when unpickled, creates a file: what an attacker's state blob would do."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _valid_blob(slave):
    state = slave.getFMUstate()
    blob = slave.serializeFMUstate(state)
    slave.freeFMUstate(state)
    return blob


def resealed(body: bytes) -> bytes:
    """A blob with its CRC-32 made to match (what a deliberate forgery does)."""
    import struct
    import zlib
    return body[:-4] + struct.pack("<I", zlib.crc32(body[:-4]))


def forged(blob: bytes, field: str, value) -> bytes:
    """``blob`` with the scalar ``field`` set to ``value`` and its checksum recomputed."""
    import json
    import struct
    length = struct.unpack_from("<I", blob, 20)[0]
    fields = json.loads(blob[24:24 + length])["fields"]
    pos = 24 + length
    for name, kind, shape in fields:
        size = 0 if kind == "none" else (shape[0] if kind == "str" else 8 * int(np.prod(shape)) if kind in ("f8", "i8") else 1)
        if name == field:
            packed = struct.pack("<q" if kind == "i8" else "<d", value)
            return resealed(blob[:pos] + packed + blob[pos + 8:])
        pos += size
    raise KeyError(field)


@pytest.mark.parametrize("field, value", [("input_order", -5), ("input_order", 9), ("input_order", 2 ** 62),
                                          ("substeps", 0), ("substeps", -3), ("substeps", 10 ** 9),
                                          ("start_time", float("nan"))])
def test_a_forged_structure_state_is_refused(hawkmoth_fmus, unzipped, field, value):
    """Issue 25: restored input_order of -5, 9 or 2^62 and substeps of 0 or -3 were not checked,
    substeps = 10^9 made the next doStep hang: a restored state meets the parameters' ranges."""
    s, log, _ = logging_slave(hawkmoth_fmus["structure"], unzipped["structure"])
    with pytest.raises(fmpy.fmi1.FMICallException) as err:
        s.deSerializeFMUstate(forged(_valid_blob(s), field, value))
    assert err.value.status == 3
    assert any(st == 3 and repr(field) in t and ("outside" in t or "not finite" in t) for st, t in log), log
    s.doStep(0.0, H)                                                 # the instance is as it was
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("role", ["kinematics", "bet", "structure", "table"])
def test_malicious_and_foreign_state_blobs_are_refused(hawkmoth_fmus, unzipped, role, tmp_path):
    import pickle
    import struct
    s, log, _ = logging_slave(hawkmoth_fmus[role], unzipped[role])
    marker = tmp_path / "executed"
    good = _valid_blob(s)
    other_role = "bet" if role != "bet" else "structure"
    o, _, _ = logging_slave(hawkmoth_fmus[other_role], unzipped[other_role], "other")
    foreign = _valid_blob(o)
    version = struct.unpack_from("<I", good, 16)[0]
    blobs = {
        "pickle": (pickle.dumps(CreatesAFile(marker)), "no flapfsi state header"),
        "other FMU": (foreign, "not by this FMU"),
        "other version": (good[:16] + struct.pack("<I", version + 1) + good[20:], "state format version"),
        "truncated": (good[:-5], "the checksum does not match"),
        "trailing bytes": (good + b"\0", "the checksum does not match"),
        "empty": (b"", "no flapfsi state header"),
        # issue 25: one flipped byte restored with fmi2OK (a structure's q became -3.6e296)
        "one flipped byte": (good[:-12] + bytes([good[-12] ^ 0x40]) + good[-11:], "the checksum does not match"),
        "a field that lies, checksum recomputed": (resealed(good[:-4] + b"\0" + good[-4:]), "bytes after the last field"),
    }
    for what, (blob, reason) in blobs.items():
        log.clear()
        with pytest.raises(fmpy.fmi1.FMICallException) as err:
            s.deSerializeFMUstate(blob)
        assert err.value.status == 3, what                          # fmi2Error, never fmi2Fatal
        assert any(st == 3 and "fmi2DeSerializeFMUstate" in t and reason in t for st, t in log), (what, log)
    assert not marker.exists()                                      # nothing in a blob was executed
    restored = s.deSerializeFMUstate(good)                          # the instance still works
    s.setFMUstate(restored)
    s.freeFMUstate(restored)
    s.doStep(0.0, H)
    for x in (s, o):
        x.terminate()
        x.freeInstance()


def test_state_blob_is_versioned_data(hawkmoth_fmus, unzipped):
    """The serialized state starts with the magic header and version, and its header names the
    model and lists every declared field with its kind and shape."""
    import json
    import struct
    s, _, _ = logging_slave(hawkmoth_fmus["structure"], unzipped["structure"])
    blob = _valid_blob(s)
    assert blob[:16] == b"FLAPFSI\x00STATE\x00\x00\x00"
    version, length = struct.unpack_from("<II", blob, 16)
    header = json.loads(blob[24:24 + length])
    assert version == 2 and header["model"].endswith(".ModalStructure")
    import zlib
    assert struct.unpack("<I", blob[-4:])[0] == zlib.crc32(blob[:-4])          # the CRC-32 trailer
    fields = {name: (kind, shape) for name, kind, shape in header["fields"]}
    assert fields["integrator.samples"] == ("f8", [1, 6]) and fields["q"] == ("f8", [2])
    assert fields["failure"] == ("none", []) and fields["initialized"] == ("b1", [])
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("name", ["bet", "bet_spanwise", "table", "bet_doubled_lift", "kinematics", "structure"])
def test_each_variable_is_declared_once_and_its_declaration_says_if_it_is_state(tmp_path, name):
    """Issue 48: a variable's causality, unit, range, start value and membership of the FMU state
    come from its one declaration; ``STATE`` lists hidden state only (never a variable), and the
    state's fields are the variables declared as state and that hidden state, nothing else."""
    import shutil

    from flapfsi.fmus.build import ROLES
    from flapfsi.library import DEFAULT_WING
    shutil.copy(DEFAULT_WING, tmp_path / "wing.npz")
    slave_class = ROLES[name].slave_class()
    slave = slave_class(instance_name="s", resources=str(tmp_path))
    names = {v.name.split("[")[0] for v in slave.vars.values()}
    hidden = set(slave_class.STATE)
    assert not hidden & names, hidden & names                                 # STATE: hidden fields only
    state = set(slave_class.state_fields())
    derived = {"F_w", "M_w", "P_aero", "W"}                                    # worked out when read
    assert state == (names - derived) | hidden
    saved = slave._state_values()
    assert set(saved) == state
