"""The wing model file: the shipped hawkmoth stand-in, interpolation, and broken files refused."""
import numpy as np
import pytest

from flapfsi.fmus.wing import ThinPlateSpline, WingFileError, WingModel
from flapfsi.library import DEFAULT_WING
from flapfsi.wings.hawkmoth import build_hawkmoth_wing


def test_shipped_wing_is_the_generated_one(hawkmoth_wing):
    """scenarios/wings/hawkmoth.npz is what ``flapfsi wing build`` makes (fmus/hawkmoth.py)."""
    fresh = build_hawkmoth_wing()
    for key in ("planform_y", "planform_x_le", "planform_x_te", "x", "y", "dm", "f_n", "zeta"):
        np.testing.assert_allclose(getattr(hawkmoth_wing, key), getattr(fresh, key), rtol=1e-12, err_msg=key)
    # Lanczos (eigsh) to machine precision still leaves the eigenvectors' last digits to the
    # library: SciPy 1.17's ARPACK gives the tip nodes 2e-7 of max |phi| away from the shipped file.
    np.testing.assert_allclose(hawkmoth_wing.phi, fresh.phi, rtol=0, atol=1e-6 * np.abs(fresh.phi).max())


def test_thin_plate_spline_is_exact_at_nodes_and_for_linear_fields():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 0.05, 40), rng.uniform(0, 0.02, 40)
    values = np.column_stack([np.sin(60 * x) * y, 2 - 3 * x + 5 * y])
    tps = ThinPlateSpline(x, y, values, scale=0.05)
    np.testing.assert_allclose(tps(x, y), values, atol=1e-12)
    xe, ye = rng.uniform(0, 0.05, 10), rng.uniform(0, 0.02, 10)
    np.testing.assert_allclose(tps(xe, ye)[:, 1], 2 - 3 * xe + 5 * ye, atol=1e-11)


def arrays_of(wing):
    return {k: getattr(wing, k).copy() for k in ("planform_y", "planform_x_le", "planform_x_te",
                                                  "x", "y", "dm", "phi", "f_n", "zeta")}


@pytest.mark.parametrize("mutate, key, message", [
    (lambda a: a.pop("phi"), "phi", "missing"),
    (lambda a: a["dm"].__setitem__(4, np.nan), "dm", "non-finite value at index [4]"),
    (lambda a: a.__setitem__("phi", a["phi"][:-1]), "phi", "rows"),
    (lambda a: a["dm"].__setitem__(7, -1e-9), "dm", "non-positive mass"),
    (lambda a: a.__setitem__("f_n", np.array([59.0])), "f_n", "1 values, phi has 2 modes"),
    (lambda a: a["phi"].__setitem__((0, 0), a["phi"][0, 0] + 10.0), "phi", "not mass-normalised"),
    (lambda a: a["x"].__setitem__(3, 0.5), "x, y", "outside the planform"),
])
def test_corrupt_wing_files_are_refused(tmp_path, hawkmoth_wing, mutate, key, message):
    arrays = arrays_of(hawkmoth_wing)
    mutate(arrays)
    path = tmp_path / "broken.npz"
    np.savez(path, **arrays)
    with pytest.raises(WingFileError) as err:
        WingModel.load(path)
    text = str(err.value)
    assert str(path) in text and f"{key}:" in text and message in text


def test_missing_wing_file(tmp_path):
    with pytest.raises(WingFileError, match="file not found"):
        WingModel.load(tmp_path / "nope.npz")


def test_default_wing_ships_in_the_repository():
    """The wing every scenario defaults to is a valid hawkmoth file with Table 1's figures."""
    assert DEFAULT_WING.is_file() and DEFAULT_WING.suffix == ".npz"
    wing = WingModel.load(DEFAULT_WING)
    assert "Manduca sexta" in wing.name and wing.n_modes == 2
    assert wing.span == pytest.approx(0.054, rel=1e-9) and wing.area == pytest.approx(867e-6, rel=1e-6)
    assert wing.mass == pytest.approx(47e-6, rel=1e-9)
    np.testing.assert_allclose(wing.f_n, [59.0, 75.0])


def test_a_wing_the_fmus_cannot_hold_is_refused_by_its_check(tmp_path, hawkmoth_wing, capsys):
    """Issue 25: wing check passed a 50,000-node wing for which the BET wanted 18.9 GiB (the
    interpolation's dense system): the check applies the FMUs' own limit, in the same function."""
    from flapfsi.cli import main
    n = 50_000
    a = arrays_of(hawkmoth_wing)
    rng = np.random.default_rng(0)
    a["x"], a["y"] = rng.uniform(0, 0.01, n), rng.uniform(0, 0.05, n)
    a["dm"], a["phi"] = np.full(n, 47e-6 / n), np.ones((n, 2))
    with pytest.raises(WingFileError, match="50000 nodes, more than 4000.*19 GiB"):
        WingModel.from_arrays(a)
    np.savez(tmp_path / "dense.npz", **a)
    assert main(["wing", "check", str(tmp_path / "dense.npz")]) != 0
    assert "more than 4000" in capsys.readouterr().err
