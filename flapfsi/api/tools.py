"""The tools of the command line beside the runs: kinematics tables, wing checks and plots, study
reports, the cross-check files."""
from flapfsi.crosscheck import write_crosscheck  # noqa: F401
from flapfsi.kinematics_tools import describe as describe_kinematics  # noqa: F401
from flapfsi.kinematics_tools import fourier_from_file, load_kinematics, write_kinematics_table  # noqa: F401
from flapfsi.kinematics_tools import plot as plot_kinematics  # noqa: F401
from flapfsi.studies.accuracy import write_study  # noqa: F401
from flapfsi.studies.report import format_analysis, map_stability, write_analysis  # noqa: F401
from flapfsi.wings.tools import describe as describe_wing  # noqa: F401
from flapfsi.wings.tools import plausibility_warnings  # noqa: F401
from flapfsi.wings.tools import plot as plot_wing  # noqa: F401
