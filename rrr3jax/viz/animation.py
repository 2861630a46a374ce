"""Viz layer: animations of saved results: the robot drawn to scale from its saved states.

Each frame shows the base, both links of every chain and the platform at a saved
sample (joint positions from `rrr3jax.kinematics.joint_positions`), the trace of
the platform centre up to it, the time, joint angles and both singularity margins
as text. Events (`rrr3jax.simulation.events.find_events`: working-mode changes, assembly-mode
changes, the model stopping) flash in red for a few frames when they happen and
leave a marker where the platform was. Frames are spread evenly in time so that
playback runs at `speed` times real time; long results get fewer frames per
second (at most `max_frames` in all) rather than a faster clock. GIF through
Pillow, MP4 through ffmpeg where it is installed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
from matplotlib import animation as mpl_animation
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from PIL import Image

from rrr3jax.io.files import atomic_write
from rrr3jax.kinematics import joint_positions
from rrr3jax.simulation.events import find_events
from rrr3jax.viz.plotting import CHAIN_COLORS
from rrr3jax.viz.report import Result

DEFAULT_FPS = 25.0
"""Frames per second of playback, unless the result needs more than `DEFAULT_MAX_FRAMES`."""
DEFAULT_MAX_FRAMES = 250
"""Frames at most: a longer result plays at fewer frames per second."""
DEFAULT_DPI = 80
"""Pixels per inch of the frames."""
FLASH_SECONDS = 0.5  # of playback time an event flashes
FORMATS = (".gif", ".mp4")
"""The file suffixes `RobotAnimation.save` writes (.mp4 needs ffmpeg)."""
_MARKERS = {  # event kind: marker, colour, legend
    "type I": ("D", "tab:orange", "type I crossed"),
    "type II": ("X", "tab:red", "type II crossed"),
    "stop": ("s", "k", "stopped"),
}
_FLASH_COLOR = "#ffe4e1"


class FramePlan(NamedTuple):
    """When each frame is and how long it shows.

    Attributes:
      times: (F,) simulated time of each frame [s], evenly spread over the result.
      interval: playback time of one frame [s].
    """

    times: np.ndarray
    interval: float


def plan_frames(t: np.ndarray, fps: float, speed: float, max_frames: int) -> FramePlan:
    """Frames at `fps` for playback at `speed` times real time over the times `t` (N,),
    at most `max_frames` and `N` of them (fewer frames per second beyond that)."""
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"--fps {fps}: give a positive number of frames per second")
    if not (speed > 0 and math.isfinite(speed)):
        raise ValueError(f"--speed {speed}: give a positive real-time factor (1 = real time)")
    if max_frames < 1:
        raise ValueError(f"--max-frames {max_frames}: give at least 1")
    t = np.asarray(t, dtype=float)
    span = float(t[-1] - t[0])
    wanted = math.floor(span * fps / speed + 1e-9) + 1
    count = max(1, min(wanted, max_frames, len(t)))
    interval = span / (count - 1) / speed if count > 1 else 1.0 / fps
    return FramePlan(np.linspace(t[0], t[-1], count), interval)


def nearest_samples(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the sample of `t` (N,) (increasing) nearest to each of `times` (F,)."""
    t = np.asarray(t, dtype=float)
    right = np.clip(np.searchsorted(t, times), 1, max(len(t) - 1, 1))
    left = right - 1
    closer_left = np.abs(times - t[left]) <= np.abs(t[np.minimum(right, len(t) - 1)] - times)
    return np.where(closer_left, left, np.minimum(right, len(t) - 1)).astype(int)


def frame_samples(t: np.ndarray, times: np.ndarray, event_indices) -> np.ndarray:
    """Sample index (F,) shown by each frame: the sample of `t` (N,) nearest to its time
    in `times` (F,), except that the first frame after an event shows the event's own
    sample (the first and last frames excepted), so that a crossing is seen where it
    happened however long the frames are."""
    t = np.asarray(t, dtype=float)
    indices = nearest_samples(t, times)
    for index in event_indices:
        frame = int(np.searchsorted(times, t[index]))
        if 0 < frame < len(indices) - 1 and indices[frame - 1] < index:
            indices[frame] = index
    return indices


def frame_joint_positions(result: Result, indices: np.ndarray):
    """`JointPositions` of the samples `indices` (F,) of one trajectory, arrays (F, 3, 2),
    in absolute coordinates."""
    pose = np.asarray(result.arrays["pose"], dtype=float)[indices]
    theta = np.asarray(result.arrays["theta"], dtype=float)[indices]
    positions = _joint_positions(result.config.params.geometry, pose, theta)
    return type(positions)(*(np.asarray(x, dtype=float) for x in positions))


