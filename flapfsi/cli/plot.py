"""``flapfsi plot, animate, report``."""
from __future__ import annotations

from pathlib import Path

from flapfsi.cli.common import count, fail, library, output, positive, progress


def cmd_plot(args) -> int:
    from flapfsi.api.figures import FigureError, plot_physical, plot_runs, plot_spanwise
    out = output(args, args.runs[0], "figures")
    formats = ("png", "svg") if args.svg else ("png",)
    try:
        if args.spanwise:
            written = [p for run in args.runs
                       for p in plot_spanwise(run, out if len(args.runs) == 1 else out / Path(run).name, formats,
                                              uvlm=args.uvlm)]
        elif args.physical:
            written = plot_physical(args.runs, out, formats)
        else:
            written = plot_runs(args.runs, out, formats)
    except FigureError as exc:
        return fail(str(exc))
    for path in written:
        print(f"  {path}")
    return 0


def cmd_animate(args) -> int:
    from flapfsi.api.figures import FigureError, animate
    from flapfsi.cli.common import warn
    try:
        path = animate(args.run, output(args, args.run, "figures/wing.gif"), scale=args.scale, frames=args.frames,
                       on_warning=warn)
    except FigureError as exc:
        return fail(str(exc))
    print(f"  {path} (deformation x {args.scale:g}, rigid motion to scale)")
    return 0


def cmd_report(args) -> int:
    from flapfsi.api.figures import build_report
    with progress("report: runs and studies") as update:
        path = build_report(Path(args.out), library(args), reuse=not args.rerun, on_progress=update,
                            sweep=Path(args.sweep) if args.sweep else None,
                            **({"scenarios": Path(args.scenarios)} if args.scenarios else {}))
    print(f"  {path} (open it in any browser; its table is in {path.with_name('report.json')})")
    return 0


def register(sub) -> None:
    p = sub.add_parser("plot", help="figures of one or more runs over the last wingbeat (the paper's Figs. 6, 7, "
                                    "10, 11 and the harmonics), each with a CSV of the plotted data")
    p.add_argument("runs", nargs="+", help="run folders (results.csv, summary.json); overlaid, the first is the "
                                           "reference that responses are normalised by")
    p.add_argument("--out", help="folder for the figures (default <first run>/figures)")
    p.add_argument("--svg", action="store_true", help="SVG as well as PNG")
    p.add_argument("--spanwise", action="store_true", help="the spanwise load instead (paper Fig. 8): dF_N(r) "
                   "over a half wingbeat and the time-averaged force centre r_F (runs of scenarios/hover_spanwise.toml)")
    p.add_argument("--physical", action="store_true", help="what the wing does instead: tip deflection, elastic "
                   "twist, lift and horizontal force, aerodynamic and inertial power (physical.png)")
    p.add_argument("--uvlm", help="with --spanwise: a UVLM table (flapfsi table from-uvlm) whose spanwise load is "
                   "drawn beside the BET's")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("animate", help="the deforming wing over a run's last wingbeat in XYZ, as a GIF (or an MP4 "
                                       "where ffmpeg exists)")
    p.add_argument("run", help="run folder (results.csv, summary.json) of a wing scenario")
    p.add_argument("--out", help="file to write, .gif or .mp4 (default <run>/figures/wing.gif)")
    p.add_argument("--scale", type=positive, default=1.0,
                   help="magnification of the elastic deformation (default 1: true to scale, like the rigid motion)")
    p.add_argument("--frames", type=count(2, 400), default=50, help="frames over the wingbeat (default 50)")
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("report", help="one self-contained HTML page of the paper's Sec. 3 comparisons beside ours")
    p.add_argument("--out", default="runs/report", help="folder for report.html, its runs and figures (default runs/report)")
    p.add_argument("--rerun", action="store_true", help="run the scenarios again even where completed runs are there")
    p.add_argument("--sweep", help="a finished sweep folder with a compared model (scenarios/sensitivity.toml): "
                                   "its Fig. 9 joins the page")
    p.add_argument("--scenarios", metavar="DIR", help="folder of the hover scenarios the report runs (hover.toml, "
                                                      "hover_vacuum.toml, hover_cfd_table.toml, hover_spanwise.toml, "
                                                      "hover_bilateral.toml; default: the shipped ones)")
    p.set_defaults(func=cmd_report)
