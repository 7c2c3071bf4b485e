"""Results streamed to disk as they are computed, in bounded memory.

A ``Recorder`` owns a run folder (``outputs.OutputFolder`` rules: lock, atomic files): rows go to
``results.csv.part`` in blocks (at most ``BLOCK_ROWS`` rows, or one second, in memory), and only
the last period of the variables whose harmonics the summary reports is kept, in a ring buffer.
``finish`` renames the rows into ``results.csv`` and writes ``summary.json`` into space reserved
when the run started. A write that fails (disk full, quota) cuts the file back to its last whole
row and raises ``OutputError``: the rows before are kept and parseable.

Without a folder (``folder=None``) the rows and the summary stay in memory (``rows``,
``summary``): writing them is the recorder's option, not the master's.
"""
from __future__ import annotations

import errno
import json
import math
import os
import re
import time as clock
import warnings
from pathlib import Path

import numpy as np

from .harmonics import harmonics
from .outputs import (
    WARN_BYTES,
    FolderLock,
    OutputError,
    check_output_path,
    fill_reserved,
    free_bytes,
    fsync_dir,
    human_bytes,
    make_folder,
    reserve,
)

BLOCK_ROWS = 4096
FLUSH_SECONDS = 1.0
BYTES_PER_VALUE = 24          # a float written in full with its comma, for the size estimate
MAX_VALUE_BYTES = 25          # the longest: repr of -2.2250738585072014e-308 and its comma
SUMMARY_RESERVE = 64 * 1024   # space set aside for summary.json, plus some per harmonic variable
RESULTS = "results.csv"
SUMMARY = "summary.json"