_joint_positions = jax.jit(jax.vmap(joint_positions, in_axes=(None, 0, 0)))


class _Panel:
    """One robot on one axes, updated frame by frame."""

    def __init__(
        self,
        ax,
        result: Result,
        indices: np.ndarray,
        title: str | None,
        compact: bool,
        flash_frames: int,
    ):
        self.ax, self.result, self.indices, self.compact = ax, result, indices, compact
        self.flash_frames = flash_frames
        a = result.arrays
        self.t = np.asarray(a["t"], dtype=float)
        self.theta = np.asarray(a["theta"], dtype=float)
        self.centre = np.asarray(a["pose"], dtype=float)[:, :2]
        self.joints = frame_joint_positions(result, indices)
        self.events = find_events(a)
        self.event_frames = [int(np.searchsorted(indices, e.index)) for e in self.events]

        base = np.asarray(result.config.params.geometry.base, dtype=float)
        ax.fill(*np.vstack([base, base[:1]]).T, color="0.9", zorder=0)
        ax.plot(base[:, 0], base[:, 1], "ks", ms=6 if compact else 8, zorder=5)
        (self.trace,) = ax.plot([], [], color="tab:red", lw=1, alpha=0.6, zorder=2)
        self.platform = Polygon(
            np.zeros((3, 2)), closed=True, fc=(0.84, 0.15, 0.16, 0.25), ec="tab:red", lw=2, zorder=3
        )
        ax.add_patch(self.platform)
        width = (3.0, 2.0) if compact else (4.0, 2.5)
        self.proximal = [ax.plot([], [], color=c, lw=width[0], zorder=4)[0] for c in CHAIN_COLORS]
        self.distal = [ax.plot([], [], color=c, lw=width[1], zorder=4)[0] for c in CHAIN_COLORS]
        ms = 4 if compact else 6
        (self.elbows,) = ax.plot([], [], "o", color="k", mfc="w", ms=ms, zorder=6)
        (self.platform_joints,) = ax.plot([], [], "o", color="k", mfc="w", ms=ms, zorder=6)
        (self.centroid,) = ax.plot([], [], "+", color="tab:red", ms=8, zorder=6)
        self.markers = {
            kind: ax.plot(
                [],
                [],
                marker,
                color=color,
                ms=6 if compact else 9,
                ls="none",
                mec="k",
                mew=0.5,
                zorder=7,
            )[0]
            for kind, (marker, color, _) in _MARKERS.items()
        }
        # above the axes for one robot (clear of the drawing), inside each small multiple
        where = (ax.transAxes, 0.98) if compact else (ax.figure.transFigure, 0.955)
        self.flash = ax.text(
            0.5,
            where[1],
            "",
            transform=where[0],
            ha="center",
            va="top",
            color="tab:red",
            fontsize=7 if compact else 10,
            weight="bold",
        )
        self.margins_label = (
            ax.text(
                0.02,
                0.02,
                "",
                transform=ax.transAxes,
                fontsize=6.5,
                va="bottom",
                family="monospace",
                zorder=8,
            )
            if compact
            else None
        )
        if title:
            ax.set_title(title, fontsize=8 if compact else 11)
        ax.set_aspect("equal")
        if compact:
            ax.set_xticks([])
            ax.set_yticks([])
        else:
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.grid(alpha=0.3)

    def extent(self) -> np.ndarray:
        """`(xmin, ymin, xmax, ymax)` of everything this panel will draw."""
        points = np.concatenate(
            [
                self.joints.base.reshape(-1, 2),
                self.joints.elbow.reshape(-1, 2),
                self.joints.platform.reshape(-1, 2),
                self.centre,
            ]
        )
        return np.concatenate([points.min(0), points.max(0)])

    def draw(self, frame: int) -> str:
        """Shows frame `frame`; returns the text line of its state."""
        i = int(self.indices[frame])
        a, b, c = (x[frame] for x in self.joints)
        for k in range(3):
            self.proximal[k].set_data([a[k, 0], b[k, 0]], [a[k, 1], b[k, 1]])
            self.distal[k].set_data([b[k, 0], c[k, 0]], [b[k, 1], c[k, 1]])
        self.platform.set_xy(c)
        self.elbows.set_data(b[:, 0], b[:, 1])
        self.platform_joints.set_data(c[:, 0], c[:, 1])
        self.centroid.set_data(self.centre[i : i + 1, 0], self.centre[i : i + 1, 1])
        self.trace.set_data(self.centre[: i + 1, 0], self.centre[: i + 1, 1])
        for kind, line in self.markers.items():
            shown = [
                e.index
                for e, f in zip(self.events, self.event_frames, strict=True)
                if e.kind == kind and f <= frame
            ]
            line.set_data(self.centre[shown, 0], self.centre[shown, 1])
        flashing = [
            e
            for e, f in zip(self.events, self.event_frames, strict=True)
            if f <= frame < f + self.flash_frames
        ]
        words = [_MARKERS[e.kind][2] if self.compact else e.text for e in flashing[-2:]]
        self.flash.set_text("\n".join(words))
        self.ax.set_facecolor(_FLASH_COLOR if flashing else "white")
        r = self.result.arrays
        margins = (
            f"type I margin {r['type_i_margin'][i]:.2e}   type II margin "
            f"{r['type_ii_margin'][i]:.2e}"
        )
        if self.margins_label is not None:
            self.margins_label.set_text(
                f"I {r['type_i_margin'][i]:.1e}  II {r['type_ii_margin'][i]:.1e}"
            )
        angles = ", ".join(f"{v:+.3f}" for v in self.theta[i])
        return f"theta = ({angles}) rad\n{margins}"

    def line_data(self) -> dict[str, np.ndarray]:
        """What is drawn now, read back from the artists (see `RobotAnimation.line_data`)."""
        return dict(
            proximal=np.array([line.get_xydata() for line in self.proximal]),
            distal=np.array([line.get_xydata() for line in self.distal]),
            platform=np.asarray(self.platform.get_xy())[:3],
            elbows=np.asarray(self.elbows.get_xydata()),
            platform_joints=np.asarray(self.platform_joints.get_xydata()),
            centroid=np.asarray(self.centroid.get_xydata()),
            trace=np.asarray(self.trace.get_xydata()),
            **{
                f"markers {kind}": np.asarray(line.get_xydata())
                for kind, line in self.markers.items()
            },
        )


