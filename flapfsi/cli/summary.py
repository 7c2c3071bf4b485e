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
    """The physical results' lines of ``flapfsi run``'s printout."""
    lines = ["  physical results over the last wingbeat (one wing; forces in XYZ):"]
    if "force" in ph:
        f = ph["force"]
        lines.append("    force F = R F_w    mean (" + ", ".join(f"{1e3 * x:.3g}" for x in f["mean_N"])
                     + ") mN, |mean| " + f"{1e3 * f['magnitude_of_mean_N']:.3g} mN, peak |F| {1e3 * f['peak_magnitude_N']:.3g} mN")
    if "lift" in ph:
        lift = ph["lift"]
        text = (f"    lift (F . up, up = ({', '.join(f'{u:g}' for u in lift['up'])}))  mean {1e3 * lift['mean_N']:.3g} mN, "
                f"max {1e3 * lift['max_N']:.3g}, min {1e3 * lift['min_N']:.3g} mN")
        if "weight_support" in lift:
            text += (f"; two wings carry {100 * lift['weight_support']:.0f} % of the weight of "
                     f"{1e3 * lift['body_mass_kg']:.3g} g ({1e3 * lift['weight_N']:.3g} mN)")
        lines.append(text)
    if "power" in ph:
        p = ph["power"]
        if "aero_mean_W" in p:
            text = (f"    aerodynamic power  mean {1e3 * p['aero_mean_W']:.3g} mW, max {1e3 * p['aero_max_W']:.3g}, "
                    f"min {1e3 * p['aero_min_W']:.3g} mW")
            if "aero_specific_W_per_kg" in p:
                text += f" ({p['aero_specific_W_per_kg']:.3g} W/kg of body mass, two wings)"
            lines.append(text)
        if "inertial_mean_W" in p:
            lines.append(f"    inertial power     mean {1e3 * p['inertial_mean_W']:.2g} mW, max "
                         f"{1e3 * p['inertial_max_W']:.3g}, min {1e3 * p['inertial_min_W']:.3g} mW, mean of its positive part "
                         f"{1e3 * p['inertial_positive_mean_W']:.3g} mW")
    if "deformation" in ph:
        d = ph["deformation"]
        lines.append(f"    tip deflection     max {d['tip_max_deflection_mm']:.3g} mm at x = "
                     f"{1e3 * d['tip_max_point_m'][0]:.3g} mm, min {d['tip_min_deflection_mm']:.3g} mm at x = "
                     f"{1e3 * d['tip_min_point_m'][0]:.3g} mm of the tip chord (r = {1e3 * d['tip_max_point_m'][1]:.3g} mm; "
                     f"{d['tip_largest_percent_span']:.3g} % of the span)")
        lines.append(f"    mean |W|           over the nodes, up to {d['node_mean_abs_peak_mm']:.3g} mm")
        lines.append(f"    elastic twist      max {d['twist_max_deg']:.3g} deg, min {d['twist_min_deg']:.3g} deg at "
                     f"r = {1e3 * d['twist_station_m']:.3g} mm")
    if "energy" in ph:
        e = ph["energy"]
        lines.append(f"    energy balance     forcing into the modes {1e3 * e['forcing_power_mean_W']:.4g} mW, "
                     f"dissipated {1e3 * e['dissipation_mean_W']:.4g} mW (forcing - dissipated: "
                     f"{100 * e['relative_difference']:+.2g} % of the dissipation)")
    return lines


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
