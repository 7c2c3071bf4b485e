"""
Hover in air and in vacuum
==========================

The paper's Sec. 3: the hawkmoth wing hovering at 25 Hz, once with the blade-element loads of air
and once in vacuum (inertia only). Over the last wingbeat we plot the modal responses ``q_1``
(bending) and ``q_2`` (torsion), and print what the wing does in the units one measures.
"""

import os

import matplotlib.pyplot as plt

import flapfsi

wingbeats = (
    4 if os.environ.get("FLAPFSI_QUICK") else 25
)  # make test runs the examples quick

runs = {}
for name in ("hover", "hover_vacuum"):
    scenario = flapfsi.load_scenario(flapfsi.SCENARIOS / f"{name}.toml").with_wingbeats(
        wingbeats
    )
    runs[scenario.title] = flapfsi.run(scenario)

fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), constrained_layout=True)
for title, run in runs.items():
    fraction, last = run.last_wingbeat()      # t/T from 0 to 1, and its rows
    for k, ax in enumerate(axes, start=1):
        ax.plot(
            fraction,
            1e3 * run[f"structure.q[{k}]"][last],
            label=title,
        )
        ax.set(
            xlabel="t / T (last wingbeat)",
            ylabel=f"q_{k} [mm kg^0.5]",
            title=["bending", "torsion"][k - 1],
        )
axes[0].legend()

# %%
# The physical results of the run in air: lift, power, tip deflection and twist.
air = runs["hover in air (BET)"].physical
print(
    f"mean lift {1e3 * air['lift']['mean_N']:.3g} mN per wing, "
    f"{100 * air['lift']['weight_support']:.0f} % of the weight carried by two wings"
)
print(
    f"aerodynamic power {1e3 * air['power']['aero_mean_W']:.3g} mW, "
    f"tip deflection {air['deformation']['tip_max_deflection_mm']:.3g} mm, "
    f"twist {air['deformation']['twist_min_deg']:.3g} to "
    f"{air['deformation']['twist_max_deg']:.3g} deg"
)
