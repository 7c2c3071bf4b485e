"""The ``flapfsi`` command."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .fmi import FmuError
from .master import Master, RunError
from .scenario import ScenarioError, load_scenario


def _library(args):
    from fmus.library import FlapFsiLibrary
    return FlapFsiLibrary(Path(args.build_dir))


def cmd_build(args) -> int:
    from fmus.build import build_fmus
    from fmus.library import DEFAULT_WING
    wing = Path(args.wing) if args.wing else DEFAULT_WING
    built = build_fmus(wing, Path(args.out))
    for name, path in built.items():
        print(f"{name:<11} {path}")
    print(f"wing        {wing}")
    return 0


def format_summary(summary: dict) -> str:
    t = summary["time"]
    wt = summary["wall_time"]
    lines = [f"{summary['title']} ({summary['scenario']})",
             f"  {t['steps']} steps of {t['step'] * 1e3:.4g} ms to t = {t['stop']:.6g} s, "
             f"{summary['coupling']['scheme']}, order {' -> '.join(summary['coupling']['order'])}",
             f"  wall time {wt['total_s']:.3f} s (stepping {wt['stepping_s']:.3f} s, "
             f"{wt['per_step_us']:.0f} us per step)"]
    harm = summary.get("harmonics") or {}
    if harm:
        orders = list(next(iter(harm.values()))["orders"])
        period = summary["period"]
        lines.append(f"  harmonics over the last wingbeat (t = {t['stop'] - period:.6g} .. "
                     f"{t['stop']:.6g} s); phase in rad:")
        head = f"  {'variable':<26}" + "".join(f"{'|X' + n + '|':>12}{'phase ' + n:>10}" for n in orders)
        lines.append(head)
        for name, h in harm.items():
            row = f"  {name:<26}"
            for n in orders:
                row += f"{h['orders'][n]['magnitude']:>12.4g}{h['orders'][n]['phase']:>10.3f}"
            lines.append(row)
    return "\n".join(lines)


def cmd_run(args) -> int:
    overrides = {"file": str(Path(args.wing).resolve())} if args.wing else None
    scenario = load_scenario(args.scenario, _library(args), overrides)
    out = Path(args.out) if args.out else Path("runs") / Path(args.scenario).stem
    result = Master(scenario).run(out)
    print(format_summary(result.summary))
    print(f"  results: {out / 'results.csv'}, {out / 'summary.json'}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="flapfsi", description=(
        "FMI co-simulation of flapping, flexible insect wings: kinematics, blade-element "
        "aerodynamics and a modal structure, each an FMU, stepped by a Python master."))
    parser.add_argument("--build-dir", default="build/fmus",
                        help="where built-in FMUs are built and looked up (default build/fmus)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the kinematics, BET and structure FMUs for a wing")
    p.add_argument("--wing", help="wing model .npz (default: the shipped hawkmoth wing)")
    p.add_argument("--out", default="build/fmus", help="output folder (default build/fmus)")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("run", help="run a scenario file and print its summary")
    p.add_argument("scenario", help="scenario .toml file")
    p.add_argument("--out", help="run folder for results.csv and summary.json (default runs/<scenario>)")
    p.add_argument("--wing", help="wing model .npz, instead of the scenario's [wing] file")
    p.set_defaults(func=cmd_run)

    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"flapfsi: scenario error: {exc}", file=sys.stderr)
        return 2
    except (RunError, FmuError) as exc:
        print(f"flapfsi: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:   # wing files and other bad input named by their own messages
        print(f"flapfsi: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
