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


def stepping(text: str, folder: Path, library, repeat: int) -> tuple[float, dict]:
    """Median stepping time of ``repeat`` runs of the scenario ``text``, and the last summary."""
    path = folder / "case.toml"
    path.write_text(text)
    times, summary = [], {}
    for i in range(repeat):
        sc = load_scenario(path, library)
        summary = Master(sc).run(folder / f"run{i}").summary
        times.append(summary["wall_time"]["stepping_s"])
    return statistics.median(times), summary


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
        seconds = [stepping(scenario_text(**{"n_strips = 20": f"n_strips = {n}"}), tmp, library, args.repeat)[0]
                   for n in strips]
        table("Strips (hover, 2 modes, 25 wingbeats x 100 steps)", "strips", strips, seconds, steps)

        modes = [2, 4] if args.quick else [2, 4, 6, 8]
        seconds, notes = [], []
        for n in modes:
            wing = tmp / f"hawkmoth_{n}.npz"
            build_hawkmoth_wing(n_modes=n).save(wing)
            text = scenario_text(**{f'"{SCENARIOS / "wings"}/hawkmoth.npz"': f'"{wing}"'})
            s, summary = stepping(text, tmp, library, args.repeat)
            seconds.append(s)
            f_n = np.load(wing)["f_n"]
            notes.append(f"f_n up to {f_n.max():.0f} Hz" + ("; coarse-sampling warning" if summary["warnings"] else ""))
        table("Modes (hover, 20 strips, 25 wingbeats x 100 steps)", "modes", modes, seconds, steps, notes)

        beats = [25, 50, 100] if args.quick else [25, 50, 100, 200, 400]
        seconds = [stepping(scenario_text(**{"wingbeats = 25": f"wingbeats = {n}"}), tmp, library, args.repeat)[0]
                   for n in beats]
        table("Wingbeats (hover, 20 strips, 2 modes, 100 steps per wingbeat)", "wingbeats", beats, seconds,
              [100 * n for n in beats])

        one_way, _ = stepping(scenario_text(), tmp, library, args.repeat)
        print("### Two-way against one-way (hover, 25 wingbeats x 100 steps)\n")
        print("| coupling | stepping [s] | us per step | FMU steps per communication step | against one-way |")
        print("|---|---:|---:|---:|---:|")
        print(f"| one-way, Gauss-Seidel (hover.toml) | {one_way:.3f} | {1e6 * one_way / steps:.1f} | 1 | 1.00 |")
        for name, label in (("hover_bilateral_explicit.toml", "two-way, explicit Gauss-Seidel"),
                            ("hover_bilateral.toml", "two-way, implicit (IQN-ILS)")):
            s, summary = stepping(scenario_text(name), tmp, library, args.repeat)
            it = summary.get("implicit", {}).get("iterations", {}).get("mean", 1.0)
            print(f"| {label} ({name}) | {s:.3f} | {1e6 * s / steps:.1f} | {it:.2f} | {s / one_way:.2f} |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
