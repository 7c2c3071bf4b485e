"""Each monolithic solution worked out once per test run, however many tests and workers ask.

Several tests compare with the same reference (hover on the shipped wing: the accuracy targets,
the auto step, the analysis, the report). ``cached(solve)`` keys a call by every input it is
given, down to the bytes of each array and the exact value of each float; the first worker to ask
solves and writes the arrays to ``folder`` (an .npz, written whole and renamed into place), the
others wait on a lock and read them. An input it cannot reduce to bytes (a function, an object
not flapfsi's own) is solved directly, uncached: a cache that guessed would hide a change.
"""
from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import os
from pathlib import Path

import numpy as np


class Uncacheable(TypeError):
    """An input with no canonical bytes."""


def feed(h, value) -> None:
    """Add ``value``'s type and content to the hash ``h`` (Uncacheable if it has none)."""
    if value is None or isinstance(value, (bool, int, str)):
        h.update(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, float):
        h.update(f"float:{value.hex()};".encode())
    elif isinstance(value, (np.ndarray, np.generic)):
        a = np.ascontiguousarray(value)
        if a.dtype == object:
            raise Uncacheable("an object array")
        h.update(f"array:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    elif isinstance(value, (list, tuple)):
        h.update(f"{type(value).__name__}[{len(value)}];".encode())
        for v in value:
            feed(h, v)
    elif isinstance(value, dict):
        h.update(f"dict[{len(value)}];".encode())
        for k in sorted(value):
            feed(h, k)
            feed(h, value[k])
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        # Fields left out of comparison are caches of the others (a wing's interpolator).
        h.update(f"{type(value).__module__}.{type(value).__qualname__};".encode())
        for f in dataclasses.fields(value):
            if f.compare:
                feed(h, f.name)
                feed(h, getattr(value, f.name))
    elif hasattr(value, "__dict__") and type(value).__module__.startswith("flapfsi."):
        # flapfsi's own plain-data objects (a kinematics table's spline); all of their attributes,
        # lazily made ones too: a key that changes only misses.
        h.update(f"{type(value).__module__}.{type(value).__qualname__};".encode())
        feed(h, vars(value))
    else:
        raise Uncacheable(f"a {type(value).__qualname__}")


def key_of(name: str, args: tuple, kwargs: dict) -> str:
    """sha256 of a call: the function's name, then each argument in order and each keyword."""
    h = hashlib.sha256(name.encode())
    feed(h, list(args))
    feed(h, kwargs)
    return h.hexdigest()


def cached(solve, folder: Path, counts: dict | None = None):
    """``solve`` (returning a dict of arrays), its results kept in ``folder`` by ``key_of`` the
    call. ``counts``, if given, counts "solved", "read" and "uncached" calls."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    def count(what):
        if counts is not None:
            counts[what] = counts.get(what, 0) + 1

    def solve_once(*args, **kwargs):
        try:
            key = key_of(solve.__qualname__, args, kwargs)
        except Uncacheable:
            count("uncached")
            return solve(*args, **kwargs)
        path = folder / f"{key}.npz"
        with open(folder / f"{key}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)    # a second worker waits rather than solving again
            if path.exists():
                count("read")
                with np.load(path, allow_pickle=False) as f:
                    return {k: f[k] for k in f.files}
            result = solve(*args, **kwargs)
            part = path.with_suffix(f".{os.getpid()}.part")
            with open(part, "wb") as f:
                np.savez(f, **result)
            os.replace(part, path)
            count("solved")
            return result

    solve_once.__wrapped__ = solve
    return solve_once
