"""Work done once per file while the file is unchanged (path, modification time and size)."""
from __future__ import annotations

import hashlib
from pathlib import Path

MAX_ENTRIES = 64


class FileCache:
    """``cache(path, compute)``: ``compute(path)`` the first time, then its result while the file
    keeps its path, modification time and size (sweeps read the same FMUs for every case)."""

    def __init__(self, max_entries: int = MAX_ENTRIES):
        self.max_entries = max_entries
        self._entries: dict = {}

    def __call__(self, path, compute):
        p = Path(path)
        st = p.stat()
        key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
        if key not in self._entries:
            if len(self._entries) >= self.max_entries:
                self._entries.clear()
            self._entries[key] = compute(p)
        return self._entries[key]


_DIGESTS = FileCache()


def file_digest(path) -> str:
    """sha256 of a file's bytes (hex), worked out once while the file is unchanged."""
    return _DIGESTS(path, lambda p: hashlib.sha256(p.read_bytes()).hexdigest())
