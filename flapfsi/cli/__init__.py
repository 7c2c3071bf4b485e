"""The ``flapfsi`` command: a thin shell over the Python API (flapfsi.api).

One module per command group (argument parsing and printing only), each with ``register(sub)``
adding its subcommands, every one dispatched by ``set_defaults(func=...)``; this module turns
the errors a user can cause into one line and an exit status."""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

import flapfsi.orchestrator.interrupts as interrupts  # light: the rest is imported with the handlers on


def main(argv=None) -> int:
    try:
        with interrupts.handled():      # from the start: Ctrl-C while numpy and fmpy load is no traceback
            args = _arguments(argv)
    except interrupts.Interrupted as exc:
        print(f"flapfsi: interrupted by {exc}", file=sys.stderr)
        return exc.exit_code
    try:
        return _dispatch(args)
    except BrokenPipeError:               # `flapfsi ... | head`: the reader went away; say nothing
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except OSError:
            pass
        return 0
    except Exception as exc:  # noqa: BLE001 - a bug: one line for the user, the details in a file
        report = Path(tempfile.gettempdir()) / f"flapfsi-error-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.txt"
        try:
            report.write_text(f"flapfsi {' '.join(sys.argv[1:] if argv is None else argv)}\n\n"
                              + "".join(traceback.format_exception(exc)))
            where = f"full report in {report}"
        except OSError:
            where = "no report could be written"
        print(f"flapfsi: internal error: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} "
              f"({where}; please report it)", file=sys.stderr)
        return 70


def console() -> None:
    """The ``flapfsi`` command: ``main``, and once it has returned a late Ctrl-C or SIGTERM (while
    the interpreter shuts down) changes nothing: what the command did is done."""
    import signal
    code = main()
    for s in interrupts.SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    sys.exit(code)


def _arguments(argv):
    from flapfsi.api.support import DEFAULT_BUILD
    from flapfsi.cli import kinematics, plot, run, ssp, study, sweep, table, wing
    parser = argparse.ArgumentParser(prog="flapfsi", description=(
        "FMI co-simulation of flapping, flexible insect wings: kinematics, blade-element "
        "aerodynamics and a modal structure, each an FMU, stepped by a Python master."))
    parser.add_argument("--build-dir", default=str(DEFAULT_BUILD),
                        help=f"where built-in FMUs are built and looked up, from any folder (default {DEFAULT_BUILD})")
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (kinematics, run, study, table, sweep, wing, ssp, plot):
        group.register(sub)
    return parser.parse_args(argv)


def _dispatch(args) -> int:
    """Run the subcommand; the errors a user can cause become one line and an exit status."""
    from flapfsi.api.errors import FmuError, OutputError, RunError, RunInterrupted, ScenarioError, SspError
    from flapfsi.cli.common import say
    try:
        with interrupts.handled():
            return args.func(args)
    except ScenarioError as exc:
        say(f"flapfsi: scenario error: {exc}")
        return 2
    except RunInterrupted as exc:
        say(f"flapfsi: {exc}")
        return exc.exit_code
    except (RunError, FmuError, OutputError) as exc:
        say(f"flapfsi: {exc}")
        return 1
    except SspError as exc:
        say(f"flapfsi: SSP error: {exc}")
        return 2
    except interrupts.Interrupted as exc:
        say(f"flapfsi: interrupted by {exc}")
        return exc.exit_code
    except ValueError as exc:   # wing files and other bad input named by their own messages
        say(f"flapfsi: error: {exc}")
        return 2
    except OSError as exc:      # a path that is a file where a folder is needed, a full or read-only disk
        where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f) or "a file"
        why = "a file is in the way where a folder is needed" if isinstance(exc, (FileExistsError, NotADirectoryError)) \
            else exc.strerror or str(exc)
        say(f"flapfsi: error: {where}: {why}")
        return 1
    except KeyboardInterrupt:
        print("flapfsi: interrupted", file=sys.stderr)
        return 130
