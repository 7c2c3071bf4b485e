"""Saved FMU state as data: a versioned, self-describing binary format (no pickle, no eval).

    magic    16 bytes  b"FLAPFSI\\0STATE\\0\\0\\0"
    version  uint32 little-endian (FORMAT_VERSION)
    length   uint32 little-endian: bytes of the header that follows
    header   UTF-8 JSON: {"model": "<module>.<class>", "fields": [[name, kind, shape], ...]}
    payload  the fields' values in header order, little-endian, no padding
    crc      uint32 little-endian: CRC-32 of every byte before it (a flipped bit is refused)

Kinds: ``f8`` float64, ``i8`` int64, ``b1`` bool (one byte 0 or 1), ``str`` UTF-8 text (shape =
[bytes]), ``none`` (no payload: an absent optional value). ``shape`` is ``[]`` for a scalar, the
array's shape otherwise. Every slave declares what its state holds (``FlapFsiSlave.STATE``:
name -> kind, a kind ending in ``?`` may also be ``none``, a kind ending in ``[]``/``[,]`` is a
1-D/2-D float64 array); a blob is refused unless it is exactly that: the same model (module and
class, so the same FMU build), the same fields in the same order, each of an allowed kind, sizes
that add up. The module name carries the build's source digest: a state saved
by another build or another FMU is refused.

Parsing reads numbers and JSON only: nothing in a blob is ever executed.
"""
from __future__ import annotations

import json
import math
import struct
import zlib

import numpy as np

MAGIC = b"FLAPFSI\x00STATE\x00\x00\x00"
FORMAT_VERSION = 2
INVALID = b"FLAPFSI\x00INVALID\x00"     # what an InvalidState serialises to: the launcher refuses it
MAX_HEADER = 1 << 20
_SCALAR = {"f8": "<f8", "i8": "<i8", "b1": "|u1"}


class StateError(ValueError):
    """A blob that is not a valid saved state of this FMU."""


class InvalidState:
    """What deserialising a bad blob gives: it carries the reason and is refused wherever used
    (pythonfmu calls the class-level deserialiser, which has no instance to log through)."""

    def __init__(self, reason: str):
        self.reason = reason


def _kind_of(value) -> tuple[str, list[int]]:
    if value is None:
        return "none", []
    if isinstance(value, bool | np.bool_):
        return "b1", []
    if isinstance(value, int | np.integer):
        return "i8", []
    if isinstance(value, float | np.floating):
        return "f8", []
    if isinstance(value, str):
        return "str", [len(value.encode("utf-8"))]
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return "f8", list(value.shape)
    raise StateError(f"cannot save a value of type {type(value).__name__}")


def allowed(declared: str, kind: str, shape: list[int]) -> bool:
    """Whether a field declared as ``declared`` may hold ``kind`` with ``shape``."""
    optional = declared.endswith("?")
    base = declared.rstrip("?")
    if kind == "none":
        return optional
    if base.endswith("[,]"):
        return kind == "f8" and len(shape) == 2
    if base.endswith("[]"):
        return kind == "f8" and len(shape) == 1
    return kind == base and (shape == [] or kind == "str")


def encode(model: str, declared: dict[str, str], values: dict) -> bytes:
    """The blob of ``values`` (field name -> value), checked against ``declared``."""
    fields, chunks = [], []
    for name, decl in declared.items():
        value = values[name]
        kind, shape = _kind_of(value)
        if not allowed(decl, kind, shape):
            raise StateError(f"field {name!r}: a {kind} of shape {shape} where {decl} is declared")
        fields.append([name, kind, shape])
        if kind == "str":
            chunks.append(value.encode("utf-8"))
        elif kind != "none":
            chunks.append(np.asarray(value, dtype=_SCALAR[kind]).tobytes())
    header = json.dumps({"model": model, "fields": fields}, separators=(",", ":")).encode("utf-8")
    body = MAGIC + struct.pack("<II", FORMAT_VERSION, len(header)) + header + b"".join(chunks)
    return body + struct.pack("<I", zlib.crc32(body))


