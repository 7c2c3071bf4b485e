"""
Two-way coupling
================

In the paper the structure does not act on the air (one-way). With ``two_way = true`` the BET
sees the wing's elastic twist and its normal velocity and acceleration (aerodynamic damping and
added mass), and the implicit scheme iterates each step to convergence (IQN-ILS). The
co-simulation is checked against the monolithic solution of the same coupled equations
(``flapfsi.reference``, no FMI).
"""

import os

import matplotlib.pyplot as plt

import flapfsi

# Ten wingbeats reach the steady state (5 % damping); the monolithic two-way solution
# evaluates the BET at every right-hand side and takes about 7 s a wingbeat. make test
# runs the examples quick.
wingbeats = 2 if os.environ.get("FLAPFSI_QUICK") else 10

one_way = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(
    wingbeats
)
two_way = flapfsi.load_scenario(
    flapfsi.SCENARIOS / "hover_bilateral.toml"
).with_wingbeats(wingbeats)
runs = {
    "one-way": flapfsi.run(one_way),
    "two-way, co-simulation": flapfsi.run(two_way),
    "two-way, monolithic": flapfsi.reference(two_way),
}

fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), constrained_layout=True)
for label, run in runs.items():
    _, last = run.last_wingbeat()      # the rows of the last whole wingbeat
    style = dict(ls="--", color="k", lw=1) if "monolithic" in label else {}
    for k, ax in enumerate(axes, start=1):
        ax.plot(
            run.time[last], 1e3 * run[f"structure.q[{k}]"][last], label=label, **style
        )
        ax.set(
            xlabel="t [s]",
            ylabel=f"q_{k} [mm kg^0.5]",
            title=["bending", "torsion"][k - 1],
        )
axes[1].legend(fontsize=8)

# %%
# What the air does to the wing's response: the harmonics, and the implicit scheme's
# effort.
for label, run in runs.items():
    q1, q2 = (abs(run.harmonic(f"structure.q[{k}]", n)) for k, n in ((1, 1), (2, 3)))
    print(
        f"{label:<24} |q_1| at w {1e6 * q1:.4g}, |q_2| at 3w {1e6 * q2:.4g} (um kg^0.5)"
    )
implicit = runs["two-way, co-simulation"].summary["implicit"]
iterations = implicit["iterations"]
print(
    f"IQN-ILS: {iterations['mean']:.2f} iterations a step "
    f"(at most {iterations['max']}), "
    f"largest residual {implicit['residual']['max']:.1e}"
)