class RobotAnimation:
    """The animation of one or several (small multiples) trajectories of a result.

    Args:
      result: a `Result`. elements: indices of the trajectories to show (one, or up
        to 16 for small multiples; `[0]` for a single result).
      fps, speed, max_frames: see `plan_frames`. dpi: pixels per inch of the output.
    """

    def __init__(
        self,
        result: Result,
        elements: list[int],
        fps: float = DEFAULT_FPS,
        speed: float = 1.0,
        max_frames: int = DEFAULT_MAX_FRAMES,
        dpi: float = DEFAULT_DPI,
    ):
        if not (dpi > 0 and math.isfinite(dpi)):
            raise ValueError(f"--dpi {dpi}: give a positive number of pixels per inch")
        self.dpi = dpi
        chosen = [(k, result.element(k)) for k in elements]
        self.plan = plan_frames(chosen[0][1].arrays["t"], fps, speed, max_frames)
        flash = max(3, round(FLASH_SECONDS / self.plan.interval))
        self.compact = len(chosen) > 1
        if self.compact:
            cols = math.ceil(math.sqrt(len(chosen)))
            rows = math.ceil(len(chosen) / cols)
            self.figure = Figure(figsize=(2.6 * cols, 2.6 * rows + 0.5))
            axes = self.figure.subplots(rows, cols, squeeze=False).ravel()
            for ax in axes[len(chosen) :]:
                ax.set_axis_off()
        else:
            self.figure = Figure(figsize=(6.0, 6.6))
            axes = [self.figure.add_axes((0.12, 0.15, 0.84, 0.72))]
        self.panels = [
            _Panel(
                ax,
                r,
                frame_samples(
                    r.arrays["t"], self.plan.times, [e.index for e in find_events(r.arrays)]
                ),
                f"element {k}" if result.batch_size else None,
                self.compact,
                flash,
            )
            for ax, (k, r) in zip(axes, chosen, strict=False)
        ]
        box = np.array([p.extent() for p in self.panels])
        low, high = box[:, :2].min(0), box[:, 2:].max(0)
        pad = 0.08 * float(np.max(high - low)) + 1e-3
        for p in self.panels:
            p.ax.set_xlim(low[0] - pad, high[0] + pad)
            p.ax.set_ylim(low[1] - pad, high[1] + pad)
        self.time_text = self.figure.text(0.5, 0.985, "", ha="center", va="top", fontsize=11)
        self.state_text = None
        if not self.compact:
            self.state_text = self.figure.text(0.03, 0.015, "", fontsize=9, family="monospace")
            kinds = {e.kind for e in self.panels[0].events}
            handles = [
                Line2D([], [], marker=m, color=c, ls="none", mec="k", mew=0.5, label=lab)
                for kind, (m, c, lab) in _MARKERS.items()
                if kind in kinds
            ]
            if handles:
                self.figure.legend(handles=handles, loc="lower right", fontsize=8, frameon=False)
        else:
            self.figure.tight_layout(rect=(0, 0, 1, 0.95))

    @property
    def frame_count(self) -> int:
        """Number of frames F."""
        return len(self.plan.times)

    @property
    def frame_size(self) -> tuple[int, int]:
        """Width and height of a frame [px]."""
        w, h = self.figure.get_size_inches() * self.dpi
        return round(w), round(h)

    def draw(self, frame: int) -> None:
        """Brings every artist to frame `frame` (0 to F - 1)."""
        if not 0 <= frame < self.frame_count:
            raise ValueError(f"frame {frame} out of range 0 to {self.frame_count - 1}")
        states = [p.draw(frame) for p in self.panels]
        p = self.panels[0]
        status = p.result.arrays["status"][p.indices[frame]]
        if self.compact:
            self.time_text.set_text(f"t = {self.plan.times[frame]:.3f} s")
        else:
            name = "ok" if status == 0 else next(e.text for e in p.events if e.kind == "stop")
            self.time_text.set_text(f"t = {p.t[p.indices[frame]]:.3f} s   ({name})")
            self.state_text.set_text(states[0])

    def line_data(self, frame: int, panel: int = 0) -> dict[str, np.ndarray]:
        """The data drawn at `frame` in `panel`, read back from the artists: `proximal`,
        `distal` (3, 2, 2) the segments `A_i B_i`, `B_i C_i`; `platform` (3, 2) the
        triangle `C_i`; `elbows`, `platform_joints` (3, 2); `centroid` (1, 2); `trace`
        (n, 2); `markers KIND` (m, 2) the events marked so far."""
        self.draw(frame)
        return self.panels[panel].line_data()

    def sample_index(self, frame: int, panel: int = 0) -> int:
        """The saved sample that `frame` of `panel` shows."""
        return int(self.panels[panel].indices[frame])

    def save(self, path: str | Path) -> None:
        """Writes every frame to `path` (.gif, or .mp4 with ffmpeg) atomically."""
        path = Path(path)
        writer = movie_writer(path, 1.0 / self.plan.interval)

        def write(tmp):
            with writer.saving(self.figure, tmp, self.dpi):
                for frame in range(self.frame_count):
                    self.draw(frame)
                    writer.grab_frame()

        atomic_write(path, write)


