"""Figures of runs (docs/figures.md), the animation and the report page."""
from flapfsi.animation import animate  # noqa: F401
from flapfsi.figures import FigureError, plot_physical, plot_runs  # noqa: F401
from flapfsi.figures_spanwise import plot_spanwise  # noqa: F401
from flapfsi.paper_report import build_report  # noqa: F401
from flapfsi.sweeps import advance_ratio_plot, sweep_plot  # noqa: F401
