"""The hover SSP in OMSimulator (OpenModelica), against flapfsi's run of the same archive.

    .venv/bin/python benchmarks/omsimulator_ssp.py [--omsimulator PATH] [--scenario FILE]

OMSimulator is not on a package registry: install it as OpenModelica documents (README, "Use the
whole system in another tool"). This finds the ``OMSimulator`` executable (``--omsimulator``, else ``$OMSIMULATOR``,
else on PATH) and says so and stops when there is none. With it: ``flapfsi ssp export --for
omsimulator`` of the scenario; its command line (``--stopTime``, which it needs) and, where its
Python package lies beside it, its Python API (``setFixedStepSize``, which it needs); and the
archive OMSimulator itself writes back (``oms_export``) imported by ``flapfsi ssp import`` and run.
Prints q_1, q_2 at the end of each, their largest relative difference from flapfsi's and the
wall times.
"""
from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FLAPFSI = REPO / ".venv" / "bin" / "flapfsi"


def last_q(result: Path) -> list[float]:
    """q_1, q_2 in the last row of a result CSV (flapfsi's or OMSimulator's column names)."""
    with open(result, newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    cols = [next(i for i, n in enumerate(head) if n.endswith(f"structure.q[{k}]")) for k in (1, 2)]
    return [float(rows[-1][c]) for c in cols]


def difference(a, b) -> float:
    return max(abs(x - y) / abs(y) for x, y in zip(a, b))


def timed(cmd, **kw):
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if done.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))} failed ({done.returncode}):\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    return time.perf_counter() - t0, done


PYTHON_API = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
from OMSimulator import SSP
model = SSP(sys.argv[2]).instantiate()
model.setResultFile(sys.argv[3])
model.setStopTime(float(sys.argv[4]))
model.setFixedStepSize(float(sys.argv[5]))       # the API does not take the SSD's fixed step
t0 = time.perf_counter()
model.initialize(); model.simulate(); model.terminate(); model.delete()
print("WALL", time.perf_counter() - t0)
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omsimulator", default=os.environ.get("OMSIMULATOR") or shutil.which("OMSimulator"))
    ap.add_argument("--scenario", default=str(REPO / "scenarios" / "hover.toml"))
    args = ap.parse_args()
    if not args.omsimulator or not Path(args.omsimulator).is_file():
        print("OMSimulator not found (--omsimulator PATH, $OMSIMULATOR or PATH): skipped; install it as "
              "OpenModelica documents (README, \"OMSimulator where you have it\")")
        return 0
    oms = Path(args.omsimulator).resolve()
    version = subprocess.run([str(oms), "--version"], capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ssp = tmp / "hover.ssp"
        _, done = timed([str(FLAPFSI), "ssp", "export", args.scenario, "--for", "omsimulator", "--out", str(ssp)], cwd=REPO)
        stop = float(next(line.split("--stopTime=")[1].split()[0] for line in done.stderr.splitlines()
                          if "--stopTime=" in line))
        step = float(next(line.split("setFixedStepSize with ")[1].rstrip(")") for line in done.stderr.splitlines()
                          if "setFixedStepSize with " in line))
        ours_s, _ = timed([str(FLAPFSI), "run", str(ssp), "--out", str(tmp / "ours")], cwd=REPO)
        ours = last_q(tmp / "ours" / "results.csv")
        print(f"{oms} ({version}); {args.scenario} exported for omsimulator: stop {stop} s, step {step} s")
        print(f"  flapfsi run of the archive       q = {ours[0]:.10e}, {ours[1]:.10e}   ({ours_s:.2f} s whole process)")
        cli_s, _ = timed([str(oms), f"--stopTime={stop}", f"--resultFile={tmp / 'cli.csv'}", str(ssp)], cwd=tmp)
        cli = last_q(tmp / "cli.csv")
        print(f"  OMSimulator command line         q = {cli[0]:.10e}, {cli[1]:.10e}   relative difference "
              f"{difference(cli, ours):.1e} ({cli_s:.2f} s whole process)")
        package = oms.parent.parent / "lib" / "x86_64-linux-gnu"
        if (package / "OMSimulator" / "capi.py").is_file():
            _, done = timed([sys.executable, "-c", PYTHON_API, str(package), str(ssp), str(tmp / "api.csv"), str(stop),
                             str(step)], cwd=tmp)
            api = last_q(tmp / "api.csv")
            wall = float(next(x.split()[1] for x in done.stdout.splitlines() if x.startswith("WALL")))
            print(f"  OMSimulator Python API           q = {api[0]:.10e}, {api[1]:.10e}   relative difference "
                  f"{difference(api, ours):.1e} ({wall:.2f} s stepping)")
        (tmp / "export.lua").write_text(f'model, status = oms_importFile("{ssp}")\noms_export(model, "{tmp / "oms.ssp"}")\n')
        timed([str(oms), str(tmp / "export.lua")], cwd=tmp)
        timed([str(FLAPFSI), "ssp", "import", str(tmp / "oms.ssp"), "--out", str(tmp / "back" / "oms.toml")], cwd=REPO)
        timed([str(FLAPFSI), "run", str(tmp / "back" / "oms.toml"), "--out", str(tmp / "back_run")], cwd=REPO)
        back = last_q(tmp / "back_run" / "results.csv")
        print(f"  the SSP OMSimulator wrote, imported and run by flapfsi: q = {back[0]:.10e}, {back[1]:.10e}   "
              f"relative difference {difference(back, ours):.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
