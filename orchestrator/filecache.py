"""Work done once per file while the file is unchanged: its path, inode, size, modification
time and change time (ctime: a file edited and its mtime set back still has a new ctime), or
once per content (by its digest). ``KNOWN`` is the process's memo of it."""
from __future__ import annotations

import hashlib
from pathlib import Path

MAX_ENTRIES = 64


def fingerprint(st) -> tuple:
    """What says a file is unchanged: inode, size, modification and change time (``os.stat``)."""
    return st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


class KnownFiles:
    """What this process worked out from files, kept while they are unchanged: each kind of work
    (``what``) in a memo of its own, keyed by a file's path and ``fingerprint`` (``of_file``), by
    several files' (``of_files``), or by a digest of the content it came from (``of_content``);
    at most ``MAX_ENTRIES`` results of a kind (all of a kind forgotten at once beyond), or
    ``limit`` for a kind that asks for another."""

    def __init__(self):
        self._memos: dict[str, dict] = {}

    def of_file(self, what: str, path, compute):
        """``compute(path)`` the first time, then its result while the file keeps its path and
        fingerprint (a missing file raises OSError, as ``stat`` does)."""
        p = Path(path)
        return self._get(what, (str(p.resolve()), fingerprint(p.stat())), lambda: compute(p))

    def of_files(self, what: str, paths, compute):
        """``compute()`` the first time, then its result while every one of ``paths`` is unchanged."""
        key = tuple((str(p), fingerprint(Path(p).stat())) for p in paths)
        return self._get(what, key, compute)

    def of_content(self, what: str, key, compute, limit: int | None = MAX_ENTRIES, valid=None):
        """``compute()`` the first time for ``key`` (a digest of what it is made from, or another
        value that names it exactly), then its result while ``valid(result)`` holds (default:
        always); ``limit=None``: never forgotten (what the process still uses)."""
        memo = self._memos.setdefault(what, {})
        if key in memo and (valid is None or valid(memo[key])):
            return memo[key]
        memo.pop(key, None)
        return self._put(memo, key, compute(), limit)

    def get(self, what: str, key):
        """What ``put`` kept for ``key``, or None."""
        return self._memos.get(what, {}).get(key)

    def put(self, what: str, key, value, limit: int | None = MAX_ENTRIES):
        """Keep ``value`` for ``key`` (a digest of what it was made from); returns it."""
        return self._put(self._memos.setdefault(what, {}), key, value, limit)

    def forget(self, what: str | None = None) -> None:
        """Forget one kind of work, or all (a test that counts the work done)."""
        if what is None:
            self._memos.clear()
        else:
            self._memos.pop(what, None)

    def digest(self, path) -> str:
        """sha256 of a file's bytes (hex)."""
        return self.of_file("sha256", path, lambda p: hashlib.sha256(p.read_bytes()).hexdigest())

    def _get(self, what, key, compute):
        memo = self._memos.setdefault(what, {})
        if key in memo:
            return memo[key]
        return self._put(memo, key, compute(), MAX_ENTRIES)

    @staticmethod
    def _put(memo: dict, key, value, limit):
        if limit is not None and len(memo) >= limit:
            memo.clear()
        memo[key] = value
        return value


# The application's one memo (at most three module-level caches remain, docs/architecture.md):
# the process is what lives as long as what it knows of files, and a sweep's cases and a loop of
# runs read the same FMUs, wings and sources again and again (each read cost a case milliseconds).
KNOWN = KnownFiles()


def file_digest(path) -> str:
    """sha256 of a file's bytes (hex), worked out once while the file is unchanged."""
    return KNOWN.digest(path)
