"""flapfsi.fmus: what the FMUs ship (docs/architecture.md).

Physics modules (numpy and the standard library only; importable and unit-tested on their own):
  kinematics  Eq. 1 and its time derivative, harmonic roll/pitch/yaw
  wing        the wing model file (docs/conventions.md): planform, nodes, modes, a_k, b_k, I_0
  bet         blade-element aerodynamics, Eqs. 19-26, and the modal projection Eq. 16
  modal       the modal equation Eq. 18 with modal damping, and its step integrator
  aero_table  aerodynamic loads from a table of one wingbeat (the table FMU)
The four FMI slaves (kinematics driver, BET load, table load, modal structure) live in
``slaves``, the C launcher in ``native``; ``build`` packs them into ``.fmu`` files (``ROLES``).
"""
