"""flapfsi from Python: load a scenario (a file or a dict), change it, run it, read the run.

    import flapfsi
    sc = flapfsi.load_scenario("scenarios/hover.toml").with_parameters({"aero.rho": 0.6})
    run = flapfsi.run(sc)
    run["structure.q[1]"], run.physical["lift"]["mean_N"]

The same checks and the same typed errors (``ScenarioError``, ``RunError`` ...) as the command
line; nothing here prints or exits.
"""
from __future__ import annotations

from flapfsi.api.archives import export_ssp, import_ssp  # noqa: F401
from flapfsi.api.running import Run, load_run, run, stability_warnings  # noqa: F401
from flapfsi.api.scenarios import BUILD, MAX_WORKERS, Scenario, load_scenario  # noqa: F401
from flapfsi.api.studying import Study, accuracy, analyze, energy_balance, reference  # noqa: F401
from flapfsi.api.sweeping import SweepTable, sweep  # noqa: F401
from flapfsi.api.wings import WingCheck, build_fmus, build_wing, check_wing, import_wing, load_wing, save_wing  # noqa: F401
from flapfsi.library import REPO, SCENARIOS  # noqa: F401 - part of the API
from flapfsi.quantities import PhysicalSummary  # noqa: F401 - part of the API
