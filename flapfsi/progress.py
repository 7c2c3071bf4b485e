"""A progress bar for long work on a terminal (rich); nothing at all when stderr is not a terminal
(pipes, CI, log files), so output stays what it was."""
from __future__ import annotations

import contextlib
import sys


@contextlib.contextmanager
def progress(description: str, stream=None):
    """Yields ``update(done, total)`` (or None off a terminal) for the work inside the block."""
    stream = sys.stderr if stream is None else stream
    if not stream.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn
    bar = Progress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), TimeRemainingColumn(),
                   console=Console(file=stream), transient=True)
    task = bar.add_task(description, total=None)
    with bar:
        yield lambda done, total: bar.update(task, completed=done, total=total)
