"""``flapfsi table from-run, import, paper, check`` and ``flapfsi compare`` (``table from-uvlm``
is in flapfsi.cli.uvlm)."""
from __future__ import annotations

from pathlib import Path

from flapfsi.cli import uvlm
from flapfsi.cli.common import count, library, output, positive


def _wing(args):
    from flapfsi.api.support import DEFAULT_WING, WingModel
    return WingModel.load(Path(args.wing) if getattr(args, "wing", None) else DEFAULT_WING)


def _describe(path: Path, wing) -> None:
    from flapfsi.api.tables import read_table
    t = read_table(path, wing)
    print(f"{path}: {t.form} table, {t.fractions.size - 1} instants per wingbeat, {t.n_modes} modes"
          + ("" if t.F_N is not None else ", no F_N"))


def cmd_from_run(args) -> int:
    from flapfsi.api.tables import from_run
    frozen = from_run(args.run_dir, output(args, args.run_dir, f"table_{args.form}.csv"), args.form, library=library(args))
    print(f"{frozen.path}: {frozen.form} table, {frozen.instants} instants per wingbeat, {frozen.n_modes} modes; "
          f"replays the run's Q to {frozen.deviation:.2g} (relative)")
    return 0


def cmd_import(args) -> int:
    from flapfsi.api.tables import import_cfd
    wing = _wing(args)
    _describe(import_cfd(args.csv, args.out, wing, n_strips=args.strips, chordwise=args.chordwise, period=args.period),
              wing)
    return 0


def cmd_paper(args) -> int:
    from flapfsi.api.tables import paper_table
    _describe(paper_table(args.out), _wing(args))
    return 0


def cmd_check(args) -> int:
    _describe(Path(args.file), _wing(args))
    return 0


def cmd_compare(args) -> int:
    from flapfsi.api.tables import compare
    print(compare(args.run_a, args.run_b, *args.more))
    return 0


def register(sub) -> None:
    table = sub.add_parser("table", help="make and check aerodynamic tables for the table FMU")
    tsub = table.add_subparsers(dest="table_command", required=True)
    p = tsub.add_parser("from-run", help="freeze the last wingbeat of a BET run into a table")
    p.add_argument("run_dir")
    p.add_argument("--form", choices=["modal", "distributed"], default="modal")
    p.add_argument("--out", help="table CSV (default RUN_DIR/table_<form>.csv)")
    p.set_defaults(func=cmd_from_run)
    p = tsub.add_parser("import", help="sum a CFD export of element forces into the strips of a distributed table")
    p.add_argument("csv", help="CSV with columns time (or wingbeat_fraction), x, y, F_N (docs/tables.md)")
    p.add_argument("--out", required=True)
    p.add_argument("--wing", help="wing model .npz (default: the shipped hawkmoth wing)")
    p.add_argument("--strips", type=count(1, 2000), default=20, help="spanwise strips (default 20, as BET)")
    p.add_argument("--chordwise", type=count(1, 100), default=1, help="chordwise segments per strip (default 1)")
    p.add_argument("--period", type=positive, help="wingbeat period [s] of a 'time' column")
    p.set_defaults(func=cmd_import)
    uvlm.register(tsub)
    p = tsub.add_parser("paper", help="write the modal table rebuilt from the paper's Table 4 (CFD)")
    p.add_argument("--out", default="scenarios/tables/paper_table4_cfd.csv")
    p.set_defaults(func=cmd_paper)
    p = tsub.add_parser("check", help="read a table against a wing and say what is wrong")
    p.add_argument("file")
    p.add_argument("--wing", help="wing model .npz (default: the shipped hawkmoth wing)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("compare", help="Table 4 for two or more runs: Q_1, Q_2 at w and 3w, each against the last")
    p.add_argument("run_a", help="run folder (e.g. BET)")
    p.add_argument("run_b", help="run folder (e.g. UVLM table; with two runs, the reference)")
    p.add_argument("more", nargs="*", help="more run folders; the last is the reference (e.g. CFD table)")
    p.set_defaults(func=cmd_compare)