def decode(model: str, declared: dict[str, str], blob: bytes) -> dict:
    """Field name -> value (numpy arrays copied out of the blob); StateError says what is wrong."""
    blob = bytes(blob)
    if len(blob) < len(MAGIC) + 8 or not blob.startswith(MAGIC):
        raise StateError("not a flapfsi FMU state (no flapfsi state header; pickled or foreign states are refused)")
    version, length = struct.unpack_from("<II", blob, len(MAGIC))
    if version != FORMAT_VERSION:
        raise StateError(f"state format version {version}; this FMU reads version {FORMAT_VERSION}")
    if len(blob) < len(MAGIC) + 12 or struct.unpack("<I", blob[-4:])[0] != zlib.crc32(blob[:-4]):
        raise StateError("the checksum does not match: the blob was changed or damaged since it was saved")
    blob = blob[:-4]
    start = len(MAGIC) + 8
    if length > MAX_HEADER or start + length > len(blob):
        raise StateError(f"header of {length} bytes does not fit in a blob of {len(blob)} bytes")
    try:
        header = json.loads(blob[start:start + length].decode("utf-8"))
        saved_model, fields = header["model"], header["fields"]
    except (UnicodeDecodeError, ValueError, KeyError, TypeError):
        raise StateError("unreadable state header") from None
    if saved_model != model:
        raise StateError(f"saved by {saved_model!r}, not by this FMU ({model})")
    if not isinstance(fields, list) or [f[0] if isinstance(f, list) and f else None for f in fields] != list(declared):
        raise StateError(f"fields {[f[0] if isinstance(f, list) and f else f for f in fields]} "
                         f"are not this FMU's state fields {list(declared)}")
    out, pos = {}, start + length
    for entry in fields:
        if len(entry) != 3 or not isinstance(entry[1], str) or not isinstance(entry[2], list) \
                or not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 1 << 31 for n in entry[2]):
            raise StateError(f"field {entry[0]!r}: malformed description {entry!r}")
        name, kind, shape = entry
        if kind not in ("none", "str", *_SCALAR) or not allowed(declared[name], kind, shape):
            raise StateError(f"field {name!r}: kind {kind!r} of shape {shape} where {declared[name]} is expected")
        if kind == "none":
            out[name] = None
            continue
        size = shape[0] if kind == "str" else np.dtype(_SCALAR[kind]).itemsize * math.prod(shape)
        if pos + size > len(blob):
            raise StateError(f"field {name!r}: the blob ends inside it")
        raw = blob[pos:pos + size]
        pos += size
        if kind == "str":
            try:
                out[name] = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise StateError(f"field {name!r}: not UTF-8 text") from None
            continue
        arr = np.frombuffer(raw, dtype=_SCALAR[kind]).reshape(shape)
        if kind == "b1" and arr.item() not in (0, 1):
            raise StateError(f"field {name!r}: {arr.item()} is not a Boolean")
        if shape:
            out[name] = arr.astype(np.float64).copy()
        else:
            out[name] = {"f8": float, "i8": int, "b1": bool}[kind](arr.item())
    if pos != len(blob):
        raise StateError(f"{len(blob) - pos} bytes after the last field")
    return out


def check_values(values: dict, limits: dict) -> None:
    """Every float of a decoded state finite, and each field of ``limits`` (name -> (lo, hi))
    within its range: a restored state meets the checks a parameter set by a master meets."""
    for name, value in values.items():
        if isinstance(value, float | np.ndarray) and not np.all(np.isfinite(value)):
            raise StateError(f"field {name!r}: not finite")
    for name, (lo, hi) in limits.items():
        value = values.get(name)
        if value is not None and not np.all((np.asarray(value) >= lo) & (np.asarray(value) <= hi)):
            raise StateError(f"field {name!r}: {value!r} outside {lo} .. {hi}")


class OwnState(dict):
    """A state as ``fmi2GetFMUstate`` of one instance made it, in memory: field name -> value,
    the instance that made it (which can restore it without checking it again) and how many
    parameter edits it had had then."""

    __slots__ = ("owner", "edits")

    def __init__(self, owner, values: dict, edits: int = 0):
        super().__init__(values)
        self.owner, self.edits = owner, edits
