"""
Swapping the aerodynamic FMU: BET, a CFD table, a UVLM table
============================================================

The structure only sees ``Q``: any aerodynamic FMU with the aerodynamic row of the variable
names (``Omega``, ``dOmega`` in; ``Q``, ``Q_mean`` out) can replace the BET. The table FMU
replays the modal forces of a CFD solution (the paper's Table 4) or the panel loads of Ptera
Software's unsteady vortex lattice (``flapfsi table from-uvlm``). Here the swap is made in
Python on the hover scenario's tables; nothing about the structure changes.
"""

import copy
import os

import matplotlib.pyplot as plt

import flapfsi

wingbeats = (
    4 if os.environ.get("FLAPFSI_QUICK") else 25
)  # make test runs the examples quick

hover = flapfsi.load_scenario(flapfsi.SCENARIOS / "hover.toml").with_wingbeats(
    wingbeats
)
scenarios = {"BET": hover}
for label, table in (
    ("CFD table (Table 4)", "tables/paper_table4_cfd.csv"),
    ("UVLM table", "tables/hover_uvlm.csv"),
):
    tables = copy.deepcopy(hover.source)  # the tables hover.toml was loaded from
    tables["fmus"]["aero"] = {"fmu": "table", "parameters": {"table": table, "f": 25.0}}
    scenarios[label] = flapfsi.load_scenario(tables, base_dir=flapfsi.SCENARIOS)

fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), constrained_layout=True)
for label, scenario in scenarios.items():
    run = flapfsi.run(scenario)
    _, last = run.last_wingbeat()      # the rows of the last whole wingbeat
    for k, ax in enumerate(axes, start=1):
        ax.plot(run.time[last], run[f"aero.Q[{k}]"][last], label=label)
        ax.set(xlabel="t [s]", ylabel=f"Q_{k} [N kg^-0.5]", title=f"modal force Q_{k}")
    print(
        f"{label:<20} |Q_1| at w {abs(run.harmonic('aero.Q[1]', 1)):.3g} N kg^-0.5, "
        f"|q_1| at w {1e6 * abs(run.harmonic('structure.q[1]', 1)):.3g}, "
        f"|q_2| at 3w {1e6 * abs(run.harmonic('structure.q[2]', 3)):.3g} (um kg^0.5)"
    )
axes[0].legend(fontsize=8)
