"""SIGINT, SIGTERM and SIGHUP belong to the master, never to an FMU.

A Python exception raised by a signal handler while an FMU's Python code runs would cross the FMU
boundary (pythonfmu turns it into fmi2Fatal; a host may then crash). So while FMUs are live the
handlers only note the signal (``deferred``), and the stepping loop looks at ``pending()`` between
FMU calls. Elsewhere (set-up, reading, writing) a signal raises ``Interrupted`` at once, which the
command line turns into exit status 130 (SIGINT), 143 (SIGTERM) or 129 (SIGHUP: a closed terminal
or SSH session). Once a signal has been noted, further ones are ignored until the process ends:
a second Ctrl-C must not cut short the writing of what the first one saved.

Handlers are installed only in the main thread (Dask workers run cases in other threads; their
process's signals are the worker's business).
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM) + ((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ())


class Interrupted(KeyboardInterrupt):
    """A SIGINT or SIGTERM; ``exit_code`` is 128 + the signal number."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


_depth = 0            # nesting of handled()
_defer = 0            # nesting of deferred()
_pending: int | None = None
_previous: dict = {}


_received = False     # a signal came: the process is stopping, later ones are ignored


def _handler(signum, frame):
    global _pending, _received
    if _received:
        return
    _received = True
    if _defer > 0:
        _pending = _pending or signum
        return
    raise Interrupted(signum)


@contextmanager
def handled():
    """Install the master's handlers for the duration (re-entrant; main thread only)."""
    global _depth, _received
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth == 0:
        _received = False                   # a new command (or a script's next run) listens again
        for s in SIGNALS:
            _previous[s] = signal.signal(s, _handler)
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            for s, h in _previous.items():      # after a signal: ignore the rest while the process exits
                signal.signal(s, signal.SIG_IGN if _received else h)
            _previous.clear()


@contextmanager
def deferred():
    """While active, a signal is only noted (see ``pending``); no exception is raised."""
    global _defer
    _defer += 1
    try:
        yield
    finally:
        _defer -= 1


def pending() -> int | None:
    """The first signal noted while deferred, if any."""
    return _pending


def clear() -> int | None:
    """Forget (and return) the noted signal: the caller has acted on it."""
    global _pending
    signum, _pending = _pending, None
    return signum


def name(signum: int) -> str:
    return signal.Signals(signum).name
