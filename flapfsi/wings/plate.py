"""Free vibration of a thin flat plate (Kirchhoff) by finite elements, with scikit-fem.

Argyris triangles (C1-conforming quintics) give frequencies that converge from above, like the
Ritz values of Leissa's tables. ``K x = w^2 M x`` with
    K: (h^3/12) * C(dd u) : dd v,  C(T) = E/(1+nu) (T + nu/(1-nu) tr(T) I)   (bending, D = E h^3/12(1-nu^2))
    M: rho h u v
is solved by shift-invert Lanczos (scipy's eigsh) with clamped edges (value and slope fixed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import eigsh
from skfem import Basis, BilinearForm, ElementTriArgyris, Functional, MeshTri, asm
from skfem.helpers import dd, ddot, eye, trace


@dataclass(frozen=True)
class PlateMaterial:
    E: float            # Young's modulus [Pa]
    nu: float           # Poisson ratio
    thickness: float    # [m]
    density: float      # [kg/m^3]

    @property
    def flexural_rigidity(self) -> float:
        return self.E * self.thickness ** 3 / (12 * (1 - self.nu ** 2))


@dataclass
class PlateModes:
    """The lowest modes: frequencies [Hz], FE coefficients and values at the mesh vertices."""

    mesh: MeshTri
    basis: Basis
    f_n: np.ndarray             # (n_modes,)
    dofs: np.ndarray            # (n_dofs, n_modes), consistent-mass orthonormal
    vertex_values: np.ndarray   # (n_vertices, n_modes)

    def chordwise_fraction(self) -> np.ndarray:
        """Share of each mode's slope energy in the chordwise (x) direction: ~0 bending, ~1 torsion."""
        out = []
        for k in range(self.f_n.size):
            w = self.basis.interpolate(self.dofs[:, k])
            gx = Functional(lambda p: p["w"].grad[0] ** 2).assemble(self.basis, w=w)
            g2 = Functional(lambda p: p["w"].grad[0] ** 2 + p["w"].grad[1] ** 2).assemble(self.basis, w=w)
            out.append(gx / g2)
        return np.array(out)


def mapped_mesh(y, x_le, x_te, n_span: int, n_chord: int) -> MeshTri:
    """Triangles on the planform: an n_span x n_chord grid in (y, chord fraction), each cell split
    in two, mapped to x = x_le(y) + s * (x_te(y) - x_le(y))."""
    ys = np.linspace(y[0], y[-1], n_span + 1)
    s = np.linspace(0.0, 1.0, n_chord + 1)
    mesh = MeshTri.init_tensor(s, ys)             # p[0] = s, p[1] = y
    sp, yp = mesh.p
    xl, xt = np.interp(yp, y, x_le), np.interp(yp, y, x_te)
    return MeshTri(np.vstack([xl + sp * (xt - xl), yp]), mesh.t)


def lumped_vertex_masses(mesh: MeshTri, areal_density: float) -> np.ndarray:
    """A third of each triangle's mass to each of its vertices."""
    p, t = mesh.p, mesh.t
    a = 0.5 * np.abs((p[0, t[1]] - p[0, t[0]]) * (p[1, t[2]] - p[1, t[0]])
                     - (p[0, t[2]] - p[0, t[0]]) * (p[1, t[1]] - p[1, t[0]]))
    dm = np.zeros(p.shape[1])
    for i in range(3):
        np.add.at(dm, t[i], areal_density * a / 3)
    return dm


def plate_modes(mesh: MeshTri, material: PlateMaterial, clamped, n_modes: int) -> PlateModes:
    """The ``n_modes`` lowest modes with the facets selected by ``clamped(x) -> bool`` clamped."""
    E, nu, h, rho = material.E, material.nu, material.thickness, material.density

    def C(T):
        return E / (1 + nu) * (T + nu / (1 - nu) * eye(trace(T), 2))

    @BilinearForm
    def stiffness(u, v, w):
        return h ** 3 / 12 * ddot(C(dd(u)), dd(v))

    @BilinearForm
    def mass(u, v, w):
        return rho * h * u * v

    basis = Basis(mesh, ElementTriArgyris())
    K, M = asm(stiffness, basis), asm(mass, basis)
    fixed = basis.get_dofs(mesh.facets_satisfying(clamped)).all()
    free = basis.complement_dofs(fixed)
    # shift-invert about a value below the first eigenvalue keeps K - sigma M non-singular
    lam, X = eigsh(K[free][:, free], n_modes, M[free][:, free], sigma=-1.0, which="LM")
    order = np.argsort(lam)
    lam, X = lam[order], X[:, order]
    dofs = np.zeros((basis.N, n_modes))
    dofs[free] = X
    vertex_values = dofs[basis.nodal_dofs[0]]
    return PlateModes(mesh, basis, np.sqrt(np.maximum(lam, 0.0)) / (2 * math.pi), dofs, vertex_values)
