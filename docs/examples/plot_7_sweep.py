"""
A sweep on Dask
===============

``flapfsi.sweep`` runs the cases of a sweep file on a local Dask cluster (or a scheduler's
address) and returns one row per case: its parameters, harmonics and physical results. Finished
cases are kept, so an interrupted sweep goes on where it stopped. Here the roll amplitude
``alpha0`` of hover is swept and the mean lift and aerodynamic power plotted against it.
"""

import math
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import flapfsi

# %%
# A sweep names its base scenario and the values of its parameters (docs/sweeps.md):
# as a file, or as here the same tables as a dict (written into the results folder as
# ``sweep.toml``).
if __name__ == "__main__":  # Dask starts worker processes, which import this script
    scratch = tempfile.TemporaryDirectory(
        prefix="flapfsi_sweep_"
    )  # removed when the script ends
    folder = Path(scratch.name)
    alpha0_sweep = {
        "base": str(flapfsi.SCENARIOS / "hover.toml"),
        "sweep": {
            "mode": "one-at-a-time",
            "parameters": {
                "kinematics.alpha0": ["40 deg", "50 deg", "70 deg", "80 deg"]
            },
        },
    }
    table = flapfsi.sweep(alpha0_sweep, folder / "results", workers=2)
    print(f"{table.counts['done']} cases in {table.counts['wall_time_s']:.1f} s")

    # One row per case, its parameters as the run uses them (angles in radians); the
    # base case, which varies nothing, holds the base scenario's value (hover's 60 deg).
    rows = sorted(table.rows, key=lambda r: r["param:kinematics.alpha0"])
    alpha0 = [math.degrees(r["param:kinematics.alpha0"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    ax.plot(
        alpha0, [1e3 * r["lift_mean_N"] for r in rows], "o-", label="mean lift [mN]"
    )
    ax.plot(
        alpha0,
        [1e3 * r["aero_power_mean_W"] for r in rows],
        "s-",
        label="mean aerodynamic power [mW]",
    )
    ax.set(xlabel="roll amplitude alpha0 [deg]", title="hover: one wing, last wingbeat")
    ax.legend(fontsize=8)
    for a, r in zip(alpha0, rows):
        print(
            f"alpha0 {a:g} deg: two wings carry {100 * r['weight_support']:.0f} % "
            f"of a 2 g hawkmoth's weight"
        )
