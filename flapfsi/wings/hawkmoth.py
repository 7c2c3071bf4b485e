"""The hawkmoth (*Manduca sexta*) forewing of Sec. 3.1: planform, plate modes, wing file.

Planform (Table 1: span R = 54 mm, area 867 mm^2). The pitch axis ``x = 0`` runs along a straight
leading edge; the chord follows an Ellington-style beta distribution with a non-zero root (the
hinge) and a blunt tip:
    c(r) = C * (r/R + 0.08) * (1.15 - r/R)^1.44,   x_le = 0,   x_te = c
with C set by the area (C = 39.1 mm; root chord 6.7 mm, widest 21.8 mm at 41 % span, tip 4.8 mm).

Structure: a flat plate of constant thickness (45 um) and density (set so that the mass is 47 mg:
1204 kg/m^3), clamped along the root chord, Poisson ratio 0.3, Argyris plate elements on a mapped
31 x 10 grid (620 triangles; the paper used 611 shell elements). A uniform membrane of real cuticle
(E of a few GPa) would vibrate at a few Hz: the veins stiffen the real wing. The plate therefore
uses an effective modulus E = 6.5e11 Pa, for which its first (bending) frequency comes out near
59 Hz; a uniform plate's mode shapes do not depend on E.

Modes: the first bending mode (slope energy mostly spanwise) and the first torsion mode (mostly
chordwise) are picked by shape, then the other lowest modes in order of frequency. As in the
paper, the frequencies are then set to the measured 59 Hz (bending) and 75 Hz (torsion); further
modes are scaled like the bending mode. Mode shapes are the FE values at the mesh vertices,
mass-normalised (Eq. 8) against vertex-lumped masses by a symmetric (Loewdin) orthonormalisation.
Signs follow the paper's a_1, a_2: negative y-component for bending, negative x for torsion.
"""
from __future__ import annotations

import numpy as np

from flapfsi.fmus.wing import WingModel
from flapfsi.wings.plate import PlateMaterial, lumped_vertex_masses, mapped_mesh, plate_modes

SPAN = 0.054            # m
AREA = 867e-6           # m^2
MASS = 47e-6            # kg
THICKNESS = 45e-6       # m
F_BENDING, F_TORSION = 59.0, 75.0   # Hz, measured (Table 1)
E_EFFECTIVE = 6.5e11    # Pa
POISSON = 0.3
ZETA = 0.05
MESH = (31, 10)         # spanwise x chordwise cells


def _chord_shape(s):
    return (s + 0.08) * (1.15 - s) ** 1.44


def hawkmoth_planform(n_stations: int = 61):
    """Outline stations ``(y, x_le, x_te)`` with the span and area of Table 1."""
    y = np.linspace(0.0, SPAN, n_stations)
    chord = _chord_shape(y / SPAN)
    chord *= AREA / np.trapezoid(chord, y)        # exact area of the piecewise-linear outline
    return y, np.zeros_like(y), chord


def hawkmoth_material() -> PlateMaterial:
    return PlateMaterial(E=E_EFFECTIVE, nu=POISSON, thickness=THICKNESS,
                         density=MASS / (AREA * THICKNESS))


def identify_modes(chordwise_fraction: np.ndarray, n_modes: int) -> list[int]:
    """Indices (of modes sorted by frequency): first bending, first torsion, then the rest."""
    bending = [i for i, c in enumerate(chordwise_fraction) if c < 0.5]
    torsion = [i for i, c in enumerate(chordwise_fraction) if c >= 0.5]
    if not bending or (n_modes > 1 and not torsion):
        raise ValueError(f"cannot tell bending from torsion: chordwise slope fractions {chordwise_fraction}")
    picked = [bending[0]] + ([torsion[0]] if n_modes > 1 else [])
    picked += [i for i in range(chordwise_fraction.size) if i not in picked]
    return picked[:n_modes]


def mass_normalise(phi: np.ndarray, dm: np.ndarray) -> np.ndarray:
    """Symmetric orthonormalisation: ``phi (phi^T M phi)^(-1/2)``, the closest M-orthonormal set."""
    gram = phi.T @ (dm[:, None] * phi)
    vals, vecs = np.linalg.eigh(gram)
    return phi @ (vecs @ np.diag(vals ** -0.5) @ vecs.T)


def build_hawkmoth_wing(n_modes: int = 2, adjust_frequencies: bool = True,
                        mesh_cells: tuple[int, int] = MESH) -> WingModel:
    if n_modes < 1:
        raise ValueError(f"n_modes = {n_modes}: need at least one mode")
    py, pxl, pxt = hawkmoth_planform()
    mesh = mapped_mesh(py, pxl, pxt, *mesh_cells)
    material = hawkmoth_material()
    extra = 4                                          # spare modes to find bending and torsion in
    modes = plate_modes(mesh, material, lambda x: x[1] < 1e-9 * SPAN, n_modes + extra)
    order = identify_modes(modes.chordwise_fraction(), n_modes)
    f_n = modes.f_n[order].copy()
    x, y = mesh.p
    dm = lumped_vertex_masses(mesh, material.density * material.thickness)
    dm *= MASS / dm.sum()
    phi = mass_normalise(modes.vertex_values[:, order], dm)
    for k in range(n_modes):
        a = np.array([np.sum(phi[:, k] * x * dm), np.sum(phi[:, k] * y * dm)])
        if k == 0:
            flip = a[1] > 0
        elif k == 1:
            flip = a[0] > 0
        else:
            flip = phi[np.argmax(np.abs(phi[:, k])), k] < 0
        if flip:
            phi[:, k] *= -1
    computed = f_n.copy()
    if adjust_frequencies:
        scale = F_BENDING / computed[0]
        f_n = computed * scale
        f_n[0] = F_BENDING
        if n_modes > 1:
            f_n[1] = F_TORSION
    source = (f"flapfsi.wings.hawkmoth.build_hawkmoth_wing: Argyris plate, {mesh.t.shape[1]} triangles, "
              f"E = {material.E:g} Pa, nu = {material.nu}, h = {material.thickness:g} m, "
              f"rho = {material.density:.6g} kg/m3; computed f_n = "
              f"{', '.join(f'{f:.4g}' for f in computed)} Hz"
              + ("; set to 59 Hz (bending) and 75 Hz (torsion) as in the paper" if adjust_frequencies else ""))
    return WingModel.from_arrays(dict(
        planform_y=py, planform_x_le=pxl, planform_x_te=pxt, x=x, y=y, dm=dm, phi=phi,
        f_n=f_n, zeta=np.full(n_modes, ZETA), name=np.str_("Manduca sexta forewing (flat plate)"),
        source=np.str_(source)), origin="build_hawkmoth_wing()")
