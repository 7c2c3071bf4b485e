"""The printed summary of a run (``flapfsi run``, ``flapfsi reference``): plain text, nothing else."""
from __future__ import annotations

from pathlib import Path


def format_summary(summary: dict) -> str:
    t = summary["time"]
    wt = summary["wall_time"]
    how = (f"{summary['coupling']['scheme']}, order {' -> '.join(summary['coupling']['order'])}"
           if summary.get("kind", "co-simulation") == "co-simulation" else "no FMI: " + summary["kind"])
    lines = [f"{summary['title']} ({summary['scenario']})",
             f"  {t['steps']} steps of {t['step'] * 1e3:.4g} ms to t = {t['stop']:.6g} s, {how}",
             (f"  wall time {wt['total_s']:.3f} s (stepping {wt['stepping_s']:.3f} s, "
              f"{wt['per_step_us']:.0f} us per step)" if wt.get("stepping_s") is not None
              else f"  wall time {wt['total_s']:.3f} s")]
    ended = summary.get("ended")
    end = t["stop"]
    if ended:
        end = t["reached"]
        said = f": {ended['log']}" if ended.get("log") else ""
        lines.append(f"  ended by {ended['by']} at t = {ended['time']:.6g} s (fmi2Terminated){said}"
                     + (f"; the last whole step ends at t = {end:.6g} s" if ended.get("inside_step") else ""))
    harm = summary.get("harmonics") or {}
    if harm:
        orders = list(next(iter(harm.values()))["orders"])
        period = summary["period"]
        lines.append(f"  harmonics over the last wingbeat (t = {end - period:.6g} .. "
                     f"{end:.6g} s); phase in rad:")
        est = (summary.get("error_estimate") or {}).get("harmonics", {})
        head = f"  {'variable':<26}" + "".join(f"{'|X' + n + '|':>12}{'phase ' + n:>10}"
                                              + (f"{'error ' + n + ' (order)':>22}" if est else "") for n in orders)
        lines.append(head)
        for name, h in harm.items():
            row = f"  {name:<26}"
            for n in orders:
                row += f"{h['orders'][n]['magnitude']:>12.4g}{h['orders'][n]['phase']:>10.3f}"
                if est:
                    row += f"{estimate_text(est.get(name, {}).get(n)):>22}"
            lines.append(row)
        if est:
            lines.append(f"  error: estimated relative error of X_n (magnitude and phase), from "
                         f"{', '.join(map(str, summary['error_estimate']['steps_per_wingbeat']))} steps per wingbeat")
    if summary.get("physical"):
        lines += format_physical(summary["physical"])
    return "\n".join(lines)


def format_physical(ph: dict) -> list[str]:
    """The physical results' lines of ``flapfsi run``'s printout: the fields of
    flapfsi.quantities.PhysicalSummary, as they say."""
    from flapfsi.api import PhysicalSummary
    return ["  physical results over the last wingbeat (one wing; forces in XYZ):",
            *PhysicalSummary.from_summary(ph).printed()]


def estimate_text(e: dict | None) -> str:
    if not e or e["absolute"] is None:
        return "not converging"
    if e["relative"] is None:
        return f"{e['absolute']:.2g} (abs)"
    return f"{100 * e['relative']:.2g} %" + (f" ({e['order']:.1f})" if e["order"] is not None else " (converged)")


def fmu_provenance(scenario, ssp: Path) -> list[str]:
    """What running an SSP trusts: its FMUs are programs, run with the user's rights."""
    from flapfsi.api.support import file_digest
    lines = [f"{ssp}: its {len(scenario.fmus)} FMUs are programs and run with your rights; run archives whose "
             f"source you trust. They are:"]
    for inst, fmu in scenario.fmus.items():
        md = fmu.model_description
        made = ", ".join(x for x in (md.generationTool, md.generationDateAndTime, md.author and f"author {md.author}") if x)
        lines.append(f"  {inst}: {md.modelName} ({Path(scenario.fmu_files[inst]).name}, sha256 "
                     f"{file_digest(scenario.fmu_files[inst])[:16]}{'; ' + made if made else ''})")
    return lines
