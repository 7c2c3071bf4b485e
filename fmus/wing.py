"""The wing model file of docs/conventions.md and the wing quantities of Sec. 2.1.

A wing is one ``.npz`` archive (SI units):
  planform_y, planform_x_le, planform_x_te   outline stations, linear in between
  x, y, dm                                   structural nodes and their lumped masses
  phi  (n_nodes, n_modes)                    mode shapes, mass-normalised (Eq. 8)
  f_n, zeta  (n_modes,)                      natural frequencies [Hz], modal damping ratios
  name, source                               optional text

Between nodes, ``phi_k(x, y)`` is the thin-plate-spline interpolant of the node values with a
linear polynomial tail (``ThinPlateSpline``): smooth (C1), exact at the nodes and exact for mode
shapes that are linear in x and y. It is written with numpy alone so that the FMUs need no scipy
at run time.
"""
from __future__ import annotations

import io
import stat
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REQUIRED_KEYS = ("planform_y", "planform_x_le", "planform_x_te", "x", "y", "dm", "phi", "f_n", "zeta")
TEXT_KEYS = ("name", "source")
PROBE_KEYS = ("probe_x", "probe_y", "probe_names")     # optional: where the structure FMU reports W
MAX_PROBES = 64
DEFAULT_PROBE_SPAN = 0.9       # without probes: leading edge, mid-chord and trailing edge at 90 % of the span
ORTHONORMALITY_TOLERANCE = 1e-6
COVERAGE = 0.06        # outline points must lie within this fraction of the span of a node
AREAL_DENSITY = (1e-3, 10.0)   # kg/m^2: wing mass over planform area, insect wings ~0.01 to 0.5
F_N_RANGE = (0.01, 1e5)        # Hz: the natural frequencies a wing mode may have (structure FMU's f_n)
ZETA_RANGE = (0.0, 10.0)       # modal damping ratio: 0 undamped, 1 critical
MAX_NODES = 4000               # the thin-plate spline's dense system: 128 MiB, a few seconds
MAX_MODES = 64
KERNEL_ELEMENTS = 2 ** 21      # points x nodes of the interpolation kernel held at once (16 MiB)
# What reading a damaged or foreign zip archive (an .npz, an FMU, an SSP) can raise besides
# BadZipFile: NotImplementedError for a zip version or compression zipfile lacks, RuntimeError for
# an encrypted entry, zlib.error and EOFError for damaged data, ValueError and KeyError from numpy's
# reading of an .npz.
ZIP_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error, NotImplementedError,
                   RuntimeError)


