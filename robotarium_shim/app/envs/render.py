"""Frames of the environment, drawn with the snapshots' drawing (``figures.draw_snapshot``).

``rgb_array`` draws on an off-screen figure and returns the pixels; ``human`` draws on a
pyplot window and lets its event loop run (on a non-interactive backend it draws
off-screen, and says so once).
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

from controllers.config import Scenario

#: Frame size (inches at 100 dpi): the arena's aspect and room for the legend.
FIGSIZE = (6.4, 4.6)
DPI = 100
NON_INTERACTIVE = ("agg", "pdf", "ps", "svg", "pgf", "cairo", "template")


class SnapshotRenderer:
    """Draws one step of a run as a panel of the snapshots figure, trajectories included."""

    def __init__(self, mode: str, scenario: Scenario, fps: float) -> None:
        self.mode = mode
        self.scenario = scenario
        self.fps = float(fps)
        if mode == "human":
            import matplotlib.pyplot as plt

            self._plt = plt
            self.figure = plt.figure(figsize=FIGSIZE, dpi=DPI)
            self._interactive = plt.get_backend().lower() not in NON_INTERACTIVE
            if not self._interactive:
                warnings.warn(
                    f"render_mode 'human': matplotlib backend {plt.get_backend()!r} has no "
                    "window; frames are drawn off-screen",
                    stacklevel=3,
                )
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=FIGSIZE, dpi=DPI)
            FigureCanvasAgg(self.figure)

    def draw(self, arrays: dict[str, NDArray], k: int) -> NDArray[np.uint8] | None:
        """Draw step ``k`` of ``arrays`` (a run's log arrays, ``draw_snapshot``'s input);
        return the ``(H, W, 3)`` pixels for ``rgb_array``, None for ``human``."""
        from robotarium_shim.app.figures import draw_snapshot

        fig = self.figure
        fig.clear()
        ax = fig.add_axes((0.02, 0.1, 0.96, 0.84))  # the arena fills the frame; legend below
        draw_snapshot(ax, self.scenario, arrays, k, trajectories=True)
        if self.mode == "rgb_array":
            fig.canvas.draw()
            return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        fig.canvas.draw_idle()
        if self._interactive:
            self._plt.pause(1.0 / self.fps)
        else:
            fig.canvas.draw()
        return None

    def close(self) -> None:
        if self.mode == "human":
            self._plt.close(self.figure)
