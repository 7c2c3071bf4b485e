"""flapfsi: FMI co-simulation of the fluid-structure interaction of flapping, flexible wings.

Three layers, dependencies flowing one way (docs/architecture.md):

  flapfsi.fmus          what the FMUs ship: the physics (numpy only), the slaves, the launcher,
                        the builder                                        (folder fmus/)
  flapfsi.orchestrator  an FMI-generic master: scenarios, stepping, coupling, recording, sweeps
                                                                           (folder orchestrator/)
  flapfsi (this)        the application: the command line, wings, studies, tables, cross-checks
"""
