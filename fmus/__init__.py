"""flapfsi FMUs: the physics of the paper as plain Python, and thin pythonfmu wrappers.

Physics modules (importable, unit-tested on their own):
  kinematics  Eq. 1 and its time derivative, harmonic roll/pitch/yaw
  wing        the wing model file (CONVENTIONS.md): planform, nodes, modes, a_k, b_k, I_0
  bet         blade-element aerodynamics, Eqs. 19-26, and the modal projection Eq. 16
  modal       the modal equation Eq. 18 with modal damping, and its step integrator
The FMI slaves live in ``fmus.slaves``; ``fmus.build`` packs them into ``.fmu`` files.
"""
