"""``flapfsi ssp export, import``: the whole system as one SSP 1.0 archive (docs/ssp.md)."""
from __future__ import annotations

from pathlib import Path

import flapfsi.api
from flapfsi.api.archives import MASTERS, contents
from flapfsi.cli.common import add_wing_option, output, say, scenario


def cmd_export(args) -> int:
    sc = scenario(args)
    path = flapfsi.api.export_ssp(sc, output(args, args.scenario, ".ssp"), master=args.master,
                                  on_note=lambda text: say(f"flapfsi: note: {text}"))
    fmus, connections, values = contents(path)
    print(f"{path}: SSP 1.0 ({fmus} FMUs, {connections} connections, {values} parameter values"
          f"{'' if args.master == 'flapfsi' else ', for ' + args.master}); validated against the SSP 1.0 schemas")
    return 0


def cmd_import(args) -> int:
    flapfsi.api.import_ssp(args.ssp, args.out, step=args.step, build_dir=args.build_dir)   # it must load as written
    out = Path(args.out)
    print(f"{out}: scenario of {args.ssp} (FMUs in {out.with_name(out.stem + '_fmus')})")
    return 0


def register(sub) -> None:
    ssp = sub.add_parser("ssp", help="the whole system as one SSP 1.0 file, for other FMI tools")
    ssub = ssp.add_subparsers(dest="ssp_command", required=True)
    p = ssub.add_parser("export", help="write a scenario as an SSP 1.0 archive (FMUs, connections, parameters)")
    p.add_argument("scenario", help="scenario .toml file")
    p.add_argument("--out", help="the .ssp file (default runs/<scenario>.ssp)")
    p.add_argument("--for", dest="master", choices=MASTERS, default="flapfsi",
                   help="the master that will run it: flapfsi (default; the scenario as it is), or the "
                        "Jacobi variant that libcosim, ecos, fmpy and omsimulator step, with what each needs")
    add_wing_option(p)
    p.set_defaults(func=cmd_export)
    p = ssub.add_parser("import", help="write the scenario of an SSP archive (its FMUs extracted beside it)")
    p.add_argument("ssp", help=".ssp archive")
    p.add_argument("--out", required=True, help="scenario .toml to write")
    p.add_argument("--step", type=float, help="communication step in s, where the SSP gives none")
    p.set_defaults(func=cmd_import)
