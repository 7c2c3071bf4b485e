"""Plate finite elements: Leissa's cantilever plate, and the hawkmoth plate's convergence."""
import math

import numpy as np
import pytest
from skfem import MeshTri

from flapfsi.wings.hawkmoth import (
    AREA,
    MASS,
    SPAN,
    build_hawkmoth_wing,
    hawkmoth_material,
    hawkmoth_planform,
    identify_modes,
)
from flapfsi.wings.plate import PlateMaterial, mapped_mesh, plate_modes

# Leissa, Vibration of Plates (NASA SP-160, 1969), square cantilever plate (one edge clamped),
# nu = 0.3: lambda = w a^2 sqrt(rho h / D) for the first five modes.
LEISSA_CFFF_SQUARE = [3.492, 8.525, 21.43, 27.33, 31.11]


def test_cantilever_square_plate_against_leissa():
    mat = PlateMaterial(E=70e9, nu=0.3, thickness=1e-3, density=2700.0)
    a = 0.2
    mesh = MeshTri.init_tensor(np.linspace(0, a, 17), np.linspace(0, a, 17))
    modes = plate_modes(mesh, mat, lambda x: x[1] < 1e-12, 5)
    lam = 2 * math.pi * modes.f_n * a * a * math.sqrt(mat.density * mat.thickness / mat.flexural_rigidity)
    np.testing.assert_allclose(lam, LEISSA_CFFF_SQUARE, rtol=0.01)
    # first bending and first torsion are told apart by their shapes
    fraction = modes.chordwise_fraction()
    assert fraction[0] < 0.05 and fraction[1] > 0.5


@pytest.mark.slow
def test_hawkmoth_plate_mesh_convergence():
    """Like Fig. 4: the first two frequencies settle as the mesh is refined (from above: the
    Argyris element is conforming)."""
    y, xl, xt = hawkmoth_planform()
    mat = hawkmoth_material()
    f = []
    for cells in ((8, 3), (16, 5), (31, 10), (62, 20)):
        modes = plate_modes(mapped_mesh(y, xl, xt, *cells), mat, lambda x: x[1] < 1e-12, 4)
        order = identify_modes(modes.chordwise_fraction(), 2)
        f.append(modes.f_n[order])
    f = np.array(f)
    steps = np.abs(np.diff(f, axis=0)) / f[1:]
    assert np.all(np.diff(f, axis=0) < 0)                  # monotone, from above
    assert np.all(steps[1:] < steps[:-1])                  # each refinement changes less
    assert np.all(steps[-1] < 0.015)                       # 31x10 (the default) within 1.5 % of 62x20
    assert f[-1, 0] == pytest.approx(59.0, rel=0.02)       # the effective modulus puts f_1 near 59 Hz


@pytest.fixture(scope="module")
def hawkmoth_plate_wing():
    return build_hawkmoth_wing()


def test_built_wing_against_table_1(hawkmoth_plate_wing):
    w = hawkmoth_plate_wing
    assert w.span == pytest.approx(SPAN, rel=1e-12)
    assert w.area == pytest.approx(AREA, rel=1e-9)
    assert w.mass == pytest.approx(MASS, rel=1e-12)
    np.testing.assert_allclose(w.f_n, [59.0, 75.0])
    assert np.abs(w.phi.T @ (w.dm[:, None] * w.phi) - np.eye(2)).max() < 1e-8
    # a_k within a factor of two of the paper's values, with the paper's signs (Sec. 3.1)
    paper = {(0, 0): -0.57e-4, (0, 1): -2.0e-4, (1, 0): -0.42e-4, (1, 1): -0.06e-4}
    for (k, j), value in paper.items():
        if (k, j) == (1, 1):
            continue   # the torsion mode's a_y is small in both; its size is not a shape property
        assert 0.5 < w.a[k, j] / value < 2.0, (k, j)
    assert abs(w.a[1, 1]) < 0.5 * abs(w.a[1, 0])


def test_mode_shapes_are_bending_then_torsion(hawkmoth_plate_wing):
    w = hawkmoth_plate_wing
    root, mid = w.y == 0.0, np.abs(w.y - 0.5 * SPAN) < 0.1 * SPAN
    assert root.sum() == 11 and np.all(w.phi[root] == 0.0)               # clamped root chord
    # bending: one sign over the wing; torsion: both signs across the chord at mid-span
    assert np.all(w.phi[:, 0] <= 1e-9 * np.abs(w.phi[:, 0]).max())
    mid_le = mid & (w.x < 0.1 * w.chord(w.y))
    mid_te = mid & (w.x > 0.9 * w.chord(w.y))
    assert np.all(w.phi[mid_le, 1] > 0) and np.all(w.phi[mid_te, 1] < 0)


def test_identify_modes_by_shape_not_position():
    assert identify_modes(np.array([0.9, 0.02, 0.7, 0.1]), 2) == [1, 0]
    assert identify_modes(np.array([0.02, 0.3, 0.8, 0.1]), 3) == [0, 2, 1]
    with pytest.raises(ValueError, match="cannot tell bending from torsion"):
        identify_modes(np.array([0.9, 0.8]), 2)


def test_more_modes_and_computed_frequencies():
    w = build_hawkmoth_wing(3, adjust_frequencies=False, mesh_cells=(16, 5))
    assert w.n_modes == 3 and np.all(np.diff(w.f_n[1:]) > 0)
    assert w.f_n[0] == pytest.approx(59.0, rel=0.05) and w.f_n[1] > 100.0
    assert np.abs(w.phi.T @ (w.dm[:, None] * w.phi) - np.eye(3)).max() < 1e-8
