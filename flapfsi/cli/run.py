"""``flapfsi build, crosscheck, run, reference``."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import flapfsi.api
from flapfsi.api.errors import RunInterrupted
from flapfsi.cli.common import add_wing_option, output, progress, say, scenario, warn
from flapfsi.cli.summary import fmu_provenance, format_summary


def cmd_build(args) -> int:
    from flapfsi.api.support import DEFAULT_WING
    built = flapfsi.api.build_fmus(args.wing, args.out or args.build_dir, table=args.table,
                                   kinematics_table=args.kinematics_table)
    for name, path in built.items():
        print(f"{name:<11} {path}")
    print(f"wing        {args.wing or DEFAULT_WING}")
    return 0


def cmd_crosscheck(args) -> int:
    from flapfsi.api.tools import write_crosscheck
    with tempfile.TemporaryDirectory() as tmp:
        for role, folder in write_crosscheck(flapfsi.api.build_fmus(args.wing, tmp), Path(args.out)).items():
            print(f"{role:<11} {folder}")
    return 0


def cmd_run(args) -> int:
    if str(args.scenario).lower().endswith(".ssp"):
        # The archive's scenario and FMUs are kept in the run folder (its summary names them, and
        # its figures are drawn from them); runs/<archive>_ssp is not the scenario's own run.
        ssp = Path(args.scenario)
        out = output(args, ssp, "_ssp")
        made = [p for p in (out, out / "imported") if not p.exists()]
        try:
            sc = flapfsi.api.import_ssp(ssp, out / "imported" / (ssp.stem + ".toml"), build_dir=args.build_dir)
        except BaseException:             # a refused archive leaves nothing behind
            for folder in reversed(made):
                shutil.rmtree(folder, ignore_errors=True)
            raise
        say(f"flapfsi: note: {ssp} imported as {sc.file} (its FMUs beside it)")
        for line in fmu_provenance(sc, ssp):
            say(f"flapfsi: note: {line}")
        return _run(args, sc, out, archive=ssp)
    return _run(args, scenario(args), output(args, args.scenario))


def _run(args, sc, out: Path, archive: Path | None = None) -> int:
    for text in flapfsi.api.stability_warnings(sc):
        warn(f"{args.scenario}: {text}")
    if sc.auto_step is not None:
        auto = sc.auto_step
        if args.estimate_error:
            say("flapfsi: note: steps_per_wingbeat = \"auto\" estimates the error itself")
        say(f"flapfsi: steps_per_wingbeat = \"auto\": refining from {auto.first} until the estimated error of "
            f"{', '.join(auto.on)} is below {auto.tolerance:g}")
    estimate = args.estimate_error and sc.auto_step is None
    if estimate and not _has_harmonics(sc):
        warn(f"{args.scenario}: no harmonics in [output]: no error to estimate")
        estimate = False
    elif estimate:
        say("flapfsi: estimating the error: the run again at 1/2 and 1/4 of its step")
    with progress(f"run {Path(args.scenario).name}") as update:
        try:              # a RunError (the "auto" step not found too) is the dispatcher's one line
            summary = flapfsi.api.run(sc, out, estimate_error=estimate, on_warning=warn, on_progress=update).summary
        except RunInterrupted as exc:
            if estimate and _completed(out):
                say(f"flapfsi: {exc}")
                say(f"flapfsi: error estimate abandoned; the run itself is complete in {out}")
                return exc.exit_code
            raise
    if archive is not None:               # the run was of an archive: its summary says which
        from flapfsi.api.support import SUMMARY, summary_text, write_atomic
        summary = {**summary, "archive": str(archive.resolve())}
        write_atomic(out / SUMMARY, summary_text(summary))
        print(f"{archive}: SSP archive, imported as {sc.file}")
    print(format_summary(summary))
    if "auto_step" in summary:
        a = summary["auto_step"]
        print(f"  step chosen: {a['steps_per_wingbeat']} steps per wingbeat (estimated error "
              f"{a['estimated_error']:.2g}, tolerance {a['tolerance']:g}; tried "
              f"{', '.join(str(t['steps_per_wingbeat']) for t in a['refinements'])})")
    print(f"  results: {out / 'results.csv'}, {out / 'summary.json'}")
    return 0


def _has_harmonics(sc) -> bool:
    return bool(sc.harmonics)


def _completed(out: Path) -> bool:
    """The run itself completed (the interrupt came in the error estimate's runs)."""
    import json
    try:
        return json.loads((out / "summary.json").read_text()).get("status") == "completed"
    except (OSError, ValueError):
        return False


def cmd_reference(args) -> int:
    out = output(args, args.scenario, "_reference")
    with progress(f"reference {Path(args.scenario).name}") as update:
        result = flapfsi.api.reference(scenario(args), out, on_progress=update)
    print(format_summary(result.summary))
    print(f"  results: {out / 'results.csv'}, {out / 'summary.json'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("build", help="build the kinematics, BET, table and structure FMUs for a wing")
    p.add_argument("--wing", help="wing model .npz (default: the shipped hawkmoth wing)")
    p.add_argument("--table", help="aerodynamic table to ship in the table FMU as its default")
    p.add_argument("--kinematics-table", help="kinematics table to ship in the kinematics driver (used when its "
                                              "table parameter is empty)")
    p.add_argument("--out", help="output folder (default: --build-dir)")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("crosscheck", help="write reference results of each FMU in the FMI cross-check layout")
    p.add_argument("--wing", help="wing model .npz (default: the shipped hawkmoth wing)")
    p.add_argument("--out", default="build/crosscheck", help="output folder (default build/crosscheck)")
    p.set_defaults(func=cmd_crosscheck)

    p = sub.add_parser("run", help="run a scenario file (or an SSP archive) and print its summary")
    p.add_argument("scenario", help="scenario .toml file, or an .ssp archive (docs/ssp.md)")
    p.add_argument("--out", help="run folder for results.csv and summary.json (default runs/<scenario>)")
    p.add_argument("--estimate-error", action="store_true",
                   help="repeat the run at 1/2 and 1/4 of the step and report each harmonic's estimated "
                        "error (Richardson, with the observed order) in the summary")
    add_wing_option(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("reference", help="solve a one-way scenario's equations directly (no FMI), "
                                         "writing the same results and summary as a run")
    p.add_argument("scenario", help="scenario .toml file (built-in kinematics, bet and structure FMUs)")
    p.add_argument("--out", help="folder (default runs/<scenario>_reference)")
    add_wing_option(p)
    p.set_defaults(func=cmd_reference)
