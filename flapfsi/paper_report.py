"""``flapfsi report``: one self-contained HTML page setting the paper's Sec. 3 comparisons beside ours.

It runs (or reuses, when a completed run of the same scenario is in the folder) the shipped
hover scenarios — BET in air, vacuum, the paper's CFD table, BET with the spanwise load — and
tabulates, each with the paper's value and the difference: Table 1 (span, area, mass), the
inertial force centres a_1, a_2, Table 4 (BET and CFD), the spanwise force centre, inertial
against aerodynamic modal force per mode at w, the air/vacuum response ratios of Sec. 3.4, and the
harmonic balance against the time domain (Fig. 12; the analysis is reused as the runs are,
``runs/hover_analysis.json``). Figures are embedded as data URIs; the page
references nothing outside itself. ``report.json`` beside it holds the table.
"""
from __future__ import annotations

import base64
import html
import json
import shutil
from pathlib import Path

import numpy as np

from flapfsi.figures import CAPTIONS, plot_physical, plot_runs
from flapfsi.figures_spanwise import plot_spanwise
from flapfsi.fmus.wing import WingModel
from flapfsi.library import SCENARIOS as SHIPPED
from flapfsi.orchestrator.harmonics import as_complex
from flapfsi.orchestrator.master import Master
from flapfsi.orchestrator.outputs import write_atomic
from flapfsi.orchestrator.scenario import load_scenario
from flapfsi.physical import for_scenario
from flapfsi.quantities import PhysicalSummary
from flapfsi.system import roles_of, scenario_wing

SCENARIOS = {"air": "hover", "vacuum": "hover_vacuum", "cfd": "hover_cfd_table", "spanwise": "hover_spanwise",
             "two_way": "hover_bilateral"}
PHYSICAL_RUNS = {"air": "air, one-way", "vacuum": "vacuum", "two_way": "air, two-way"}

# The paper's numbers (Table 1, Sec. 3.1, Table 4, Sec. 3.3 and 3.4)
PAPER = {
    "span_mm": 54.0, "area_mm2": 867.0, "mass_mg": 47.0,
    "a_1": (-0.57e-4, -2.0e-4), "a_2": (-0.42e-4, -0.06e-4),
    "table4": {"BET": {1: (4.52, 0.67, 0.08, 1.34), 2: (1.92, 0.34, 3.25, 4.21)},    # |w|, |3w|, angle w, angle 3w
               "CFD": {1: (2.84, 0.69, -0.04, 1.6), 2: (1.91, 0.35, 3.03, 4.23)}},
    "r_F_cm": {"BET": 3.94, "CFD": 3.52},
    "air_over_vacuum": {"|q_1| at w": 1.4, "|q_1| at 3w": 3.0},
}


def scenario_run(name: str, out: Path, library, reuse: bool, scenarios: Path = SHIPPED,
                 sc=None) -> tuple[Path, dict]:
    """The run of a shipped scenario (``sc``: it loaded already): the one in the folder when it
    completed and is of the scenario as it is now (its identity: file, wing, tables, FMU source),
    else a new run."""
    folder = out / "runs" / name
    sc = sc if sc is not None else load_scenario(Path(scenarios) / f"{name}.toml", library)
    section = for_scenario(sc)
    if reuse:
        previous = completed_summary(folder)
        if (previous is not None and previous.get("identity") == sc.identity
                and (section is None or "physical" in previous)):
            return folder, previous
    if folder.exists():
        shutil.rmtree(folder)          # a run of another scenario, or one that did not finish
    result = Master(sc, sections=[section] if section else []).run(folder)
    return folder, result.summary


# What the analysis of a scenario depends on besides the scenario's identity (its FMUs' physics):
ANALYSIS_SOURCES = ("report.py", "analysis.py", "model.py", "reference.py", "accuracy.py", "monolithic.py")


def hover_analysis(out: Path, library, reuse: bool, scenarios: Path = SHIPPED) -> dict:
    """``analyze`` of the shipped hover scenario (harmonic balance, Floquet and the monolithic
    reference: 4 s): the one kept in the report's folder while the scenario's identity and the
    analysis' code are unchanged, as its runs are reused; else worked out and kept."""
    from flapfsi.studies import source_digest
    sc = load_scenario(Path(scenarios) / "hover.toml", library)
    key = f"{sc.identity}:{source_digest(*ANALYSIS_SOURCES)}"
    path = out / "runs" / "hover_analysis.json"
    if reuse:
        try:
            kept = json.loads(path.read_text())
        except (OSError, ValueError):
            kept = None
        if isinstance(kept, dict) and kept.get("key") == key and isinstance(kept.get("analysis"), dict):
            return kept["analysis"]
    from flapfsi.studies.report import analyze
    analysis = analyze(sc)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps({"key": key, "analysis": analysis}, indent=1) + "\n")
    return analysis