class WingFileError(ValueError):
    """A wing file (or set of wing arrays) that breaks the format; names the file and the key."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = problems
        super().__init__(f"{source}: " + "; ".join(problems))


def wing_problems(arrays: dict) -> list[str]:
    """Every way ``arrays`` breaks the wing-file format, as ``'key: what is wrong'`` lines: the
    checks run in stages, and a stage runs only when the ones before found nothing."""
    problems = [f"{k}: missing" for k in REQUIRED_KEYS if k not in arrays]
    if problems:
        return problems
    a, problems = _as_float_arrays(arrays)
    if problems:
        return problems
    for stage in (_shape_problems, _size_problems, _value_problems, _unit_problems,
                  _normalisation_and_node_problems, _coverage_problems):
        problems = stage(a)
        if problems:
            return problems
    return _probe_problems(arrays, a)


def _probe_problems(arrays: dict, a: dict) -> list[str]:
    """Optional probe points: probe_x, probe_y (m, wing frame) together, of one length, on the
    planform; probe_names, if given, one text per probe."""
    have = [k for k in PROBE_KEYS if k in arrays]
    if not have:
        return []
    if "probe_x" not in arrays or "probe_y" not in arrays:
        return ["probe_x, probe_y: give both (the probes' positions in the wing frame, m)"]
    try:
        px, py = (np.asarray(arrays[k], dtype=float) for k in ("probe_x", "probe_y"))
    except (TypeError, ValueError):
        return ["probe_x, probe_y: expected real numbers"]
    if px.ndim != 1 or px.shape != py.shape or not 1 <= px.size <= MAX_PROBES:
        return [f"probe_x, probe_y: expected two 1-D arrays of one length, 1 to {MAX_PROBES} probes"]
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(py))):
        return ["probe_x, probe_y: non-finite value"]
    y0, y1 = a["planform_y"][0], a["planform_y"][-1]
    tol = 1e-6 * (y1 - y0)
    off = (py < y0 - tol) | (py > y1 + tol)
    off |= (px < np.interp(py, a["planform_y"], a["planform_x_le"]) - tol)
    off |= (px > np.interp(py, a["planform_y"], a["planform_x_te"]) + tol)
    if np.any(off):
        i = int(np.argmax(off))
        return [f"probe_x, probe_y: probe {i + 1} at ({px[i]:.6g}, {py[i]:.6g}) m is off the planform"]
    if "probe_names" in arrays:
        names = np.asarray(arrays["probe_names"])
        if names.dtype.kind != "U" or names.shape != px.shape:
            return ["probe_names: expected one text per probe"]
        texts = [str(n) for n in names]
        for i, name in enumerate(texts):
            if not name.strip() or len(name) > 64 or not name.isprintable():
                return [f"probe_names: probe {i + 1}: expected a name of 1 to 64 printable characters"]
            if name in texts[:i]:
                return [f"probe_names: probe {i + 1}: {name!r} names two probes"]
    return []


def _as_float_arrays(arrays: dict) -> tuple[dict, list[str]]:
    problems = []
    a = {}
    for k in REQUIRED_KEYS:
        raw = np.asarray(arrays[k])
        if raw.dtype.kind not in "iuf":     # bool would read as 0/1, complex would lose its imaginary part
            kind = {"b": "Boolean", "c": "complex", "U": "text", "S": "bytes", "O": "Python objects"}.get(
                raw.dtype.kind, str(raw.dtype))
            problems.append(f"{k}: {kind} values; expected real numbers")
            continue
        a[k] = raw.astype(float)
        if not np.all(np.isfinite(a[k])):
            bad = np.argwhere(~np.isfinite(a[k]))[0].tolist()
            problems.append(f"{k}: non-finite value at index {bad}")
    return a, problems


def _shape_problems(a: dict) -> list[str]:
    """One-dimensional arrays, phi two-dimensional."""
    problems = []

    for k in ("planform_y", "planform_x_le", "planform_x_te", "x", "y", "dm", "f_n", "zeta"):
        if a[k].ndim != 1:
            problems.append(f"{k}: expected a 1-D array, got shape {a[k].shape}")
    if a["phi"].ndim != 2:
        problems.append(f"phi: expected shape (n_nodes, n_modes), got {a['phi'].shape}")
    return problems


def _size_problems(a: dict) -> list[str]:
    """Arrays whose sizes agree."""
    problems = []

    n_st = a["planform_y"].size
    if n_st < 2:
        problems.append("planform_y: needs at least 2 stations")
    for k in ("planform_x_le", "planform_x_te"):
        if a[k].size != n_st:
            problems.append(f"{k}: {a[k].size} stations, planform_y has {n_st}")
    n_nodes = a["x"].size
    if n_nodes > MAX_NODES:
        problems.append(f"x: {n_nodes} nodes, more than {MAX_NODES}: the interpolation of the modes between them "
                        f"solves a dense system of {8 * (n_nodes + 3) ** 2 / 2 ** 30:.2g} GiB; coarsen the mesh "
                        f"(the modes a BET needs are smooth: a few hundred nodes suffice)")
    if a["phi"].ndim == 2 and a["phi"].shape[1] > MAX_MODES:
        problems.append(f"phi: {a['phi'].shape[1]} modes, more than {MAX_MODES}")
    for k in ("y", "dm"):
        if a[k].size != n_nodes:
            problems.append(f"{k}: {a[k].size} values, x has {n_nodes} nodes")
    if a["phi"].shape[0] != n_nodes:
        problems.append(f"phi: {a['phi'].shape[0]} rows, x has {n_nodes} nodes")
    n_modes = a["phi"].shape[1]
    if n_modes < 1:
        problems.append("phi: no modes")
    for k in ("f_n", "zeta"):
        if a[k].size != n_modes:
            problems.append(f"{k}: {a[k].size} values, phi has {n_modes} modes")
    return problems


def _value_problems(a: dict) -> list[str]:
    """Ordered stations, a chord, positive masses and frequencies, damping."""
    problems = []

    if np.any(np.diff(a["planform_y"]) <= 0):
        i = int(np.argmax(np.diff(a["planform_y"]) <= 0))
        problems.append(f"planform_y: not strictly increasing at station {i + 1}")
    chord = a["planform_x_te"] - a["planform_x_le"]
    if np.any(chord < 0) or np.all(chord <= 0):
        i = int(np.argmin(chord))
        problems.append(f"planform_x_te: trailing edge ahead of the leading edge at station {i} "
                        f"(x_le={a['planform_x_le'][i]:.6g} m, x_te={a['planform_x_te'][i]:.6g} m)")
    if np.any(a["dm"] <= 0):
        i = int(np.argmin(a["dm"]))
        problems.append(f"dm: non-positive mass {a['dm'][i]:.6g} kg at node {i}")
    for key, (lo, hi), what in (("f_n", F_N_RANGE, "natural frequency [Hz]"), ("zeta", ZETA_RANGE, "damping ratio")):
        bad = (a[key] < lo) | (a[key] > hi)
        if np.any(bad):
            i = int(np.argmax(bad))
            problems.append(f"{key}: {what} {a[key][i]:.6g} of mode {i + 1} outside {lo:g} .. {hi:g} "
                            f"(the range the structure FMU accepts)")
    return problems


def _unit_problems(a: dict) -> list[str]:
    """A span and a mass in metres and kilograms."""
    problems = []

    span, mass = a["planform_y"][-1] - a["planform_y"][0], a["dm"].sum()
    if not 1e-4 <= span <= 10.0:
        problems.append(f"planform_y: span {span:.6g} m; wing files are in metres "
                        f"(a span in millimetres would read 1000 times too large)")
    if not 1e-9 <= mass <= 100.0:
        problems.append(f"dm: wing mass {mass:.6g} kg; wing files are in kilograms")
    return problems


def _normalisation_and_node_problems(a: dict) -> list[str]:
    """Mass-normalised modes, a plausible areal density, nodes on the planform and apart."""
    problems = []
    n_modes = a["phi"].shape[1]
    chord = a["planform_x_te"] - a["planform_x_le"]
    mass = a["dm"].sum()

    gram = a["phi"].T @ (a["dm"][:, None] * a["phi"])
    err = np.abs(gram - np.eye(n_modes)).max()
    if err > ORTHONORMALITY_TOLERANCE:
        problems.append(f"phi: not mass-normalised, max |Phi^T M Phi - I| = {err:.3g} "
                        f"(tolerance {ORTHONORMALITY_TOLERANCE:g})")
    area = float(np.trapezoid(chord, a["planform_y"]))
    density = mass / area if area > 0 else np.inf
    if not AREAL_DENSITY[0] <= density <= AREAL_DENSITY[1]:
        problems.append(f"dm: {mass * 1e6:.4g} mg over {area * 1e6:.4g} mm^2 is {density:.3g} kg/m^2, far from any "
                        f"insect wing ({AREAL_DENSITY[0]:g} to {AREAL_DENSITY[1]:g} kg/m^2; the hawkmoth's is 0.054): "
                        f"are the masses in kilograms and the lengths in metres?")

    y0, y1 = a["planform_y"][0], a["planform_y"][-1]
    tol = 1e-3 * (y1 - y0)
    ys, xs = a["y"], a["x"]
    outside = (ys < y0 - tol) | (ys > y1 + tol)
    xl = np.interp(ys, a["planform_y"], a["planform_x_le"])
    xt = np.interp(ys, a["planform_y"], a["planform_x_te"])
    ctol = tol + 1e-3 * np.ptp(np.r_[a["planform_x_le"], a["planform_x_te"]])
    outside |= (xs < xl - ctol) | (xs > xt + ctol)
    if np.any(outside):
        i = int(np.argmax(outside))
        problems.append(f"x, y: node {i} at ({xs[i]:.6g}, {ys[i]:.6g}) m lies outside the planform")
    pts = np.round(np.column_stack([xs, ys]) / (1e-9 * (y1 - y0)))
    _, first, counts = np.unique(pts, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        i = int(first[np.argmax(counts > 1)])
        problems.append(f"x, y: {int(counts.max())} nodes share the position ({xs[i]:.6g}, {ys[i]:.6g}) m "
                        f"(node {i} and others); each node needs its own place")
    return problems


def _coverage_problems(a: dict) -> list[str]:
    """Nodes near every point of the outline."""
    problems = []
    y0, y1 = a["planform_y"][0], a["planform_y"][-1]
    xs, ys = a["x"], a["y"]
    # Every point of the outline must have a node near it (phi is interpolated, not extrapolated).
    reach = COVERAGE * (y1 - y0)
    stations = np.linspace(y0, y1, 21)
    outline = {"leading edge": (np.interp(stations, a["planform_y"], a["planform_x_le"]), stations),
               "trailing edge": (np.interp(stations, a["planform_y"], a["planform_x_te"]), stations)}
    for edge, yy in (("root", y0), ("tip", y1)):
        xl_, xt_ = np.interp(yy, a["planform_y"], a["planform_x_le"]), np.interp(yy, a["planform_y"], a["planform_x_te"])
        outline[edge] = (np.linspace(xl_, xt_, 11), np.full(11, yy))
    for edge, (ox, oy) in outline.items():
        d = np.sqrt((ox[:, None] - xs[None, :]) ** 2 + (oy[:, None] - ys[None, :]) ** 2).min(axis=1)
        if d.max() > reach:
            i = int(np.argmax(d))
            problems.append(f"x, y: the nodes do not cover the planform: the nearest node to the {edge} "
                            f"at ({ox[i]:.6g}, {oy[i]:.6g}) m is {d[i]:.3g} m away "
                            f"(more than {COVERAGE:g} of the span)")
            break
    return problems


@dataclass
class WingModel:
    """A wing: planform outline, structural nodes with lumped masses, and mass-normalised modes."""

    planform_y: np.ndarray
    planform_x_le: np.ndarray
    planform_x_te: np.ndarray
    x: np.ndarray
    y: np.ndarray
    dm: np.ndarray
    phi: np.ndarray
    f_n: np.ndarray
    zeta: np.ndarray
    name: str = ""
    source: str = ""
    probe_x: np.ndarray | None = None
    probe_y: np.ndarray | None = None
    probe_names: tuple = ()
    _interpolator: object = field(default=None, repr=False, compare=False)

    @classmethod
    def from_arrays(cls, arrays: dict, origin: str = "wing arrays") -> WingModel:
        problems = wing_problems(arrays)
        if problems:
            raise WingFileError(origin, problems)
        kw = {k: np.array(arrays[k], dtype=float) for k in REQUIRED_KEYS}
        for k in TEXT_KEYS:
            kw[k] = str(np.asarray(arrays[k])) if k in arrays else ""
        if "probe_x" in arrays:
            kw["probe_x"], kw["probe_y"] = (np.array(arrays[k], dtype=float) for k in ("probe_x", "probe_y"))
            kw["probe_names"] = tuple(str(n) for n in arrays["probe_names"]) if "probe_names" in arrays else ()
        return cls(**kw)

    @classmethod
    def load(cls, path) -> WingModel:
        path = Path(path)
        if path.exists() and not path.is_dir() and not stat.S_ISREG(path.stat().st_mode):
            raise WingFileError(str(path), ["not a regular file (a device, FIFO or socket): a wing is an .npz file"])
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except FileNotFoundError:
            raise WingFileError(str(path), ["file not found"]) from None
        except IsADirectoryError:
            raise WingFileError(str(path), ["is a folder, not a wing .npz file"]) from None
        except ZIP_READ_ERRORS as exc:
            reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
            if "pickle" in reason:         # numpy's advice to load it unsafely is never given on
                reason = "not a zip archive; numpy would read it as pickled objects, which flapfsi never loads"
            raise WingFileError(str(path), [f"not a readable .npz archive ({reason}); truncated or corrupt?"]) from None
        return cls.from_arrays(arrays, origin=str(path))

    def to_bytes(self) -> bytes:
        """The wing file's bytes (an .npz archive of the keys above)."""
        arrays = {k: getattr(self, k) for k in REQUIRED_KEYS}
        arrays.update(name=np.str_(self.name), source=np.str_(self.source))
        if self.probe_x is not None:
            names, x, y = self.probes()
            arrays.update(probe_x=x, probe_y=y, probe_names=np.array(names))
        return npz_bytes(arrays)

    def save(self, path) -> None:
        Path(path).write_bytes(self.to_bytes())

    # --- geometry -------------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return self.phi.shape[1]

    @property
    def y_root(self) -> float:
        return float(self.planform_y[0])

    @property
    def y_tip(self) -> float:
        return float(self.planform_y[-1])

    @property
    def span(self) -> float:
        return self.y_tip - self.y_root

    @property
    def mass(self) -> float:
        return float(self.dm.sum())

    @property
    def area(self) -> float:
        return float(np.trapezoid(self.planform_x_te - self.planform_x_le, self.planform_y))

    def x_le(self, y):
        return np.interp(y, self.planform_y, self.planform_x_le)

    def x_te(self, y):
        return np.interp(y, self.planform_y, self.planform_x_te)

    def chord(self, y):
        return self.x_te(y) - self.x_le(y)

    # --- Sec. 2.1 quantities --------------------------------------------------------------
    @property
    def a(self) -> np.ndarray:
        """Eq. 10: ``a_k = sum phi_k (x, y, 0) dm``, shape (n_modes, 3)."""
        w = self.phi * self.dm[:, None]
        return np.column_stack([w.T @ self.x, w.T @ self.y, np.zeros(self.n_modes)])

    @property
    def b(self) -> np.ndarray:
        """Eq. 11: ``b_k = sum phi_k (-y, x, 0) dm``, shape (n_modes, 3)."""
        w = self.phi * self.dm[:, None]
        return np.column_stack([-(w.T @ self.y), w.T @ self.x, np.zeros(self.n_modes)])

    @property
    def inertia_tensor(self) -> np.ndarray:
        """``I_0`` of a flat wing about the hinge (Sec. 2.1)."""
        x, y, dm = self.x, self.y, self.dm
        ixy = -np.sum(x * y * dm)
        return np.array([[np.sum(y * y * dm), ixy, 0.0],
                         [ixy, np.sum(x * x * dm), 0.0],
                         [0.0, 0.0, np.sum((x * x + y * y) * dm)]])

    def modes_at(self, x, y) -> np.ndarray:
        """``phi_k`` at the points ``(x, y)``, shape (n_points, n_modes)."""
        if self._interpolator is None:
            self._interpolator = ThinPlateSpline(self.x, self.y, self.phi, scale=self.span)
        return self._interpolator(np.ravel(x), np.ravel(y))

    def probes(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """``(names, x, y)`` of the points where the structure FMU reports the deflection ``W``:
        the wing file's, or the leading edge, mid-chord and trailing edge at 90 % of the span."""
        if self.probe_x is not None:
            n = self.probe_x.size
            names = self.probe_names or tuple(f"probe {i + 1}" for i in range(n))
            return tuple(names), self.probe_x.copy(), self.probe_y.copy()
        y = self.y_root + DEFAULT_PROBE_SPAN * self.span
        le, te = float(self.x_le(y)), float(self.x_te(y))
        pct = f"{100 * DEFAULT_PROBE_SPAN:g} % span"
        return ((f"leading edge, {pct}", f"mid-chord, {pct}", f"trailing edge, {pct}"),
                np.array([le, 0.5 * (le + te), te]), np.full(3, y))

    def modal_forces_at(self, x, y, F_N) -> np.ndarray:
        """Eq. 16 for normal point loads ``F_N`` (..., n_points) at the points ``(x, y)`` (n_points,),
        with this wing's interpolation of the modes: ``Q`` (..., n_modes)."""
        return modal_force(F_N, self.modes_at(x, y))


def inertial_power(I_0: np.ndarray, Omega, dOmega) -> np.ndarray:
    """The power the flight muscles spend accelerating the rigid wing (docs/conventions.md):
    ``P_inertial = Omega . (I_0 dOmega + Omega x I_0 Omega)``, rows of Omega, dOmega (..., 3);
    it is d/dt of the kinetic energy 1/2 Omega . I_0 Omega, so its mean over a period is zero."""
    Omega, dOmega = np.asarray(Omega, dtype=float), np.asarray(dOmega, dtype=float)
    L = Omega @ I_0.T
    return np.sum(Omega * (dOmega @ I_0.T + np.cross(Omega, L)), axis=-1)


def elastic_twist(W_le, W_te, chord):
    """The elastic twist at a spanwise station (docs/conventions.md): ``atan((W_TE - W_LE) / c)``,
    positive when the trailing edge deflects along +z."""
    return np.arctan((np.asarray(W_te) - np.asarray(W_le)) / chord)


def modal_force(F_N, phi) -> np.ndarray:
    """Eq. 16: ``Q_k = sum_i F_N,i phi_k(p_i)``, the modal force of normal point loads ``F_N``
    (..., n_points) at points where the mode shapes are ``phi`` (n_points, n_modes), or one set of
    points per instant (..., n_points, n_modes). Every load-to-mode projection in flapfsi is this
    one (strips, panels, table points, and the BET's chordwise polynomials)."""
    F_N = np.asarray(F_N, dtype=float)
    if phi.ndim == 2:
        return F_N @ phi
    return (F_N[..., None, :] @ phi)[..., 0, :]


def npz_bytes(arrays: dict) -> bytes:
    """``arrays`` as the bytes of an .npz archive (written by the caller as it chooses: atomically)."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


class ThinPlateSpline:
    """``f(p) = sum_j w_j U(|p - p_j|) + c_0 + c_1 x + c_2 y`` with ``U(r) = r^2 log r``.

    The weights interpolate the node values exactly and are orthogonal to linear polynomials,
    which the interpolant therefore reproduces exactly. Coordinates are divided by ``scale``.
    """

    def __init__(self, x, y, values, scale: float = 1.0):
        self.scale = float(scale)
        self.px, self.py = np.asarray(x) / self.scale, np.asarray(y) / self.scale
        n = self.px.size
        P = np.column_stack([np.ones(n), self.px, self.py])
        A = np.zeros((n + 3, n + 3))
        A[:n, :n] = self._kernel(self.px, self.py)
        A[:n, n:], A[n:, :n] = P, P.T
        rhs = np.zeros((n + 3, np.shape(values)[1]))
        rhs[:n] = values
        sol = np.linalg.solve(A, rhs)
        self.w, self.c = sol[:n], sol[n:]

    def _kernel(self, x, y) -> np.ndarray:
        r2 = (x[:, None] - self.px[None, :]) ** 2 + (y[:, None] - self.py[None, :]) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(r2 > 0, 0.5 * r2 * np.log(r2), 0.0)

    def __call__(self, x, y) -> np.ndarray:
        x, y = np.asarray(x, dtype=float) / self.scale, np.asarray(y, dtype=float) / self.scale
        out = np.outer(x, self.c[1]) + np.outer(y, self.c[2]) + self.c[0]
        chunk = max(1, KERNEL_ELEMENTS // max(self.px.size, 1))    # the kernel a block of points at a time
        for a in range(0, x.size, chunk):
            out[a:a + chunk] += self._kernel(x[a:a + chunk], y[a:a + chunk]) @ self.w
        return out
