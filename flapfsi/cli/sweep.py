"""``flapfsi sweep, sweep-plot``."""
from __future__ import annotations

from pathlib import Path

import flapfsi.api
from flapfsi.cli.common import count, library, output, progress, say


def cmd_sweep(args) -> int:
    from flapfsi.api.errors import SchedulerError
    from flapfsi.api.figures import sweep_plot
    out = output(args, args.sweep)
    with progress(f"sweep {Path(args.sweep).name}") as update:
        def report(c, elapsed, left):
            if update is not None:
                update(c["done"] + c["failed"], c["cases"] - c["skipped"], f"{c['failed']} failed" if c["failed"] else "")
        try:
            table = flapfsi.api.sweep(args.sweep, out, workers=args.workers, scheduler=args.scheduler, progress=report,
                                      retry_failed=not args.keep_failed, restart=args.restart,
                                      build_dir=library(args).build_root,
                                      announce=lambda text: say(f"{args.sweep}: {text}"))
        except SchedulerError as exc:
            say(f"flapfsi: {exc}")
            return 1
    counts = table.counts
    retried = f", {counts['retried']} failed before and retried" if counts["retried"] else ""
    print(f"{args.sweep}: {counts['cases']} cases ({counts['skipped']} already done{retried}), {counts['done']} run, "
          f"{counts['failed']} failed, {counts['wall_time_s']:.1f} s; table {out / 'results.csv'}")
    if counts["interrupted"]:
        say("flapfsi: sweep interrupted; the finished cases are kept, run the same command to go on")
        return 128 + (counts["signal"] or 2)
    if table.compared and counts["done"]:
        print(sweep_plot(out))
    return 0


def cmd_sweep_plot(args) -> int:
    from flapfsi.api.figures import advance_ratio_plot, sweep_plot
    print(advance_ratio_plot(Path(args.dir), library(args)) if args.x == "advance-ratio" else sweep_plot(Path(args.dir)))
    return 0


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a parameter sweep on Dask (local cluster, or --scheduler ADDRESS)")
    p.add_argument("sweep", help="sweep .toml file (docs/sweeps.md)")
    p.add_argument("--out", help="folder (default runs/<sweep>)")
    p.add_argument("--workers", type=count(1, 1024), help="local worker processes (default: the cores)")
    p.add_argument("--scheduler", help="address of a running dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--keep-failed", action="store_true", help="on resume, do not run again the cases that failed")
    p.add_argument("--restart", action="store_true",
                   help="discard the finished cases of a different study found in the output folder")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("sweep-plot", help="Fig. 9 of a sweep with a compared model, or a speed sweep (PNG)")
    p.add_argument("dir", help="sweep output folder")
    p.add_argument("--x", choices=["parameters", "advance-ratio"], default="parameters",
                   help="parameters: Fig. 9 (default); advance-ratio: |Q_k|, |q_k| of a sweep over kinematics.U")
    p.set_defaults(func=cmd_sweep_plot)
