"""
Forward flight
==============

The hover kinematics with the hinge moving through still air: ``kinematics.U`` is the hinge's
velocity in the stroke-plane frame (docs/conventions.md) and the BET adds the free stream to each
strip's velocity. We fly the wing at advance ratios from hover to 0.5 and follow the modal force
``Q_1`` and the bending response at the flap frequency.
"""

import math
import os

import matplotlib.pyplot as plt

import flapfsi

wingbeats = (
    4 if os.environ.get("FLAPFSI_QUICK") else 25
)  # make test runs the examples quick

forward = flapfsi.load_scenario(
    flapfsi.SCENARIOS / "forward_flight.toml"
).with_wingbeats(wingbeats)
direction = (
    -math.cos(math.radians(20)),
    0.0,
    -math.sin(math.radians(20)),
)  # forward_flight.toml's
tip_speed = (
    2 * (2 * math.radians(60)) * 25.0 * 0.054
)  # mean wingtip speed 2 (2 alpha0) f R [m/s]
J = [0.0, 0.125, 0.25, 0.375, 0.5]
Q_1, q_1 = [], []
for j in J:
    U = [j * tip_speed * c for c in direction]
    run = flapfsi.run(forward.with_parameters({"kinematics.U": U}))
    Q_1.append(1e3 * abs(run.harmonic("aero.Q[1]", 1)))
    q_1.append(1e6 * abs(run.harmonic("structure.q[1]", 1)))

fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
ax.plot(J, Q_1, "o-", label="|Q_1| at w [mN kg^-0.5]")
ax.plot(J, q_1, "s-", label="|q_1| at w [um kg^0.5]")
ax.set(
    xlabel="advance ratio J = |U| / (2 Phi f R)",
    title="bending: force and response in forward flight",
)
ax.legend()
