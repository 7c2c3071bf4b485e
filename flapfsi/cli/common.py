"""What every command module shares: the one default-output rule, loading a scenario from the
arguments, the argument types, and the lines printed on stderr."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flapfsi.api.support import progress  # noqa: F401 - the one progress bar, for the command modules

RUNS = Path("runs")


def output(args, source, name: str = "") -> Path:
    """``--out``, else the one default rule: what is made from a run folder goes inside it
    (``<run>/<name>``); what is made from a file goes to ``runs/<file stem><name>``."""
    if getattr(args, "out", None):
        return Path(args.out)
    source = Path(source)
    if source.is_dir():
        return source / name
    return RUNS / (source.stem + name)


def library(args):
    from flapfsi.api.support import FlapFsiLibrary
    return FlapFsiLibrary(Path(args.build_dir))


def scenario(args, path=None):
    """The scenario ``args.scenario`` (or ``path``) with ``--wing`` and ``--data-dir``."""
    import flapfsi.api
    return flapfsi.api.load_scenario(path or args.scenario, wing=getattr(args, "wing", None),
                                     data_dirs=getattr(args, "data_dir", ()), build_dir=args.build_dir)


def plain(text: str) -> str:
    """``text`` with its control characters escaped, line by line: what a file, an FMU's log or a
    stored cache says reaches the terminal as text, never as an escape sequence."""
    from flapfsi.api.support import printable
    return "\n".join(printable(line) for line in str(text).split("\n"))


def say(text: str) -> None:
    """A line on stderr (warnings, notes, errors the command reports itself)."""
    print(plain(text), file=sys.stderr, flush=True)


def warn(text: str) -> None:
    say(f"flapfsi: warning: {text}")


def fail(text: str, code: int = 2) -> int:
    """``flapfsi: error: text`` and the exit status."""
    say(f"flapfsi: error: {text}")
    return code


def add_wing_option(p) -> None:
    p.add_argument("--wing", help="wing model .npz, instead of the scenario's [wing] file")
    p.add_argument("--data-dir", action="append", default=[], metavar="DIR",
                   help="a folder besides the scenario's own that the tables it names may lie in (repeatable)")


# --- argument types ---------------------------------------------------------------------------

def numbers(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def count(lo: int, hi: int):
    """A whole number from lo to hi."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected a whole number from {lo} to {hi}, got {value}")
        return value
    return parse


def counts(lo: int, hi: int):
    """Whole numbers from lo to hi separated by commas."""
    one = count(lo, hi)

    def parse(text: str) -> list[int]:
        values = [one(v.strip()) for v in text.split(",") if v.strip()]
        if not values:
            raise argparse.ArgumentTypeError(f"expected whole numbers separated by commas, got {text!r}")
        return values
    return parse


def panels(text: str) -> tuple[int, int]:
    """``--panels NC,NS``: chordwise and spanwise panel counts."""
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected CHORDWISE,SPANWISE panels, e.g. 6,16, got {text!r}")
    return count(1, 40)(parts[0]), count(2, 200)(parts[1])


def positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def mesh(text: str) -> list[int]:
    try:
        ns, nc = (int(v) for v in text.lower().split("x"))
        if ns < 1 or nc < 1:
            raise ValueError
        return [ns, nc]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SPANxCHORD cells such as 31x10, got {text!r}") from None
