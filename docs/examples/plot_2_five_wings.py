"""
Five wings: the torsion response against the torsion frequency
===============================================================

The hover case for five wings whose torsion frequency ``f_2`` differs, and ``|q_2|`` at 3ω
against ``f_2``: the third harmonic of the 25 Hz wingbeat excites torsion most near 75 Hz.
The study itself is the ten lines of the second block.
"""

import os
from dataclasses import replace

import matplotlib.pyplot as plt

import flapfsi

wingbeats = 4 if os.environ.get("FLAPFSI_QUICK") else 25   # make test runs them quick
os.makedirs("runs", exist_ok=True)
hawkmoth = flapfsi.load_wing(flapfsi.SCENARIOS / "wings" / "hawkmoth.npz")

# %%
# the study: five wings, one run each, ``|q_2|`` at 3 omega against ``f_2``
hover = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml")
hover = hover.with_wingbeats(wingbeats)
f_2 = [60.0, 67.5, 75.0, 82.5, 90.0]
q_2 = []
for f in f_2:
    wing = flapfsi.save_wing(replace(hawkmoth, f_n=[59.0, f]), f"runs/wing_{f:g}.npz")
    q_2.append(abs(flapfsi.run(hover.with_wing(wing)).harmonic("structure.q[2]", 3)))
plt.plot(f_2, [1e6 * q for q in q_2], "o-")
plt.xlabel("torsion frequency f_2 [Hz]")
plt.ylabel("|q_2| at 3ω [µm kg^0.5]")
