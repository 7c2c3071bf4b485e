"""The typed errors a user can cause, each naming the file, key, variable or time (docs/api.md)."""
from flapfsi.fmus.aero_table import TableError  # noqa: F401
from flapfsi.fmus.wing import WingFileError  # noqa: F401
from flapfsi.orchestrator.fmi import FmuError  # noqa: F401
from flapfsi.orchestrator.master import RunDiverged, RunError, RunInterrupted  # noqa: F401
from flapfsi.orchestrator.outputs import OutputError  # noqa: F401
from flapfsi.orchestrator.scenario import ScenarioError  # noqa: F401
from flapfsi.orchestrator.sweep import SchedulerError  # noqa: F401
from flapfsi.ssp import SspError  # noqa: F401
