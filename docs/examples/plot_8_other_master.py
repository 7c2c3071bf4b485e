"""
The FMUs in another master
==========================

The three FMUs are ordinary FMI 2.0 co-simulation units: any master can step them. Here is a
Gauss–Seidel master of 25 lines written directly on FMPy's ``FMU2Slave`` — the kind of loop a C or
C++ host runs — stepping the FMUs that ``make fmus`` built, with the hover scenario's settings
(the FMUs' defaults are the paper's hover values; hover.toml only switches the structure and the
BET to end-of-step inputs and the step-mean modal force). It reproduces ``flapfsi.run``.
"""

import os
import tempfile

import fmpy
import matplotlib.pyplot as plt
import numpy as np
from fmpy.fmi2 import FMU2Slave

import flapfsi

wingbeats = (
    4 if os.environ.get("FLAPFSI_QUICK") else 25
)  # make test runs the examples quick
f, steps = 25.0, 100  # flap frequency [Hz], steps per wingbeat
h = 1 / (f * steps)
unpacked = (
    tempfile.TemporaryDirectory()
)  # the FMUs' files, removed when the script ends


def instance(name, path):
    md = fmpy.read_model_description(str(path))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=fmpy.extract(str(path), os.path.join(unpacked.name, name)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


kin, kv = instance("kinematics", flapfsi.BUILD / "KinematicsDriver.fmu")
bet, bv = instance("aero", flapfsi.BUILD / "BetLoad.fmu")
st, sv = instance("structure", flapfsi.BUILD / "ModalStructure.fmu")
bet.setBoolean([bv["inputs_at_step_end"]], [True])
st.setBoolean([sv["inputs_at_step_end"], sv["Q_step_mean"]], [True, True])
motion = [f"{s}[{i}]" for s in ("Omega", "dOmega") for i in (1, 2, 3)]


def exchange():
    """The wiring: kinematics -> BET and structure, the BET's step-mean Q ->
    structure."""
    values = kin.getReal([kv[x] for x in motion])
    bet.setReal([bv[x] for x in motion], values)
    st.setReal([sv[x] for x in motion], values)


for fmu in (kin, bet, st):
    fmu.enterInitializationMode()
exchange()  # the initial values, as every master does
st.setReal([sv["Q[1]"], sv["Q[2]"]], bet.getReal([bv["Q_mean[1]"], bv["Q_mean[2]"]]))
for fmu in (kin, bet, st):
    fmu.exitInitializationMode()
t, rows = 0.0, []
for n in range(wingbeats * steps):  # Gauss-Seidel: kinematics, BET, structure
    kin.doStep(t, h)
    exchange()
    bet.doStep(t, h)
    st.setReal(
        [sv["Q[1]"], sv["Q[2]"]], bet.getReal([bv["Q_mean[1]"], bv["Q_mean[2]"]])
    )
    st.doStep(t, h)
    t = (n + 1) * h
    rows.append([t, *st.getReal([sv["q[1]"], sv["q[2]"]])])
for fmu in (kin, bet, st):
    fmu.terminate()
    fmu.freeInstance()
ours = np.array(rows)

# %%
# The same system through flapfsi: the two agree to round-off.
run = flapfsi.run(
    flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(
        wingbeats, steps
    )
)
for k in (1, 2):
    print(
        f"q_{k}: largest difference "
        f"{np.max(np.abs(ours[:, k] - run[f'structure.q[{k}]'][1:])):.2g} "
        f"of a peak {np.max(np.abs(ours[:, k])):.3g}"
    )
fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
ax.plot(run.time, 1e3 * run["structure.q[1]"], lw=3, alpha=0.4, label="flapfsi.run")
ax.plot(ours[:, 0], 1e3 * ours[:, 1], "k--", lw=1, label="a master on FMPy's FMU2Slave")
ax.set(xlabel="t [s]", ylabel="q_1 [mm kg^0.5]", title="the same FMUs, two masters")
ax.legend()
