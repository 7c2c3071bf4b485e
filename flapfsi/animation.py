"""``flapfsi animate``: the deforming wing over a run's last wingbeat, in XYZ.

Drawn with the scenario's vertical (``[flight] up``) upwards, an arrow marking it and gravity
(without ``up``, Z is drawn upwards and the title says so). The planform's surface is
triangulated from the wing nodes (Delaunay triangles whose centre lies on the planform); each
frame places it by the rigid rotation ``R`` of the recorded angles, true to scale, with the
deflection ``W = phi q`` (Eq. 7) along the wing normal multiplied by a stated factor. GIF always
(Pillow, which Matplotlib needs anyway); MP4 where an ffmpeg exists: on the PATH, or the one the
``imageio-ffmpeg`` package carries (``pip install flapfsi[video]``).
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np

from flapfsi.figures import FigureError, last_wingbeat, load_run, run_scenario
from flapfsi.fmus.aero_table import outside_planform
from flapfsi.fmus.kinematics import rotation
from flapfsi.orchestrator.outputs import OutputError, check_output_path
from flapfsi.physical import instance_roles
from flapfsi.plotting import pyplot
from flapfsi.system import scenario_wing

FORMATS = (".gif", ".mp4")
MAX_FRAMES = 400
LINEAR_RANGE = 0.10     # tip deflection / span beyond which the linear modal model is stretched


def display_frame(up) -> tuple[np.ndarray, tuple[str, str, str]]:
    """Rows: the drawing's horizontal, depth and vertical axes in XYZ (the vertical ``up``, or Z
    without one), and their labels: the XYZ axis each is closest to."""
    names = ("X", "Y", "Z")
    e3 = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float) / np.linalg.norm(up)
    order = np.argsort(np.abs(e3))                       # the XYZ axes least along the vertical first
    e1 = np.eye(3)[order[0]] - np.eye(3)[order[0]] @ e3 * e3
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e3, e1)

    def label(e):
        j = int(np.argmax(np.abs(e)))
        return ("" if e[j] > 0 else "-") + names[j]
    return np.vstack([e1, e2, e3]), (label(e1), label(e2), label(e3))


def ffmpeg() -> str | None:
    """An ffmpeg executable: the PATH's, else imageio-ffmpeg's, else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def surface(wing):
    """Triangles of the wing nodes that lie on the planform (a Delaunay triangulation of a
    concave outline has triangles outside it)."""
    from matplotlib.tri import Triangulation
    tri = Triangulation(wing.x, wing.y)
    cx, cy = wing.x[tri.triangles].mean(axis=1), wing.y[tri.triangles].mean(axis=1)
    return tri.triangles[~outside_planform(wing, cx, cy)]


def _writer(out: Path, scale: float, frames: int) -> str | None:
    """The options and the output path checked; the ffmpeg an MP4 needs (None for a GIF)."""
    if out.suffix.lower() not in FORMATS:
        raise FigureError(f"{out}: the animation is written as .gif or .mp4, not {out.suffix or 'no suffix'}")
    if not (0 < scale <= 1e4):
        raise FigureError(f"--scale {scale:g}: expected a positive magnification of the deformation (at most 10^4)")
    if not (2 <= frames <= MAX_FRAMES):
        raise FigureError(f"--frames {frames}: expected 2 to {MAX_FRAMES}")
    writer_path = ffmpeg() if out.suffix.lower() == ".mp4" else None
    if out.suffix.lower() == ".mp4" and writer_path is None:
        raise FigureError(f"{out}: MP4 needs ffmpeg (on the PATH, or pip install imageio-ffmpeg); write a .gif instead")
    check_output_path(out)                  # and its part file: only regular files are replaced
    check_output_path(out.with_name(out.name + ".part" + out.suffix))
    return writer_path


def _linear_range_note(folder, W: np.ndarray, span: float, on_warning) -> str:
    """The titles' note (and one warning) where the deflection over the whole wingbeat, not only
    the frames drawn, passes LINEAR_RANGE of the span."""
    stretch = float(np.abs(W).max()) / span
    if stretch <= LINEAR_RANGE:
        return ""
    if on_warning is not None:
        on_warning(f"{folder}: the wing deflects up to {100 * stretch:.0f} % of its span ({1e3 * stretch * span:.1f} "
                   f"mm): the linear modal model (Eq. 7) assumes small deflections, so the drawn shape is far "
                   f"outside its range")
    return f"\n|W| up to {100 * stretch:.0f} % of the span: far beyond the linear model's small deflections"