def completed_summary(folder: Path) -> dict | None:
    """A run folder's summary if the run completed (results and summary whole), else None."""
    from flapfsi.orchestrator.outputs import OutputError
    from flapfsi.runs import load_run
    try:
        summary = load_run(folder).summary          # the one reader of a run folder
    except OutputError:
        return None
    return summary if summary.get("status") == "completed" else None


def _harm(summaries: dict, roles: dict, key: str, role: str, variable: str) -> dict[int, complex]:
    """The harmonics of ``variable`` of the instance that has ``role`` in the run ``key``."""
    return as_complex(summaries[key]["harmonics"][f"{roles[key][role]}.{variable}"])


def _row(quantity, ours, paper=None, note="", fmt="{:.4g}", difference="relative"):
    """One table row: our value, the paper's, and their difference where one means something:
    ``relative`` (%, for two magnitudes), ``points`` (percentage points, for two percentages),
    ``angle`` (rad, wrapped to (-pi, pi]), or None."""
    diff = ""
    if paper is not None and isinstance(ours, (int, float)) and isinstance(paper, (int, float)):
        if difference == "angle":
            diff = f"{float(np.angle(np.exp(1j * (ours - paper)))):+.3f} rad"
        elif difference == "points":
            diff = f"{ours - paper:+.1f} percentage points"
        elif difference == "relative" and paper != 0:
            diff = f"{100 * (ours - paper) / abs(paper):+.1f} %"
    show = (lambda v: fmt.format(v) if isinstance(v, (int, float)) else ("" if v is None else str(v)))
    return {"quantity": quantity, "ours": ours, "paper": paper, "ours_text": show(ours), "paper_text": show(paper),
            "difference": diff, "note": note}


def comparisons(summaries: dict, wing: WingModel, analysis: dict | None, roles: dict) -> list[dict]:
    """The report's table; ``roles``: each run's instances by role (flapfsi.system.roles_of)."""
    rows = [_row("span [mm]", 1e3 * wing.span, PAPER["span_mm"]),
            _row("area [mm²]", 1e6 * wing.area, PAPER["area_mm2"]),
            _row("mass [mg]", 1e6 * wing.mass, PAPER["mass_mg"])]
    for k in (1, 2):
        for j, axis in enumerate("xy"):
            rows.append(_row(f"a_{k},{axis} [kg/m²] (|value|: the mode's sign is a choice)", abs(float(wing.a[k - 1, j])),
                             abs(PAPER[f"a_{k}"][j]), fmt="{:.3g}"))
    labels = ("|Q_{k}| at w", "|Q_{k}| at 3w", "angle Q_{k} at w [rad]", "angle Q_{k} at 3w [rad]")
    for model, key in (("BET", "air"), ("CFD", "cfd")):
        for k in (1, 2):
            X = _harm(summaries, roles, key, "aero", f"Q[{k}]")
            ours = (abs(X[1]), abs(X[3]), float(np.angle(X[1])), float(np.angle(X[3])))
            for j, (label, o, p) in enumerate(zip(labels, ours, PAPER["table4"][model][k])):
                note = "the table FMU replays the paper's CFD harmonics" if model == "CFD" else (
                    "our wing's modes, not the paper's: BET forces differ as the wings do" if j == 0 else "")
                rows.append(_row(f"Table 4, {model}: " + label.format(k=k), o, p, note,
                                 difference="angle" if j >= 2 else "relative"))
    for k in (1, 2):
        bet, cfd = _harm(summaries, roles, "air", "aero", f"Q[{k}]"), _harm(summaries, roles, "cfd", "aero", f"Q[{k}]")
        rows.append(_row(f"Table 4: BET above CFD, |Q_{k}| at w [%]", 100 * (abs(bet[1]) / abs(cfd[1]) - 1),
                         100 * (PAPER["table4"]["BET"][k][0] / PAPER["table4"]["CFD"][k][0] - 1), fmt="{:+.3g}",
                         difference="points"))
    r_F = summaries["spanwise_r_F_cm"]
    rows.append(_row("spanwise force centre r_F [cm], BET", r_F, PAPER["r_F_cm"]["BET"],
                     "our planform is the FE model's outline; the paper's CFD gives 3.52 cm"))
    for k, note in ((1, "paper Fig. 10: the inertial-elastic force dominates mode 1"),
                    (2, "paper Fig. 10: the aerodynamic force dominates mode 2")):
        inertial = _harm(summaries, roles, "air", "structure", f"Q_inertial[{k}]")
        aero = _harm(summaries, roles, "air", "aero", f"Q[{k}]")
        rows.append(_row(f"inertial over aerodynamic modal force, mode {k}, at w (BET)", abs(inertial[1]) / abs(aero[1]),
                         None, note))
    air = {k: _harm(summaries, roles, "air", "structure", f"q[{k}]") for k in (1, 2)}
    vac = {k: _harm(summaries, roles, "vacuum", "structure", f"q[{k}]") for k in (1, 2)}
    rows.append(_row("|q_1| air over vacuum at w", abs(air[1][1]) / abs(vac[1][1]), PAPER["air_over_vacuum"]["|q_1| at w"]))
    rows.append(_row("|q_1| air over vacuum at 3w", abs(air[1][3]) / abs(vac[1][3]), PAPER["air_over_vacuum"]["|q_1| at 3w"]))
    rows.append(_row("q_2 in air: |3w| over |w| (paper: 3w dominates)", abs(air[2][3]) / abs(air[2][1]), None))
    rows.append(_row("q_2 in vacuum: |w| over |3w| (paper: w dominates)", abs(vac[2][1]) / abs(vac[2][3]), None))
    for n, name in ((1, "w"), (3, "3w")):
        dphi = abs(float(np.angle(air[2][n] / vac[2][n])))
        rows.append(_row(f"q_2 phase difference air/vacuum at {name} [rad] (paper: near pi)", dphi, float(np.pi),
                         difference="angle"))
    if analysis is not None:
        for k, mode in analysis["modes"].items():
            rows.append(_row(f"harmonic balance ({analysis['harmonics']} harmonics) against the time domain, "
                             f"mode {k}: largest relative difference", max(mode["relative_difference"].values()),
                             None, "paper Fig. 12", fmt="{:.2g}"))
    return rows


