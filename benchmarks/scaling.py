"""How the hover co-simulation's stepping time grows with strips, modes and run length, and what
two-way implicit coupling costs per step (issue 18: scaling shown, not assumed).

    .venv/bin/python benchmarks/scaling.py [--repeat N] [--quick]

Each figure is the median stepping time (FMUs loaded, Python started) of N runs of a copy of
scenarios/hover.toml with one thing changed: ``n_strips`` 10..160; the wing's mode count 2..8
(the hawkmoth plate of flapfsi.wings.hawkmoth, further modes scaled like the bending mode, so
the structure takes more RK4 substeps where a mode is fast); the number of wingbeats 25..400.
The fitted exponent is the slope of log(time) against log(size); the affine fit
``time = fixed + per_unit * size`` says how much of a step does not depend on the size. Writes
nothing in the repository; prints Markdown for docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.master import Master  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402
from flapfsi.wings.hawkmoth import build_hawkmoth_wing  # noqa: E402

SCENARIOS = REPO / "scenarios"


def scenario_text(name: str = "hover.toml", **replace: str) -> str:
    text = (SCENARIOS / name).read_text().replace('"wings/', f'"{SCENARIOS / "wings"}/')
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def stepping(texts: list[str], folder: Path, library, repeat: int) -> list[tuple[float, dict]]:
    """Median stepping time of ``repeat`` runs of each scenario text, and its last summary. The
    runs go round-robin (every text once, then again), so a machine whose speed drifts during
    the benchmark (seen here: 1.6x within an hour) slows every size alike."""
    paths = []
    for j, text in enumerate(texts):
        paths.append(folder / f"case{j}.toml")
        paths[-1].write_text(text)
    times, summaries = [[] for _ in texts], [{} for _ in texts]
    for i in range(repeat):
        for j, path in enumerate(paths):
            summaries[j] = Master(load_scenario(path, library)).run(folder / f"run{j}_{i}").summary
            times[j].append(summaries[j]["wall_time"]["stepping_s"])
    return [(statistics.median(t), s) for t, s in zip(times, summaries)]


def fits(sizes, seconds) -> tuple[float, float, float]:
    """Exponent of the power law through the points, and the affine fit's (fixed, per unit)."""
    x, y = np.asarray(sizes, dtype=float), np.asarray(seconds, dtype=float)
    exponent = np.polyfit(np.log(x), np.log(y), 1)[0]
    per_unit, fixed = np.polyfit(x, y, 1)
    return float(exponent), float(fixed), float(per_unit)


def table(title: str, unit: str, sizes, seconds, steps, notes=None) -> None:
    exponent, fixed, per_unit = fits(sizes, seconds)
    print(f"### {title}\n")
    print(f"| {unit} | stepping [s] | us per step |" + (" note |" if notes else ""))
    print("|---:|---:|---:|" + ("---|" if notes else ""))
    for i, (n, s) in enumerate(zip(sizes, seconds)):
        per_step = 1e6 * s / (steps[i] if isinstance(steps, list) else steps)
        print(f"| {n} | {s:.3f} | {per_step:.1f} |" + (f" {notes[i]} |" if notes else ""))
    one = unit[:-1] if unit.endswith("s") else unit
    print(f"\nfitted exponent **{exponent:.2f}**; affine fit: {fixed:.3f} s + {per_unit:.4g} s per {one}\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer sizes (a smoke run)")
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    print(f"## Scaling ({platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, numpy {np.__version__}; medians of {args.repeat})\n")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        steps = 2500

        strips = [10, 20, 40] if args.quick else [10, 20, 40, 80, 160]
        runs = stepping([scenario_text(**{"n_strips = 20": f"n_strips = {n}"}) for n in strips], tmp, library, args.repeat)
        table("Strips (hover, 2 modes, 25 wingbeats x 100 steps)", "strips", strips, [s for s, _ in runs], steps)

        modes = [2, 4] if args.quick else [2, 4, 6, 8]
        texts, f_max = [], []
        for n in modes:
            wing = tmp / f"hawkmoth_{n}.npz"
            build_hawkmoth_wing(n_modes=n).save(wing)
            texts.append(scenario_text(**{f'"{SCENARIOS / "wings"}/hawkmoth.npz"': f'"{wing}"'}))
            f_max.append(float(np.load(wing)["f_n"].max()))
        runs = stepping(texts, tmp, library, args.repeat)
        notes = [f"f_n up to {f:.0f} Hz" + ("; coarse-sampling warning" if summary["warnings"] else "")
                 for f, (_, summary) in zip(f_max, runs)]
        table("Modes (hover, 20 strips, 25 wingbeats x 100 steps)", "modes", modes, [s for s, _ in runs], steps, notes)

        beats = [25, 50, 100] if args.quick else [25, 50, 100, 200, 400]
        runs = stepping([scenario_text(**{"wingbeats = 25": f"wingbeats = {n}"}) for n in beats], tmp, library,
                        args.repeat)
        table("Wingbeats (hover, 20 strips, 2 modes, 100 steps per wingbeat)", "wingbeats", beats,
              [s for s, _ in runs], [100 * n for n in beats])

        names = [("hover.toml", "one-way, Gauss-Seidel"), ("hover_bilateral_explicit.toml", "two-way, explicit Gauss-Seidel"),
                 ("hover_bilateral.toml", "two-way, implicit (IQN-ILS)")]
        runs = stepping([scenario_text(name) for name, _ in names], tmp, library, args.repeat)
        one_way = runs[0][0]
        print("### Two-way against one-way (hover, 25 wingbeats x 100 steps)\n")
        print("| coupling | stepping [s] | us per step | FMU steps per communication step | against one-way |")
        print("|---|---:|---:|---:|---:|")
        for (name, label), (s, summary) in zip(names, runs):
            it = summary.get("implicit", {}).get("iterations", {}).get("mean", 1.0)
            print(f"| {label} ({name}) | {s:.3f} | {1e6 * s / steps:.1f} | {it:.2f} | {s / one_way:.2f} |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
