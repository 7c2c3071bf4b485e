"""``flapfsi wing build, show, check, import, plot``."""
from __future__ import annotations

from pathlib import Path

import flapfsi.api
from flapfsi.cli.common import count, mesh, numbers, output, say


def _warnings(path, wing) -> None:
    from flapfsi.api.tools import plausibility_warnings
    for text in plausibility_warnings(wing):
        say(f"{path}: warning: {text}")


def cmd_build(args) -> int:
    from flapfsi.api.support import DEFAULT_WING
    from flapfsi.api.tools import describe_wing as describe
    out = Path(args.out) if args.out else DEFAULT_WING      # regenerating the shipped wing is its purpose
    wing = flapfsi.api.build_wing(args.modes, out, adjust_frequencies=not args.keep_frequencies, mesh_cells=args.mesh)
    print(describe(wing, str(out)))
    return 0


def cmd_check(args) -> int:
    check = flapfsi.api.check_wing(args.file)
    if not check.ok:
        say(f"{args.file}: not a valid wing file:")
        for p in check.problems:
            say(f"  {p}")
        return 1
    wing = check.wing
    print(f"{args.file}: ok ({wing.x.size} nodes, {wing.n_modes} modes, span {wing.span * 1e3:.4g} mm, "
          f"mass {wing.mass * 1e6:.4g} mg)")
    for text in check.warnings:
        say(f"{args.file}: warning: {text}")
    return 0


def cmd_show(args) -> int:
    from flapfsi.api.tools import describe_wing as describe
    print(describe(flapfsi.api.load_wing(args.file), args.file))
    return 0


def cmd_import(args) -> int:
    from flapfsi.api.tools import describe_wing as describe
    wing = flapfsi.api.import_wing(args.csv, args.out, frequencies=args.frequencies, zeta=args.zeta,
                                   planform=args.planform, normalise=args.normalise, length_unit=args.length_unit,
                                   mass_unit=args.mass_unit, name=args.name, probes=args.probes)
    print(describe(wing, args.out))
    _warnings(args.out, wing)
    return 0


def cmd_plot(args) -> int:
    from flapfsi.api.tools import plot_wing as plot
    print(plot(flapfsi.api.load_wing(args.file), output(args, args.file, ".png"), n_strips=args.strips))
    return 0


def register(sub) -> None:
    wing = sub.add_parser("wing", help="build, show, check, import or plot wing model files")
    wsub = wing.add_subparsers(dest="wing_command", required=True)
    p = wsub.add_parser("build", help="regenerate the hawkmoth plate model (default: the shipped wing file)")
    p.add_argument("--modes", type=count(1, 20), default=2, help="number of modes (default 2: bending, torsion)")
    p.add_argument("--out", help="wing .npz to write (default scenarios/wings/hawkmoth.npz)")
    p.add_argument("--keep-frequencies", action="store_true",
                   help="keep the computed frequencies instead of setting 59 Hz and 75 Hz")
    p.add_argument("--mesh", type=mesh, default=[31, 10], help="cells along the span x chord (default 31x10)")
    p.set_defaults(func=cmd_build)
    p = wsub.add_parser("show", help="print a wing's geometry, modes, a_k, b_k and I_0")
    p.add_argument("file")
    p.set_defaults(func=cmd_show)
    p = wsub.add_parser("check", help="verify a wing file and say what is wrong")
    p.add_argument("file")
    p.set_defaults(func=cmd_check)
    p = wsub.add_parser("import", help="make a wing file from a CSV of nodes, masses and mode shapes")
    p.add_argument("csv", help="CSV with columns x,y,dm,phi_1,...,phi_n (docs/wings.md)")
    p.add_argument("--out", required=True, help="wing .npz to write")
    p.add_argument("--frequencies", type=numbers, help="natural frequencies [Hz], e.g. 59,75")
    p.add_argument("--zeta", type=numbers, help="modal damping ratios (one value for all, default 0.05)")
    p.add_argument("--planform", help="CSV with columns y,x_le,x_te (default: the nodes' extent)")
    p.add_argument("--normalise", action="store_true", help="mass-normalise the modes against dm")
    p.add_argument("--length-unit", choices=["m", "mm"],
                   help="unit of x, y (required unless the file has a '# length_unit: ...' line)")
    p.add_argument("--mass-unit", choices=["kg", "g", "mg"],
                   help="unit of dm (required unless the file has a '# mass_unit: ...' line)")
    p.add_argument("--name", default="", help="name stored in the wing file")
    p.add_argument("--probes", help="CSV with columns name,x,y (the nodes' length unit): where the structure FMU "
                   "reports the deflection W (default: leading edge, mid-chord, trailing edge at 90 %% span)")
    p.set_defaults(func=cmd_import)
    p = wsub.add_parser("plot", help="PNG of the planform, the strips and each mode shape")
    p.add_argument("file")
    p.add_argument("--out", help="PNG to write (default runs/<wing>.png)")
    p.add_argument("--strips", type=count(1, 2000), default=20, help="blade elements to draw (default 20)")
    p.set_defaults(func=cmd_plot)