class _GifWriter(mpl_animation.PillowWriter):
    """`PillowWriter` with frame durations rounded, not truncated, to milliseconds
    (1000 / 25 fps would truncate to 39 ms), and every frame in one 64-colour palette
    taken from a dozen frames: the drawing has few colours, and with one palette
    Pillow stores only the part of a frame that changed (a third of the size)."""

    def finish(self):
        frames = [f.convert("RGB") for f in self._frames]
        sample = frames[:: max(1, len(frames) // 12)]
        width, height = sample[0].size
        montage = Image.new("RGB", (width, height * len(sample)))
        for k, frame in enumerate(sample):
            montage.paste(frame, (0, k * height))
        palette = montage.quantize(64, dither=Image.Dither.NONE)
        frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
        frames[0].save(
            self.outfile,
            save_all=True,
            append_images=frames[1:],
            duration=round(1000 / self.fps),
            loop=0,
        )


def movie_writer(path: Path, fps: float):
    """The matplotlib writer for `path` by its suffix; `ValueError` if none can write it."""
    suffix = Path(path).suffix.lower()
    if suffix == ".gif":
        return _GifWriter(fps=fps)
    if suffix == ".mp4":
        if not mpl_animation.writers.is_available("ffmpeg"):
            raise ValueError(
                f"{path}: writing .mp4 needs ffmpeg, which is not installed; "
                "write a .gif instead or install ffmpeg"
            )
        return mpl_animation.FFMpegWriter(fps=fps, codec="h264")  # yuv420p, even frame sizes
    raise ValueError(
        f"{path}: unknown animation format {suffix or '(none)'!r}; use one of {', '.join(FORMATS)}"
    )
