"""What the command line shares with scripts: the FMU library and its defaults, files written
whole, text made printable, the progress bar."""
from flapfsi.fmus.wing import WingModel  # noqa: F401
from flapfsi.library import DEFAULT_BUILD, DEFAULT_WING, FlapFsiLibrary  # noqa: F401
from flapfsi.orchestrator.filecache import file_digest  # noqa: F401
from flapfsi.orchestrator.outputs import write_atomic  # noqa: F401
from flapfsi.orchestrator.recorder import SUMMARY, summary_text  # noqa: F401
from flapfsi.orchestrator.scenario import read_toml  # noqa: F401
from flapfsi.orchestrator.schema import printable  # noqa: F401
from flapfsi.progress import progress  # noqa: F401
