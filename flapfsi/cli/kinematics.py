"""``flapfsi kinematics check, plot, from-fourier``."""
from __future__ import annotations

from pathlib import Path

from flapfsi.cli.common import count, output, positive


def cmd_check(args) -> int:
    from flapfsi.api.tools import describe_kinematics as describe
    print(describe(args.file, args.f))
    return 0


def cmd_plot(args) -> int:
    from flapfsi.api.tools import load_kinematics
    from flapfsi.api.tools import plot_kinematics as plot
    kin, label = load_kinematics(args.file, args.f)
    print(plot(kin, label, output(args, args.file, ".png")))
    return 0


def cmd_from_fourier(args) -> int:
    from flapfsi.api.support import read_toml
    from flapfsi.api.tools import fourier_from_file, write_kinematics_table
    k = fourier_from_file(args.file)
    source = read_toml(Path(args.file)).get("source", f"Fourier coefficients in {Path(args.file).name}")
    print(write_kinematics_table(args.out, k, str(source), samples=args.samples))
    return 0


def register(sub) -> None:
    kin = sub.add_parser("kinematics", help="check and plot kinematics; Fourier coefficients to a table")
    ksub = kin.add_subparsers(dest="kinematics_command", required=True)
    p = ksub.add_parser("check", help="read a kinematics table (degrees) and say what is wrong")
    p.add_argument("file")
    p.add_argument("--f", type=positive, default=25.0, help="flap frequency [Hz] (default 25)")
    p.set_defaults(func=cmd_check)
    p = ksub.add_parser("plot", help="PNG of the angles and Omega over one wingbeat (table, coefficients or scenario)")
    p.add_argument("file", help="kinematics table .csv, Fourier coefficient .toml, or scenario .toml")
    p.add_argument("--f", type=positive, help="flap frequency [Hz] of a table (default 25)")
    p.add_argument("--out", help="PNG (default runs/<file>.png)")
    p.set_defaults(func=cmd_plot)
    p = ksub.add_parser("from-fourier", help="turn published Fourier coefficients (.toml) into a kinematics table")
    p.add_argument("file", help="TOML: f, source, [alpha] [beta] [gamma] with mean and harmonics (docs/kinematics.md)")
    p.add_argument("--out", required=True, help="kinematics table .csv to write")
    p.add_argument("--samples", type=count(8, 100000), default=200, help="samples per wingbeat (default 200)")
    p.set_defaults(func=cmd_from_fourier)
