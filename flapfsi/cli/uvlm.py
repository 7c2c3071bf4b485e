"""``flapfsi table from-uvlm``: a distributed table from Ptera Software's UVLM (docs/uvlm.md)."""
from __future__ import annotations

from pathlib import Path

from flapfsi.cli.common import add_wing_option, count, fail, panels, positive, say, scenario

NEEDS_PTERA = "table from-uvlm needs Ptera Software: pip install 'flapfsi[uvlm]' (pterasoftware>=5.1,<6)"


def cmd_from_uvlm(args) -> int:
    import importlib.util

    # Found, not imported: importing it takes 2.4 s, which a table from the cache does not need.
    if importlib.util.find_spec("pterasoftware") is None:
        return fail(NEEDS_PTERA)
    from flapfsi.api.tables import UvlmSettings, case_from_scenario, make_table
    sc = scenario(args)
    nc, ns = args.panels
    settings = UvlmSettings(chordwise=nc, spanwise=ns, wingbeats=args.wingbeats, steps_per_wingbeat=args.steps,
                            advance_ratio=args.advance_ratio, wake_wingbeats=args.wake_wingbeats,
                            free_wake=not args.prescribed_wake, tolerance=args.tolerance).check()
    case = case_from_scenario(sc)
    cache = None if args.no_cache else Path(args.build_dir).parent / "uvlm-cache"
    try:
        made = make_table(case, settings, Path(args.out), cache, allow_long=args.allow_long,
                          on_estimate=lambda s: print(f"  solving: about {s:.3g} s on a machine like "
                                                      "docs/benchmarks.md's", flush=True))
    except ImportError as exc:           # installed, but it does not import
        return fail(f"{NEEDS_PTERA}; importing it failed: {exc}")
    print(f"{made.path}: distributed table, {ns * nc} panels x {settings.steps_per_wingbeat} instants "
          f"({'from the cache' if made.cached else f'solved in {made.seconds:.1f} s'})")
    print(f"  {made.note}")
    print(f"  spanwise force centre r_F = {100 * made.r_F:.3g} cm; last wingbeat against the one before: "
          f"{100 * made.change:.3g} % (tolerance {100 * settings.tolerance:g} %)")
    if not made.periodic:
        say(f"flapfsi: the UVLM loads are not periodic after {settings.wingbeats} wingbeats "
            f"({100 * made.change:.3g} % > {100 * settings.tolerance:g} %): run more --wingbeats"
            + ("" if args.keep_unperiodic else " (the table is written; --keep-unperiodic to accept it)"))
        return 0 if args.keep_unperiodic else 1
    return 0


def register(tsub) -> None:
    p = tsub.add_parser("from-uvlm", help="distributed loads of a scenario's wing and kinematics from Ptera "
                        "Software's unsteady vortex-lattice method (docs/uvlm.md)")
    p.add_argument("scenario", help="a one-way BET scenario (its wing, kinematics, air; e.g. scenarios/hover.toml)")
    p.add_argument("--out", required=True, help="table CSV to write")
    p.add_argument("--panels", type=panels, default=(6, 16), help="chordwise,spanwise panels (default 6,16)")
    p.add_argument("--wingbeats", type=count(2, 60), default=5, help="wingbeats solved; the last is the table (default 5)")
    p.add_argument("--steps", type=count(12, 400), default=40, help="time steps per wingbeat (default 40)")
    p.add_argument("--advance-ratio", type=positive, default=0.05,
                   help="hover only: the small axial free stream Ptera needs, as V / (2 Phi f R) (default 0.05)")
    p.add_argument("--wake-wingbeats", type=count(0, 60), default=2, help="wake kept, in wingbeats (0: all; default 2)")
    p.add_argument("--prescribed-wake", action="store_true", help="wake convected by the free stream only (faster)")
    p.add_argument("--tolerance", type=positive, default=0.03,
                   help="periodicity: last wingbeat's harmonics against the one before (default 0.03)")
    p.add_argument("--keep-unperiodic", action="store_true", help="exit 0 even if the loads are not yet periodic")
    p.add_argument("--no-cache", action="store_true", help="solve again even if this case was solved before")
    p.add_argument("--allow-long", action="store_true", help="solve even if the estimate is beyond 2 hours")
    add_wing_option(p)
    p.set_defaults(func=cmd_from_uvlm)
