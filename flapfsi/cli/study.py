"""``flapfsi analyze, stability-map, accuracy``."""
from __future__ import annotations

from pathlib import Path

import flapfsi.api
import flapfsi.orchestrator.interrupts as interrupts
from flapfsi.api.errors import RunInterrupted
from flapfsi.cli.common import add_wing_option, count, counts, fail, output, progress, say, scenario


def cmd_analyze(args) -> int:
    from flapfsi.api.tools import format_analysis, write_analysis
    result = flapfsi.api.analyze(scenario(args), args.harmonics)
    print(format_analysis(result))
    print(f"  {write_analysis(result, output(args, args.scenario, '_analysis'))}")
    return 0


def cmd_stability_map(args) -> int:
    from flapfsi.api.tools import map_stability
    info = map_stability(scenario(args), args.x, args.y, output(args, args.scenario, "_stability.png"), steps=args.steps)
    for k, frac in enumerate(info["unstable_fraction"]):
        print(f"mode {k + 1}: unstable on {100 * frac:.1f} % of the map")
    print(info["png"])
    return 0


def cmd_accuracy(args) -> int:
    if args.energy:
        return _energy_balance(args)
    if len(args.scenario) > 1:
        return fail("accuracy compares one scenario with its monolithic solution; several only with --energy")
    path = args.scenario[0]
    out = output(args, path, "_accuracy")
    try:
        with progress(f"accuracy {Path(path).name}") as update:
            study = flapfsi.api.accuracy(scenario(args, path), steps=args.steps or (25, 50, 100, 200, 400, 800),
                                         input_orders=args.orders, out=out, on_progress=update)
    except RunInterrupted as exc:
        from flapfsi.api.tools import write_study
        rows = getattr(exc, "rows", [])
        if rows:
            table, _ = write_study(rows, out, f"{Path(path).name}: co-simulation against the monolithic solution "
                                              "(interrupted)")
            print(table.read_text(), end="")
        say(f"flapfsi: accuracy study interrupted by {interrupts.name(exc.signum)}; "
            f"{len(rows)} finished refinements written" + (f" to {out}" if rows else ""))
        return exc.exit_code
    print(study.table.read_text(), end="")
    print(study.figure)
    return 0


def _energy_balance(args) -> int:
    scenarios = [scenario(args, path) for path in args.scenario]
    with progress("energy balance") as update:       # a ValueError (not one-way) is the dispatcher's one line
        study = flapfsi.api.energy_balance(scenarios, args.steps or (50, 100, 200, 400),
                                           output(args, args.scenario[0], "_energy"), on_progress=update)
    print(study.table.read_text(), end="")
    print(study.figure)
    return 0


def register(sub) -> None:
    p = sub.add_parser("analyze", help="harmonic balance and Floquet stability of a scenario's Eq. 18")
    p.add_argument("scenario")
    p.add_argument("--harmonics", type=count(1, 50), default=5, help="harmonics in the balance (default 5)")
    p.add_argument("--out", help="folder for analysis.json (default runs/<scenario>_analysis)")
    add_wing_option(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("stability-map", help="Floquet stability chart over two parameters (PNG)")
    p.add_argument("scenario")
    p.add_argument("--x", default="kinematics.f=5:130:126", help="NAME=START:STOP:COUNT[:deg] (default kinematics.f=5:130:126)")
    p.add_argument("--y", default="kinematics.alpha0=0:180:61:deg", help="the other axis (default kinematics.alpha0=0:180:61:deg)")
    p.add_argument("--steps", type=count(20, 100000), default=600, help="RK4 steps per wingbeat for the multipliers")
    p.add_argument("--out", help="PNG (default runs/<scenario>_stability.png)")
    add_wing_option(p)
    p.set_defaults(func=cmd_stability_map)

    p = sub.add_parser("accuracy", help="step-refinement study of co-simulation against the monolithic solution")
    p.add_argument("scenario", nargs="+", help="scenario .toml file (several with --energy)")
    p.add_argument("--steps", type=counts(7, 100000), default=None,
                   help="steps per wingbeat, each at least 7 (the 3w harmonic needs more than 6; "
                        "default 25,50,100,200,400,800; with --energy 50,100,200,400)")
    p.add_argument("--energy", action="store_true",
                   help="instead: the modes' energy balance (forcing power against dissipation) at each step, "
                        "for each scenario given (energy_balance.md and .png)")
    p.add_argument("--orders", type=counts(0, 2), default=[0, 1, 2],
                   help="structure input_order values to compare, 0, 1 or 2 (default 0,1,2)")
    p.add_argument("--out", help="folder for accuracy.md and accuracy.png (default runs/<scenario>_accuracy)")
    add_wing_option(p)
    p.set_defaults(func=cmd_accuracy)
