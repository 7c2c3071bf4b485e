"""Work done once per file while the file is unchanged: its path, inode, size, modification
time and change time (ctime: a file edited and its mtime set back still has a new ctime)."""
from __future__ import annotations

import hashlib
from pathlib import Path

MAX_ENTRIES = 64


def fingerprint(st) -> tuple:
    """What says a file is unchanged: inode, size, modification and change time (``os.stat``)."""
    return st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


class FileCache:
    """``cache(path, compute)``: ``compute(path)`` the first time, then its result while the file
    keeps its path and ``fingerprint`` (sweeps read the same FMUs for every case)."""

    def __init__(self, max_entries: int = MAX_ENTRIES):
        self.max_entries = max_entries
        self._entries: dict = {}

    def __call__(self, path, compute):
        p = Path(path)
        key = (str(p.resolve()), fingerprint(p.stat()))
        if key not in self._entries:
            if len(self._entries) >= self.max_entries:
                self._entries.clear()
            self._entries[key] = compute(p)
        return self._entries[key]


_DIGESTS = FileCache()


def file_digest(path) -> str:
    """sha256 of a file's bytes (hex), worked out once while the file is unchanged."""
    return _DIGESTS(path, lambda p: hashlib.sha256(p.read_bytes()).hexdigest())