def available_memory() -> int:
    """The memory available to a new allocation [bytes], or -1 where the system does not say."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return -1


def estimated_bytes(n_rows: int, n_columns: int) -> int:
    return int(n_rows) * (int(n_columns) + 1) * BYTES_PER_VALUE


class Recorder:
    """``open`` (before anything runs), ``add`` per row, ``finish`` once; see the module docstring."""

    def __init__(self, folder: Path | None, columns: list[str], n_rows: int, what: str,
                 harmonic_columns: list[str] = (), period: float | None = None, step: float | None = None,
                 kept_columns: list[str] = (), keep_rows: bool = True, column_types: dict[str, str] | None = None):
        """The last two periods of the harmonic columns and of ``kept_columns`` stay in memory
        (``harmonics``, ``growth``, ``last_period``). ``keep_rows=False``: no results.csv (only
        what is kept in memory, and summary.json). ``column_types``: the columns that are not
        Real, by FMI type: Integers and Enumerations written as whole numbers, Booleans as 0 or
        1, Strings in double quotes (given apart, ``next_texts``). ``folder=None``: nothing is
        written; the rows (``rows()``) and the summary (``summary``) are kept in memory."""
        self.in_memory = folder is None
        self.folder = None if folder is None else Path(folder)
        self.columns, self.n_rows, self.what = list(columns), int(n_rows), what
        types = [(column_types or {}).get(c, "Real") for c in self.columns]
        self._text_at = [j for j, t in enumerate(types) if t == "String"]
        self._whole_at = {j for j, t in enumerate(types) if t in ("Integer", "Enumeration", "Boolean")}
        self._plain = not self._text_at and not self._whole_at
        self.keep_rows = keep_rows
        self.harmonic_columns = [c for c in harmonic_columns if c in self.columns]
        self.kept_columns = list(dict.fromkeys(self.harmonic_columns + [c for c in kept_columns if c in self.columns]))
        self._kept_index = np.array([self.columns.index(c) for c in self.kept_columns], dtype=int)
        self._per_period = int(round(period / step)) if period and step else 0
        ring = 2 * self._per_period + 1 if self._per_period else 0     # two periods: growth is seen
        self._ring_t = np.zeros(ring)
        self._ring = np.zeros((ring, len(self.kept_columns)))
        self.rows_written = 0       # rows safely in the file
        self.rows_added = 0
        self.last_time: float | None = None
        self.warnings: list[str] = []
        self._block = np.zeros((min(BLOCK_ROWS, max(self.n_rows, 1)), len(self.columns) + 1))
        self._texts: list = [()] * self._block.shape[0] if self._text_at else []
        self._in_block = 0
        self._flushed_at = clock.monotonic()
        self._fh = None
        self._good_size = 0
        self.summary: dict | None = None          # in memory: the summary ``finish`` was given
        self._blocks: list[np.ndarray] = []       # in memory: the rows flushed, block by block
        self._block_texts: list = []
        if self.in_memory:
            self.results = self.summary_path = None
            return
        self._lock = FolderLock(self.folder, what)
        self.results = self.folder / RESULTS
        self.summary_path = self.folder / SUMMARY
        self._results_part = self.folder / (RESULTS + ".part")
        self._summary_part = self.folder / (SUMMARY + ".part")

    # --- before the run ------------------------------------------------------------------
    def open(self) -> None:
        """Everything that can be known before stepping: the folder, the lock, the space."""
        if self.in_memory:
            need = 8 * self.n_rows * (len(self.columns) + 1) if self.keep_rows else 0
            free = available_memory()
            if free >= 0 and need > free // 2:
                raise OutputError(f"the results of the {self.what} need about {human_bytes(need)} of memory "
                                  f"({self.n_rows} rows x {len(self.columns) + 1} columns), more than half of the "
                                  f"{human_bytes(free)} available; give the run a folder to stream them to")
            return
        make_folder(self.folder)
        self._lock.acquire()
        try:
            need = estimated_bytes(self.n_rows, len(self.columns)) if self.keep_rows else 0
            free = free_bytes(self.folder)
            if free >= 0 and need > free:
                raise OutputError(f"{self.results}: the results need about {human_bytes(need)} "
                                  f"({self.n_rows} rows x {len(self.columns) + 1} columns), but "
                                  f"{self.folder} has {human_bytes(free)} free; record fewer variables "
                                  f"or steps, or choose another --out")
            if need > WARN_BYTES:
                self.warnings.append(f"{self.results} will be about {human_bytes(need)} "
                                     f"({self.n_rows} rows x {len(self.columns) + 1} columns)")
            for path in (self.results, self.summary_path):
                if path.is_dir():
                    raise OutputError(f"{path} is a folder: the run could not put its results there; "
                                      f"remove it or choose another --out")
                check_output_path(path)
            reserve(self._summary_part, SUMMARY_RESERVE + 512 * len(self.harmonic_columns))
            if not self.keep_rows:
                return
            try:
                self._fh = open(self._results_part, "w")
            except OSError as exc:
                raise OutputError(f"cannot write {self._results_part}: {exc.strerror or exc}") from None
            header = ",".join(["time"] + self.columns) + "\n"
            most = len(header) + self.n_rows * (len(self.columns) + 1) * MAX_VALUE_BYTES
            # the most the rows can take, or what the disk has beyond the estimate checked above
            self._preallocate(most if free < 0 else max(min(most, free - SUMMARY_RESERVE - (1 << 20)), need))
            self._write(header)
        except BaseException:
            self._abandon()
            raise

    def _preallocate(self, size: int) -> None:
        """Reserve the disk blocks the rows can need at most: a disk that another program fills
        during the run then cannot take them (before, the rows of the block in memory were lost).
        Where the file system cannot reserve, the rows are written as they come."""
        try:
            os.posix_fallocate(self._fh.fileno(), 0, size)
        except OSError as exc:
            if exc.errno == errno.ENOSPC:
                raise OutputError(f"{self.results}: the results need up to {human_bytes(size)}, more than "
                                  f"{self.folder} has free; record fewer variables or steps, or choose another --out") from None
        except AttributeError:
            pass

    # --- during the run ------------------------------------------------------------------
    def add(self, t: float, row) -> None:
        """One row of values (in ``columns`` order) at time ``t``."""
        self.next_row()[:] = row
        self.commit(t)

    def next_row(self) -> np.ndarray:
        """Where the next row's values (``columns`` order) go: fill it, then ``commit``."""
        return self._block[self._in_block, 1:]

    def next_texts(self, texts: list[str]) -> None:
        """The String columns' values of the row being filled (in column order)."""
        self._texts[self._in_block] = tuple(texts)

    def commit(self, t: float) -> None:
        """The row filled in ``next_row`` is the one at time ``t``."""
        b = self._block[self._in_block]
        b[0] = t
        self._in_block += 1
        self.rows_added += 1
        self.last_time = t
        if self._ring_t.size:
            i = (self.rows_added - 1) % self._ring_t.size
            self._ring_t[i] = t
            self._ring[i] = b[1:][self._kept_index]
        if self._in_block == self._block.shape[0] or (not self.in_memory
                                                        and clock.monotonic() - self._flushed_at > FLUSH_SECONDS):
            self.flush()          # in memory: a full block only (the second's bound is for a reader of the file)

    @property
    def window_rows(self) -> int:
        """How many of the last rows a recorder that keeps none (``keep_rows=False``) needs: the
        two periods its summary reads; rows before those may be ``skip``ped."""
        return self._ring_t.size

    def skip(self, t: float) -> None:
        """A row at time ``t`` that a recorder keeping no rows will not need (before its window)."""
        self.rows_added += 1
        self.last_time = t

    def flush(self) -> None:
        if not self.keep_rows:
            self._in_block = 0
            return
        if self.in_memory:
            if self._in_block:
                self._blocks.append(self._block[:self._in_block].copy())
                self._block_texts += self._texts[:self._in_block]
                self.rows_written += self._in_block
                self._in_block = 0
            return
        if self._in_block == 0 or self._fh is None:
            return
        rows = self._block[:self._in_block].tolist()
        texts = self._texts[:self._in_block]
        self._in_block = 0
        if self._plain:
            self._write("".join(",".join(map(repr, r)) + "\n" for r in rows))
        else:
            self._write("".join(self._typed_line(r, x) for r, x in zip(rows, texts or [()] * len(rows))))
        self.rows_written += len(rows)
        self._flushed_at = clock.monotonic()

    def _typed_line(self, row: list[float], texts: tuple) -> str:
        fields = [repr(row[0])]
        strings = dict(zip(self._text_at, texts))
        for j, x in enumerate(row[1:]):
            if j in strings:
                fields.append(csv_quoted(strings[j]))
            elif j in self._whole_at:
                fields.append(str(int(x)))
            else:
                fields.append(repr(x))
        return ",".join(fields) + "\n"

    def _write(self, text: str) -> None:
        try:
            self._fh.write(text)
            self._fh.flush()
        except OSError as exc:
            self._cut_back()
            raise OutputError(f"cannot write {self.results}: {exc.strerror or exc} "
                              f"(the {max(self.rows_written - 1, 0)} steps written before are kept)") from None
        self._good_size += len(text.encode("utf-8")) if not text.isascii() else len(text)

    def _cut_back(self) -> None:
        """Cut a partly written file back to its last whole row (truncating frees space)."""
        try:
            self._fh.close()
        except OSError:
            pass
        self._fh = None
        try:
            os.truncate(self._results_part, self._good_size)
        except OSError:
            pass

    # --- after the run -------------------------------------------------------------------
    def _last(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The last ``n`` rows kept (times, harmonic columns), oldest first."""
        n = min(n, self.rows_added, self._ring_t.size)
        idx = (self.rows_added - n + np.arange(n)) % self._ring_t.size
        return self._ring_t[idx], self._ring[idx]

    def growth(self) -> dict[str, float]:
        """Per harmonic column, max |x| over the last period divided by max |x| over the one
        before (needs two whole periods; a periodic steady state gives about 1)."""
        k = self._per_period
        if not k or self.rows_added < 2 * k + 1:
            return {}
        _, v = self._last(2 * k + 1)
        v = v[:, :len(self.harmonic_columns)]
        before, last = np.abs(v[:k]).max(axis=0), np.abs(v[k:]).max(axis=0)
        return {name: float(b / a) if a > 0 else (math.inf if b > 0 else 1.0)
                for name, a, b in zip(self.harmonic_columns, before, last)}

    def last_period(self) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
        """The times and kept columns over the last whole period recorded (both ends), or None
        before a whole period."""
        k = self._per_period
        if not k or self.rows_added < k + 1:
            return None
        t, v = self._last(k + 1)
        return t, {name: v[:, j] for j, name in enumerate(self.kept_columns)}

    def harmonics(self, period: float, orders) -> dict:
        """Harmonics of the harmonic columns over the last whole period recorded."""
        if self.rows_added == 0 or not self._per_period:
            return {}
        t, v = self._last(self._per_period + 1)
        out = {}
        for j, name in enumerate(self.harmonic_columns):
            h = harmonics(t, v[:, j], period, orders)
            if h is not None:
                out[name] = h
        return out

    def finish(self, summary: dict) -> None:
        """Rows into results.csv, then summary.json; releases the folder. A write error is an
        OutputError after both files have been made as whole as they can be. In memory: the
        rows flushed, the summary kept."""
        if self.in_memory:
            self.flush()
            self.summary = summary
            return
        error = None
        try:
            self.flush()
        except OutputError as exc:
            error = exc
        try:
            if self._fh is not None:
                self._fh.flush()
                os.ftruncate(self._fh.fileno(), self._good_size)      # the reserved blocks beyond the rows
                self._fh.close()
                self._fh = None
            if self.keep_rows:
                os.replace(self._results_part, self.results)
        except OSError as exc:
            error = error or OutputError(f"cannot write {self.results}: {exc.strerror or exc}")
        try:
            text = summary_text(summary)
            fill_reserved(self._summary_part, self.summary_path, text)
        except OutputError as exc:
            error = error or exc
        fsync_dir(self.folder)
        self._lock.release()
        if error is not None:
            raise error

    def rows(self) -> tuple[np.ndarray, list[tuple]]:
        """In memory: every row kept, the time first (rows, 1 + columns), a String column's
        values NaN as ``read_results`` gives them, and the Strings of each row (``read_texts``)."""
        data = np.concatenate(self._blocks) if self._blocks else np.zeros((0, len(self.columns) + 1))
        if self._text_at:
            data[:, [1 + j for j in self._text_at]] = np.nan
        return data, list(self._block_texts)

    def _abandon(self) -> None:
        if self.in_memory:
            return
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None
        for p in (self._results_part, self._summary_part):
            try:
                p.unlink()
            except OSError:
                pass
        self._lock.release()


def summary_text(summary: dict) -> str:
    """summary.json's text: strict JSON (no NaN), numpy scalars as numbers."""
    return json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n"


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if hasattr(x, "isoformat"):              # a TOML date or time in the scenario's tables
        return x.isoformat()
    raise TypeError(type(x).__name__)


def csv_quoted(text: str) -> str:
    """A String value in results.csv: in double quotes, a quote doubled (RFC 4180), a line break
    written as the two characters \\n so that every row stays one line."""
    return '"' + text.replace("\\", "\\\\").replace("\n", "\\n").replace("\r", "\\r").replace('"', '""') + '"'


def read_results(folder: Path) -> tuple[list[str], np.ndarray]:
    """``(columns, data)`` of a run folder's results.csv (the time column first); a String
    column's values are NaN here (``read_texts`` gives them)."""
    path = Path(folder) / RESULTS
    with open(path) as fh:
        header = fh.readline().rstrip("\n").split(",")
        quoted = '"' in fh.readline()
    if quoted:
        rows = read_texts(folder)[1]
        data = np.array([[_number_or_nan(x) for x in r] for r in rows], dtype=float).reshape(len(rows), len(header))
    else:
        with warnings.catch_warnings():           # a header and no rows (a run that failed at once): no rows
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return header, data


def read_texts(folder: Path) -> tuple[list[str], list[list[str]]]:
    """``(columns, rows)`` of results.csv as written: every value a str, a String unquoted."""
    import csv
    with open(Path(folder) / RESULTS, newline="") as fh:
        rows = list(csv.reader(fh))
    unescape = {"\\n": "\n", "\\r": "\r", "\\\\": "\\"}
    fix = lambda x: re.sub(r"\\[nr\\]", lambda m: unescape[m.group()], x)   # noqa: E731
    return rows[0], [[fix(x) for x in r] for r in rows[1:]]


def _number_or_nan(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan
