"""
A sweep on Dask
===============

``flapfsi.sweep`` runs the cases of a sweep file on a local Dask cluster (or a scheduler's
address) and returns one row per case: its parameters, harmonics and physical results. Finished
cases are kept, so an interrupted sweep goes on where it stopped. Here the roll amplitude
``alpha0`` of hover is swept and the mean lift and aerodynamic power plotted against it.
"""
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import flapfsi

# %%
# A sweep file names its base scenario and the values of its parameters (docs/sweeps.md).
if __name__ == "__main__":                  # Dask starts worker processes, which import this script
    scratch = tempfile.TemporaryDirectory(prefix="flapfsi_sweep_")     # removed when the script ends
    folder = Path(scratch.name)
    (folder / "alpha0.toml").write_text(f'''
base = "{flapfsi.SCENARIOS / "hover.toml"}"
[sweep]
mode = "one-at-a-time"
[sweep.parameters]
"kinematics.alpha0" = ["40 deg", "50 deg", "60 deg", "70 deg", "80 deg"]
''')
    table = flapfsi.sweep(folder / "alpha0.toml", folder / "results", workers=2)
    print(f"{table.counts['done']} cases in {table.counts['wall_time_s']:.1f} s")

    # One row per case; the base case (hover itself) has no parameter value of its own.
    rows = [r for r in table.rows if r["param:kinematics.alpha0"]]
    alpha0 = [float(r["param:kinematics.alpha0"].split()[0]) for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    ax.plot(alpha0, [1e3 * r["lift_mean_N"] for r in rows], "o-", label="mean lift [mN]")
    ax.plot(alpha0, [1e3 * r["aero_power_mean_W"] for r in rows], "s-", label="mean aerodynamic power [mW]")
    ax.set(xlabel="roll amplitude alpha0 [deg]", title="hover: one wing, last wingbeat")
    ax.legend(fontsize=8)
    for a, r in zip(alpha0, rows):
        print(f"alpha0 {a:g} deg: two wings carry {100 * r['weight_support']:.0f} % of a 2 g hawkmoth's weight")
