"""
Your own wing from a finite-element export
==========================================

A wing model comes from any FE tool as a CSV of the structural nodes, their lumped masses and
the mode shapes (``x, y, dm, phi_1, ..., phi_n``; docs/wings.md), with its units said. Here the
"export" is written from a hawkmoth wing scaled to 1.2 times the span (its frequencies lowered as
a plate's would be, ``f ∝ 1/L²``), in the mm and mg an FE model of an insect wing is usually in.
flapfsi imports it (mass-normalising the modes), checks it, and runs the hover case on it.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

import flapfsi

wingbeats = (
    4 if os.environ.get("FLAPFSI_QUICK") else 25
)  # make test runs the examples quick
os.makedirs("runs", exist_ok=True)

# %%
# The FE export (a stand-in for an Abaqus or Nastran mode-shape export).
hawkmoth = flapfsi.load_wing(flapfsi.SCENARIOS / "wings" / "hawkmoth.npz")
scale = 1.2
header = "x,y,dm," + ",".join(f"phi_{k + 1}" for k in range(hawkmoth.n_modes))
rows = np.column_stack(
    [
        1e3 * scale * hawkmoth.x,
        1e3 * scale * hawkmoth.y,
        1e6 * scale**2 * hawkmoth.dm,
        3.0 * hawkmoth.phi,
    ]
)  # any scaling of the shapes: normalised below
frequencies = ", ".join(f"{f / scale**2:.4g}" for f in hawkmoth.f_n)
with open("runs/fe_export.csv", "w") as fh:
    fh.write(f"# f_n: {frequencies}\n{header}\n")
    np.savetxt(fh, rows, delimiter=",")

# %%
# Import and check it, then hover on it beside the hawkmoth wing.
wing = flapfsi.import_wing(
    "runs/fe_export.csv",
    "runs/my_wing.npz",
    normalise=True,
    length_unit="mm",
    mass_unit="mg",
    name="hawkmoth x 1.2",
)
check = flapfsi.check_wing("runs/my_wing.npz")
print(
    f"ok: {check.ok}; span {1e3 * wing.span:.3g} mm, mass {1e6 * wing.mass:.3g} mg, "
    f"f_n {wing.f_n} Hz"
)
for text in check.warnings:
    print("warning:", text)

hover = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(
    wingbeats
)
fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
for label, scenario in (
    ("hawkmoth", hover),
    ("my wing", hover.with_wing("runs/my_wing.npz")),
):
    run = flapfsi.run(scenario)
    _, last = run.last_wingbeat()      # the rows of the last whole wingbeat
    d = run.physical["deformation"]
    ax.plot(
        run.time[last],
        1e3 * run["structure.q[1]"][last],
        label=f"{label}: tip {d['tip_max_deflection_mm']:.3g} mm, "
        f"twist up to {d['twist_max_deg']:.3g} deg",
    )
ax.set(
    xlabel="t [s]",
    ylabel="q_1 [mm kg^0.5]",
    title="bending response over the last wingbeat",
)
ax.legend(fontsize=8)
