"""flapfsi: FMI co-simulation of the fluid-structure interaction of flapping, flexible wings.

Three layers, dependencies flowing one way (docs/architecture.md):

  flapfsi.fmus          what the FMUs ship: the physics (numpy only), the slaves, the launcher,
                        the builder                                        (folder fmus/)
  flapfsi.orchestrator  an FMI-generic master: scenarios, stepping, coupling, recording, sweeps
                                                                           (folder orchestrator/)
  flapfsi (this)        the application: the command line, wings, studies, tables, cross-checks


The Python API (flapfsi.api, docs/api.md) is re-exported here, loaded on first use so that
importing a layer below does not import the application:

    scenarios and runs   load_scenario, Scenario, run, Run, load_run, stability_warnings, SCENARIOS,
                         BUILD, PhysicalSummary
    sweeps               sweep, SweepTable
    references, studies  reference, accuracy, energy_balance, analyze, Study
    FMUs, wings, SSP     build_fmus, load_wing, save_wing, check_wing, WingCheck, build_wing, import_wing,
                         export_ssp, import_ssp
    errors               ScenarioError, RunError, RunInterrupted, RunDiverged, FmuError,
                         OutputError, WingFileError, SspError, NotOneWayScenario, StepNotFound,
                         SchedulerError, FigureError, TableError
"""

_API = {name: "flapfsi.api" for name in (
    "load_scenario", "Scenario", "run", "Run", "load_run", "stability_warnings", "sweep", "SweepTable",
    "reference", "accuracy", "energy_balance", "analyze", "Study", "build_fmus", "load_wing", "check_wing",
    "WingCheck", "build_wing", "import_wing", "save_wing", "export_ssp", "import_ssp", "SCENARIOS", "BUILD",
    "PhysicalSummary")}
_API.update({
    "ScenarioError": "flapfsi.orchestrator.schema", "RunError": "flapfsi.orchestrator.master",
    "RunInterrupted": "flapfsi.orchestrator.master", "RunDiverged": "flapfsi.orchestrator.master",
    "FmuError": "flapfsi.orchestrator.fmi", "OutputError": "flapfsi.orchestrator.outputs",
    "WingFileError": "flapfsi.fmus.wing", "SspError": "flapfsi.ssp", "NotOneWayScenario": "flapfsi.studies.reference",
    "StepNotFound": "flapfsi.studies.accuracy", "SchedulerError": "flapfsi.orchestrator.sweep",
    "FigureError": "flapfsi.figures", "TableError": "flapfsi.fmus.aero_table",
})
__all__ = sorted(_API)


def __getattr__(name: str):
    import importlib
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    if name == "api":                    # the API module itself, without importing it first
        return importlib.import_module("flapfsi.api")
    raise AttributeError(f"module 'flapfsi' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
