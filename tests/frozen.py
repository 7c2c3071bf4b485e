"""Results frozen from main before issue 48's refactoring (the system model, the aerodynamic
protocol, typed results): every number a run, a study, a table, a sweep or the report gives, on
short runs of the shipped scenarios. ``compute`` makes them; ``tests/frozen_results.json`` keeps
them as they were; tests/test_frozen.py requires them equal, bit for bit.

Refreeze only for a change that is meant to change a result, and say so in its commit:
``.venv/bin/python -m tests.frozen`` rewrites the file.
"""
from __future__ import annotations

import csv
import hashlib
import json
import sys
import tempfile
from pathlib import Path

FROZEN = Path(__file__).with_name("frozen_results.json")
RUNS = ("hover", "hover_vacuum", "hover_bilateral", "hover_bilateral_explicit", "forward_flight",
        "hover_cfd_table", "hover_uvlm", "hover_spanwise", "hover_measured")
WINGBEATS = 3


def _digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _plain(x):
    """JSON's view of a value (tuples as lists, numpy scalars as numbers, complex as pairs)."""
    return json.loads(json.dumps(x, default=lambda v: [v.real, v.imag] if isinstance(v, complex) else v.item()))


def _run_numbers(run) -> dict:
    s = run.summary
    return {"results_sha256": _digest(run.folder / "results.csv"), "status": s["status"],
            "harmonics": s.get("harmonics"), "physical": s.get("physical")}


def compute(work: Path, build_dir: Path) -> dict:
    """Every frozen number, computed into ``work`` with the FMUs built in ``build_dir``."""
    import flapfsi.api as api
    from flapfsi import paper_report, tables
    from flapfsi.library import SCENARIOS
    out: dict = {"runs": {}}
    runs = {}
    for name in RUNS:
        sc = api.load_scenario(SCENARIOS / f"{name}.toml", build_dir=build_dir).with_wingbeats(WINGBEATS)
        runs[name] = api.run(sc, work / name)
        out["runs"][name] = _run_numbers(runs[name])
    hover = api.load_scenario(SCENARIOS / "hover.toml", build_dir=build_dir).with_wingbeats(WINGBEATS)
    reference = api.reference(hover, work / "reference")
    out["reference"] = _run_numbers(reference)
    analysis = api.analyze(hover)
    out["analysis"] = _plain({k: v for k, v in analysis.items() if k != "scenario"})   # (a path of this checkout)
    for form in ("modal", "distributed"):
        table = tables.from_run(work / "hover", work / f"frozen_{form}.csv", form=form)
        rows = [line for line in table.path.read_text().splitlines() if not line.startswith("# description")]
        out[f"table_{form}_sha256"] = hashlib.sha256("\n".join(rows).encode()).hexdigest()   # (its text names the run's folder)
        out[f"table_{form}_deviation"] = table.deviation
    summaries = {key: runs[name].summary for key, name in paper_report.SCENARIOS.items()}
    from flapfsi.figures import read_table
    from flapfsi.figures_spanwise import plot_spanwise
    plot_spanwise(work / "hover_spanwise", work / "spanwise")
    spanwise = read_table(work / "spanwise" / "spanwise.csv")
    summaries["spanwise_r_F_cm"] = 100 * float(spanwise["r_F [m] (time-averaged)"][0])
    out["spanwise_sha256"] = _digest(work / "spanwise" / "spanwise.csv")
    wing = api.load_wing(SCENARIOS / "wings" / "hawkmoth.npz")
    from flapfsi.system import roles_of
    roles = {key: roles_of(runs[name].scenario) for key, name in paper_report.SCENARIOS.items()}
    out["report"] = _plain({"comparisons": paper_report.comparisons(summaries, wing, analysis, roles),
                            "physical": paper_report.physical_rows(summaries)})
    base = work / "sweep_base.toml"
    base.write_text((SCENARIOS / "forward_flight.toml").read_text().replace(
        "wings/", str(SCENARIOS / "wings") + "/").replace("wingbeats = ", "wingbeats = 2 # "))
    sweep_file = work / "sweep.toml"
    sweep_file.write_text(f'base = "{base}"\n[sweep]\nmode = "one-at-a-time"\n[sweep.parameters]\n'
                          '"kinematics.U" = [[-0.94, 0.0, -0.342], [-1.88, 0.0, -0.684]]\n')
    table = api.sweep(sweep_file, work / "sweep", workers=1, build_dir=build_dir)
    with open(table.folder / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    timing = ("wall", "time_s", "stepping", "worker", "started", "finished", "host")
    out["sweep"] = [{k: v for k, v in row.items() if not any(t in k for t in timing)} for row in rows]
    return out


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="flapfsi_freeze_") as tmp:
        numbers = compute(Path(tmp) / "work", Path(tmp) / "build")
    FROZEN.write_text(json.dumps(numbers, indent=1, sort_keys=True) + "\n")
    print(f"{FROZEN}: {len(json.dumps(numbers))} characters")
    return 0


if __name__ == "__main__":
    sys.exit(main())
