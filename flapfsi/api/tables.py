"""Aerodynamic tables (docs/tables.md): frozen from a run, imported from CFD, made by the UVLM."""
from flapfsi.fmus.aero_table import read_table  # noqa: F401
from flapfsi.tables import compare, from_run, import_cfd, paper_table  # noqa: F401
from flapfsi.uvlm import UvlmSettings, case_from_scenario  # noqa: F401
from flapfsi.uvlm_tables import make_table  # noqa: F401
