"""Output folders that nothing corrupts: one writer at a time, atomic files, space checked first.

- ``OutputFolder.open()`` makes the folder (with its parents), takes an exclusive OS lock on
  ``<folder>/.flapfsi.lock`` (``fcntl.flock``: released by the kernel when the process ends, so a
  killed run never leaves a stale lock) and writes who holds it into the file; a second writer
  is refused with a message naming the first.
- Files are written beside their final name (``name.part``) and renamed into place
  (``os.replace``), so a reader sees the old file or the whole new one, never a torn one.
- ``reserve`` sets disk space aside (``posix_fallocate``) for a file written at the very end
  (summary.json), so that a disk that fills during the run still leaves room for it.

Every failure is an ``OutputError`` naming the path and what the operating system said.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import socket
import stat
import sys
import time
from pathlib import Path

LOCK_NAME = ".flapfsi.lock"
WARN_BYTES = 1 << 30            # warn up front when a run's results would exceed this


class OutputError(RuntimeError):
    """A folder or file that cannot be written: names the path."""


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def special_file(path: Path, follow_links: bool = False) -> str | None:
    """What ``path`` is when it exists and is no regular file ("a folder", "a device", "a FIFO",
    "a socket"); None for a regular file or nothing there. A link is taken as it is (None: an
    output replaces the link), or with ``follow_links`` for what it points to (an input)."""
    try:
        mode = (os.stat if follow_links else os.lstat)(path).st_mode
    except FileNotFoundError:
        return None
    if stat.S_ISREG(mode) or stat.S_ISLNK(mode):
        return None
    return ("a folder" if stat.S_ISDIR(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def check_output_path(path: Path) -> Path:
    """``path`` as a file to (re)place: absent, a regular file, or a symbolic link (the link is
    replaced, never what it points to). Anything else that exists there (a device such as
    /dev/null, a FIFO, a socket, a folder) is refused with OutputError: renaming a file over it
    would replace it, and as root a system's device."""
    path = Path(path)
    try:
        kind = special_file(path)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    if kind is not None:
        raise OutputError(f"{path} exists and is {kind}, not a file flapfsi may replace: choose another --out")
    return path


def write_atomic(path: Path, text: str | bytes) -> Path:
    """Write ``text`` (or bytes) to ``path`` through ``path.part`` and a rename: an interrupt or a
    full disk never leaves half a file under the final name (OutputError names the file). Only a
    regular file (or a link) is ever replaced (``check_output_path``)."""
    path = check_output_path(path)
    part = check_output_path(path.with_name(path.name + ".part"))
    try:
        fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o666)
        with open(fd, "wb" if isinstance(text, bytes) else "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(part, path)
    except BaseException as exc:      # a full disk, or a signal mid-write: no .part is left behind
        try:
            part.unlink()
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
        raise
    return path


def save_figure(fig, path: Path, **kw) -> Path:
    """A matplotlib figure written as ``write_atomic`` writes (its format from the suffix)."""
    import io
    buffer = io.BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip(".") or "png", **kw)
    return write_atomic(path, buffer.getvalue())


def make_folder(path: Path) -> Path:
    """``path`` as a writable folder (made with its parents), or OutputError saying why not."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{path}: is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        blocker = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
        if blocker is not None:
            raise OutputError(f"cannot make the folder {path}: {blocker} is a file") from None
        raise OutputError(f"cannot make the folder {path}: {_reason(exc)}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: the folder is not writable")
    return path


class FolderLock:
    """An exclusive, non-blocking ``flock`` on ``<folder>/.flapfsi.lock``."""

    def __init__(self, folder: Path, what: str):
        self.folder, self.what = Path(folder), what
        self.path = self.folder / LOCK_NAME
        self.fd: int | None = None

    def acquire(self) -> None:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"cannot lock {self.folder}: {self.path}: {_reason(exc)}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = ""
            try:
                holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
                info = json.loads(holder)
                holder = (f"pid {info['pid']} on {info['host']}, `{info['command']}`, "
                          f"since {info['started']}")
            except (OSError, ValueError, KeyError, TypeError):
                holder = holder or "another process"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputError(f"{self.folder} is being written by another run ({holder}); "
                                  f"wait for it or choose another output folder") from None
            raise OutputError(f"cannot lock {self.path}: {_reason(exc)}") from None
        info = {"pid": os.getpid(), "host": socket.gethostname(), "what": self.what,
                "command": " ".join(Path(sys.argv[0]).name.split() + sys.argv[1:]) or self.what,
                "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        except OSError:
            pass    # who holds it is a courtesy; the lock itself is what counts
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            try:
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            finally:
                os.close(self.fd)
                self.fd = None

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()


def free_bytes(folder: Path) -> int:
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return -1


def reserve(path: Path, size: int) -> None:
    """Create ``path`` holding ``size`` bytes of disk space (zeros), or OutputError."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    try:
        os.posix_fallocate(fd, 0, size)
    except OSError as exc:
        if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL):   # some filesystems cannot preallocate
            os.close(fd)
            raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    os.close(fd)


def fill_reserved(path: Path, final: Path, text: str) -> None:
    """Write ``text`` into the reserved ``path`` (cut to its length), then rename it to ``final``."""
    data = text.encode("utf-8")
    try:
        with open(path, "r+b") as fh:
            fh.write(data)
            fh.truncate(len(data))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(path, final)
    except OSError as exc:
        raise OutputError(f"cannot write {final}: {_reason(exc)}") from None


def human_bytes(n: float) -> str:
    for unit in ("bytes", "KB", "MB", "GB", "TB"):
        if abs(n) < 1024 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TB"
