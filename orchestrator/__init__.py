"""flapfsi.orchestrator: a Python master for FMI 2.0 co-simulation FMUs (through fmpy).

It knows FMI, not wings: a scenario file names FMUs, parameters and connections, and any FMI 2.0
co-simulation FMUs can be wired by one.
  schema     the structure of scenario and sweep files
  scenario   reading and checking scenario files against the FMUs
  fmi        one loaded FMU: variables by name, fast get/set, errors with context
  graph      the order in which FMUs are stepped, from the connection graph
  master     instantiate, initialise, step, say how the run ended
  schemes    coupling schemes: Gauss-Seidel, Jacobi, implicit
  coupling   implicit coupling: convergence measures and accelerations
  recorder   results streamed to disk, the last period kept for the harmonics
  outputs    output folders: lock, atomic files, space checked first
  interrupts SIGINT/SIGTERM handled by the master between FMU calls
  harmonics  Fourier harmonics over the last whole period (docs/conventions.md)
  sweep      parameter sweeps on Dask
  filecache  work done once per unchanged file
"""
