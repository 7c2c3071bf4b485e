"""The progress bar for long work on a terminal (rich), the only one: nothing at all when stderr is
not a terminal (pipes, CI, log files), so output stays what it was."""
from __future__ import annotations

import contextlib
import sys


@contextlib.contextmanager
def progress(description: str, stream=None):
    """Yields ``update(done, total, note="")`` (or None off a terminal) for the work inside the
    block; ``note`` is shown after the bar (a sweep's failed cases)."""
    stream = sys.stderr if stream is None else stream
    if not stream.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                   TextColumn("{task.fields[note]}"), console=Console(file=stream), transient=True)
    task = bar.add_task(description, total=None, note="")
    with bar:
        yield lambda done, total, note="": bar.update(task, completed=done, total=total, note=note)