def physical_rows(summaries: dict) -> list[dict]:
    """The physical results of the air, vacuum and two-way runs, one row per quantity (those of
    flapfsi.quantities.PhysicalSummary with a report row)."""
    runs = {key: PhysicalSummary.from_summary(summaries.get(key, {}).get("physical")) for key in PHYSICAL_RUNS}
    rows = []
    for f in PhysicalSummary.fields("report"):
        label, scale, fmt = f.metadata["report"]
        row = {"quantity": label}
        for key in PHYSICAL_RUNS:
            x = getattr(runs[key], f.name)
            v = None if x is None else scale * x
            row[key] = v
            row[f"{key}_text"] = "" if v is None else fmt.format(v)
        rows.append(row)
    return rows


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    caption = html.escape(caption)
    return f'<figure><img alt="{caption}" src="data:image/png;base64,{data}"><figcaption>{caption}</figcaption></figure>'


def build_report(out: Path, library, reuse: bool = True, on_progress=None, sweep: Path | None = None,
                 scenarios: Path = SHIPPED) -> Path:
    """The report in ``out`` from the hover scenarios in ``scenarios`` (default: the shipped ones,
    ``flapfsi.scenarios``); a scenario missing there is a ScenarioError naming its file."""
    from flapfsi.orchestrator.scenario import ScenarioError
    out, scenarios = Path(out), Path(scenarios)
    for name in SCENARIOS.values():
        if not (scenarios / f"{name}.toml").is_file():
            raise ScenarioError(scenarios / f"{name}.toml", "file", f"the report needs the scenarios "
                                f"{', '.join(n + '.toml' for n in SCENARIOS.values())} in {scenarios}")
    out.mkdir(parents=True, exist_ok=True)
    folders, summaries = {}, {}
    loaded = {key: load_scenario(scenarios / f"{name}.toml", library) for key, name in SCENARIOS.items()}
    for i, (key, name) in enumerate(SCENARIOS.items()):
        folders[key], summaries[key] = scenario_run(name, out, library, reuse, scenarios, loaded[key])
        if on_progress is not None:
            on_progress(i + 1, len(SCENARIOS) + 1)
    figures = out / "figures"
    bet_cfd = plot_runs([folders["air"], folders["cfd"]], figures / "bet_cfd")
    air_vac = plot_runs([folders["air"], folders["vacuum"]], figures / "air_vacuum")
    spanwise = plot_spanwise(folders["spanwise"], figures / "spanwise")
    from flapfsi.figures import read_table
    summaries["spanwise_r_F_cm"] = 100 * float(read_table(figures / "spanwise" / "spanwise.csv")["r_F [m] (time-averaged)"][0])
    analysis = hover_analysis(out, library, reuse, scenarios)
    if on_progress is not None:
        on_progress(len(SCENARIOS) + 1, len(SCENARIOS) + 1)
    wing = scenario_wing(loaded["air"])
    roles = {key: roles_of(sc) for key, sc in loaded.items()}
    rows = comparisons(summaries, wing, analysis, roles)
    physical = physical_rows(summaries)
    physical_figure = plot_physical([folders[k] for k in PHYSICAL_RUNS], figures / "physical")
    write_atomic(out / "report.json", json.dumps({"rows": rows, "physical": physical,
                                                  "runs": {k: str(v) for k, v in folders.items()}}, indent=2) + "\n")
    body = ["<h1>flapfsi against the paper (Sec. 3)</h1>",
            "<p>Hover of the hawkmoth wing (Tables 1 and 3): BET in air and in vacuum, the paper's CFD "
            "modal forces replayed by the table FMU, and the BET's spanwise load. Our wing is a flat-plate "
            "finite-element model of the forewing with its own outline and modes, so geometry, force "
            "centres and BET modal forces differ from the paper's by what the wings differ; the CFD rows "
            "replay the paper's own harmonics and must agree.</p>",
            "<p>The aerodynamic FMU of each run: " + html.escape("; ".join(
                f"{name}: {(summaries[key].get('fmus') or {}).get('aero', {}).get('model', 'none')}"
                for key, name in SCENARIOS.items())) + ".</p>",
            "<table><tr><th>quantity</th><th>ours</th><th>paper</th><th>difference</th><th>note</th></tr>"]
    for r in rows:
        body.append("<tr>" + "".join(f"<td>{html.escape(str(r[c]))}</td>" for c in
                                     ("quantity", "ours_text", "paper_text", "difference", "note")) + "</tr>")
    body.append("</table>")
    lift = summaries["air"].get("physical", {}).get("lift", {})
    body += ["<h2>What the wing does: deflection, twist, lift, power</h2>",
             "<p>One wing over the last wingbeat (flapfsi.physical, docs/conventions.md): forces in XYZ "
             "(F = R F_w), lift along the vertical the scenario names, weight support of two mirror-symmetric "
             f"wings for a body mass of {html.escape(str(1e3 * lift.get('body_mass_kg', float('nan'))))} g "
             f"({html.escape(lift.get('body_mass_source', 'not given'))}); the paper's own estimate is that the "
             "hawkmoth needs about 20 mN of vertical force.</p>",
             "<table><tr><th>quantity</th>" + "".join(f"<th>{html.escape(v)}</th>" for v in PHYSICAL_RUNS.values())
             + "</tr>"]
    for r in physical:
        body.append("<tr>" + f"<td>{html.escape(r['quantity'])}</td>"
                    + "".join(f"<td>{html.escape(r[f'{k}_text'])}</td>" for k in PHYSICAL_RUNS) + "</tr>")
    body.append("</table>")
    body += [_img(p, CAPTIONS["physical"]) for p in physical_figure
             if p.suffix == ".png"]
    # the paper tabulates no CFD normal force (Table 4 holds Q only): Fig. 6 is drawn with air and vacuum
    bet_cfd = [p for p in bet_cfd if p.stem != "normal_force"]
    sections = [("BET against the paper's CFD", bet_cfd), ("Air against vacuum", air_vac), ("Spanwise load", spanwise)]
    if sweep is not None:
        from flapfsi.sweeps import sweep_plot
        sections.append((f"Sensitivity to the kinematics (paper Fig. 9), sweep {Path(sweep).name}", [sweep_plot(Path(sweep))]))
    for title, paths in sections:
        body.append(f"<h2>{html.escape(title)}</h2>")
        body += [_img(p, CAPTIONS.get(p.stem, title)) for p in paths if p.suffix == ".png"]
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>flapfsi report</title><style>"
            "body{font-family:sans-serif;max-width:60em;margin:auto}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}img{max-width:100%}</style></head><body>"
            + "\n".join(body) + "</body></html>\n")
    path = out / "report.html"
    write_atomic(path, page)
    return path