def animate(folder, out: Path, scale: float = 1.0, frames: int = 50, fps: int = 20, on_warning=None) -> Path:
    """Write the animation of a run (``out``: .gif or .mp4) and return its path; ``on_warning(text)``
    hears of a deflection beyond the linear model's range (it is also in every frame's title)."""
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    out = Path(out)
    writer_path = _writer(out, scale, frames)
    run = load_run(folder)
    sc = run_scenario(run)
    wing = scenario_wing(sc)
    roles = instance_roles(sc)
    k, s = roles["kinematics"], roles["structure"]
    if k is None:
        raise FigureError(f"{run.folder}: no kinematics recorded (alpha, beta, gamma): nothing places the wing")
    frac, rows = last_wingbeat(run)
    picks = np.unique(np.round(np.linspace(0, frac.size - 1, frames + 1)[:-1]).astype(int))  # the loop's end = its start
    angles = np.column_stack([run.column(f"{k}.{a}")[rows] for a in ("alpha", "beta", "gamma")])[picks]
    q_cols = [f"{s}.q[{i}]" for i in range(1, wing.n_modes + 1)] if s else []
    if q_cols and all(c in run.names for c in q_cols):
        W_all = np.column_stack([run.column(c)[rows] for c in q_cols]) @ wing.phi.T
    else:
        W_all = np.zeros((frac.size, wing.x.size))   # no structure recorded: the rigid wing
    W = W_all[picks]
    triangles = surface(wing)
    up = sc.sections.get("flight", {}).get("up")
    view, axis_names = display_frame(up)
    placed = [view @ rotation(a) @ np.vstack([wing.x, wing.y, scale * w]) for a, w in zip(angles, W)]
    note = _linear_range_note(run.folder, W_all, wing.span, on_warning)
    vertical = f"up = {axis_names[2]} ([flight] up)" if up is not None else "Z drawn up (no [flight] up)"
    low, high = np.min([P.min(axis=1) for P in placed], axis=0), np.max([P.max(axis=1) for P in placed], axis=0)
    centre, half = 0.5 * (low + high), 0.55 * float(np.max(high - low))   # one scale on the three axes
    outline = np.column_stack([np.r_[wing.planform_x_le, wing.planform_x_te[::-1], wing.planform_x_le[:1]],
                               np.r_[wing.planform_y, wing.planform_y[::-1], wing.planform_y[:1]]])

    plt = pyplot()
    fig = plt.figure(figsize=(5.6, 5.0))
    ax = fig.add_subplot(projection="3d")

    def draw(j):
        ax.clear()
        R, P = view @ rotation(angles[j]), placed[j]
        rigid = R @ np.vstack([outline[:, 0], outline[:, 1], np.zeros(len(outline))])
        ax.plot_trisurf(1e3 * P[0], 1e3 * P[1], 1e3 * P[2], triangles=triangles, color="tab:orange",
                        edgecolor="none", alpha=0.9, shade=True)
        ax.plot(1e3 * rigid[0], 1e3 * rigid[1], 1e3 * rigid[2], "k--", lw=0.8)
        ax.scatter([0], [0], [0], color="k", s=12)
        lo, hi = 1e3 * (centre - half), 1e3 * (centre + half)
        arrow = 0.35 * (hi[2] - lo[2])
        ax.quiver(lo[0], lo[1], lo[2], 0, 0, arrow, color="tab:blue", arrow_length_ratio=0.25)
        ax.text(lo[0], lo[1], lo[2] + 1.05 * arrow, "up", color="tab:blue", fontsize=8)
        ax.quiver(hi[0], lo[1], hi[2], 0, 0, -arrow, color="0.4", arrow_length_ratio=0.25)
        ax.text(hi[0], lo[1], hi[2] - 1.15 * arrow, "g", color="0.4", fontsize=8)
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]), xlabel=f"{axis_names[0]} [mm]",
               ylabel=f"{axis_names[1]} [mm]", zlabel=f"{axis_names[2]} [mm]")
        ax.set_box_aspect((1, 1, 1))
        ax.set_title(f"{run.label}, t/T = {frac[picks[j]]:.2f}; {vertical}\ndeformation x {scale:g}, rigid motion "
                     f"to scale (dashed: rigid wing){note}", fontsize=8)

    anim = FuncAnimation(fig, draw, frames=picks.size)
    part = out.with_name(out.name + ".part" + out.suffix)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        if writer_path is not None:
            plt.rcParams["animation.ffmpeg_path"] = writer_path
            anim.save(part, writer=FFMpegWriter(fps=fps, bitrate=1800), dpi=100)
        else:
            anim.save(part, writer=PillowWriter(fps=fps), dpi=100)
        part.replace(out)
    except OSError as exc:
        raise OutputError(f"cannot write {out}: {exc.strerror or exc}") from None
    except subprocess.CalledProcessError as exc:       # ffmpeg failed: what it said, not a traceback
        text = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else str(exc.stderr or "")
        said = text.strip().splitlines()[-1:]
        raise OutputError(f"cannot write {out}: {writer_path} failed (exit {exc.returncode})"
                          + (f": {said[0]}" if said else "")) from None
    finally:                   # interrupted or failed: no half-written animation stays
        part.unlink(missing_ok=True)
        plt.close(fig)
    return out
