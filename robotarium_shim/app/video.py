"""``run.mp4``: a run as the Robotarium shows one, one frame per step at its 0.033 s.

Each frame is Fig. 5's panel of that step (:func:`robotarium_shim.app.figures.draw_snapshot`:
arena, hill, weighted Voronoi cells, robots, sensing circles, measurement links, true
targets and 2-sigma estimates), with the step and time in the title and a bar of how far
the run has come.  Frames are drawn from the logged arrays, whatever produced them
(``hetcov run --video``, ``hetcov robotarium results --video``).

The encoder is ffmpeg's libx264 through ``imageio-ffmpeg`` (the ``video`` extra): its
wheel ships a static ffmpeg, so ``pip install 'hetcov[video]'`` is all it takes, with no
system package; frames are piped to it as raw RGB, and it writes H.264 in yuv420p, which
browsers and players open.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from controllers.config import Scenario
from robotarium_shim.app.atomic import replacing
from robotarium_shim.app.figures import ESTIMATE_COLORS, TARGET_COLORS, draw_snapshot
from robotarium_shim.app.progress import Progress

VIDEO_FILE = "run.mp4"
#: The Robotarium's period: one frame per step plays the run at its real speed.
STEP_SECONDS = 0.033
FPS = 1.0 / STEP_SECONDS
#: Frame size (px): multiples of 16 (H.264 macroblocks), the arena's 1.6 aspect ratio.
FRAME_SIZE = (1024, 640)
DPI = 100
#: Steps of the targets' recent path drawn behind them (3 s).
TRAIL_STEPS = 90
CAPTION = (
    "squares: robots (blue ground, yellow aerial) and their sensing circles (green); black: "
    "weighted Voronoi cells; yellow: hill\ndiamonds: targets (dotted: their last 3 s); +: "
    "estimates with their 2σ ellipses (blue); dashed: measurements"
)


class VideoUnavailable(RuntimeError):
    """The encoder (imageio-ffmpeg) is not installed."""


def encoder():
    """The ``imageio_ffmpeg`` module.

    Raises:
        VideoUnavailable: it is not installed (with the command that installs it).
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoUnavailable(
            "a video needs imageio-ffmpeg (it ships ffmpeg): pip install 'hetcov[video]'"
        ) from None
    return imageio_ffmpeg


def write_video(
    path: str | Path, scenario: Scenario, arrays: dict, *, progress: bool = True
) -> None:
    """Write the run in ``arrays`` (``RunLog.arrays()``) as an MP4 at ``path``, one frame
    per step at :data:`FPS`, atomically (a failed or interrupted encoding leaves no file).

    Raises:
        VideoUnavailable: imageio-ffmpeg is not installed.
        OSError: the file cannot be written, or ffmpeg failed.
    """
    ffmpeg = encoder()
    k = int(np.asarray(arrays["cost"]).size)
    w, h = FRAME_SIZE
    fig = plt.figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    ax = fig.add_axes((0.01, 0.09, 0.98, 0.85))
    # the frame's limits are fixed (draw_snapshot sets them): skip the data-limit update of
    # every patch added, a sixth of a frame's drawing time
    ax._update_patch_limits = lambda patch: None  # type: ignore[method-assign]
    for spine in ax.spines.values():
        spine.set_visible(False)
    fig.text(0.5, 0.06, CAPTION, ha="center", va="center", fontsize=7)
    bar_ax = fig.add_axes((0.1, 0.015, 0.8, 0.022))
    bar_ax.set_xlim(0, 1)
    bar_ax.set_ylim(0, 1)
    bar_ax.set_xticks([])
    bar_ax.set_yticks([])
    (bar,) = bar_ax.fill([0, 0, 0, 0], [0, 0, 1, 1], color="#1f4fd1", animated=True)
    bars = Progress(k, enabled=progress, label="frames")
    try:
        with replacing(Path(path)) as tmp:
            writer = ffmpeg.write_frames(
                str(tmp), (w, h), fps=FPS, codec="libx264", pix_fmt_out="yuv420p",
                quality=7, macro_block_size=16, ffmpeg_log_level="error",
            )  # fmt: skip
            writer.send(None)
            try:
                background = _static_background(fig, ax, scenario, arrays)
                for step in range(k):
                    fig.canvas.restore_region(background)
                    before = set(ax.get_children())
                    draw_snapshot(ax, scenario, arrays, step, trajectories=False)
                    _draw_estimates_and_trails(ax, arrays, step)
                    ax.set_title(
                        f"{scenario.name}: step {step + 1} of {k}, t = "
                        f"{(step + 1) * STEP_SECONDS:.2f} s", fontsize=10,
                    )  # fmt: skip
                    done = (step + 1) / k
                    bar.set_xy([[0, 0], [done, 0], [done, 1], [0, 1]])
                    new = [a for a in ax.get_children() if a not in before]
                    for artist in sorted(new, key=lambda a: a.get_zorder()):
                        ax.draw_artist(artist)
                    ax.draw_artist(ax.title)
                    bar_ax.draw_artist(bar)
                    frame = np.asarray(fig.canvas.buffer_rgba())[:, :, :3]
                    writer.send(np.ascontiguousarray(frame))
                    for artist in new:  # cheaper than clearing the axes
                        artist.remove()
                    bars.update(step + 1)
            finally:
                writer.close()
    except (RuntimeError, BrokenPipeError) as exc:  # ffmpeg's own failure
        raise OSError(f"{path}: ffmpeg failed: {exc}") from None
    finally:
        bars.close()
        plt.close(fig)


def _static_background(fig, ax, scenario: Scenario, arrays: dict):
    """Draw what every frame shares (the caption, the bar's frame, the axes as
    :func:`draw_snapshot` sets them up, no title) once, and return it as pixels to restore
    before each frame (matplotlib's blitting: redrawing the caption's text on every frame
    cost more than the rest of it)."""
    before = set(ax.get_children())
    draw_snapshot(ax, scenario, arrays, 0, trajectories=False)
    for artist in [a for a in ax.get_children() if a not in before]:
        artist.remove()
    ax.set_title("")
    fig.canvas.draw()
    return fig.canvas.copy_from_bbox(fig.bbox)


def _draw_estimates_and_trails(ax, arrays: dict, step: int) -> None:
    """The estimates' means (+) and the targets' last :data:`TRAIL_STEPS` steps (dotted)."""
    est = arrays["estimates"][step]
    trail = arrays["truth"][max(0, step - TRAIL_STEPS) : step + 1]
    for n in range(est.shape[0]):
        ax.plot(trail[:, n, 0], trail[:, n, 1], ":", color=TARGET_COLORS[n % len(TARGET_COLORS)],
                lw=1.2, zorder=6)  # fmt: skip
        ax.plot(est[n, 0], est[n, 1], "+", color=ESTIMATE_COLORS[n % len(ESTIMATE_COLORS)],
                ms=10, mew=2, zorder=9)  # fmt: skip
