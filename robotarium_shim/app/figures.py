"""The paper's figures: cost (Fig. 3), estimation errors (Fig. 4), snapshots (Fig. 5),
and the live view of ``hetcov run --show``."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Ellipse, Rectangle

from controllers.cells import cell_geometry
from controllers.config import Scenario
from robotarium_shim.app.atomic import replacing

TARGET_COLORS = ("#e75480", "#2bb39a", "#8e6bd8", "#d98b2b")
ESTIMATE_COLORS = ("#1f4fd1", "#c41cc4", "#4b2a8a", "#8a4b12")
#: Teams larger than this are drawn as dots (no numbers, no sensing circles, no headings) and
#: their measurements as one raster: at 200 robots the paper's style is a solid blot.
LARGE_TEAM = 20
GROUND_COLOR = "#3a7bd5"
AERIAL_COLOR = "#f2c400"


def cell_boundary_polylines(points, weights, domain, spacing: float = 0.004) -> list[np.ndarray]:
    """Polylines ``(K,2)`` of the weighted Voronoi boundaries inside the arena, drawn from
    the exact cell geometry (arcs and segments with exact end points, sampled every
    ``spacing`` m for plotting)."""
    geometry = cell_geometry(np.asarray(points, float), np.asarray(weights, float), tuple(domain))
    return geometry.polylines(spacing)


def _draw_zone(ax: Axes, scenario: Scenario) -> None:
    for z in scenario.zones:
        if z.kind == "ellipse":
            ax.add_patch(
                Ellipse(z.center, 2 * z.a, 2 * z.b, fill=False, ec="#e0b000", lw=2, zorder=2)
            )
        elif z.kind == "disk":
            ax.add_patch(plt.Circle(z.center, z.radius, fill=False, ec="#e0b000", lw=2, zorder=2))
        elif z.kind == "polygon":
            ax.add_patch(
                plt.Polygon(z.vertices, closed=True, fill=False, ec="#e0b000", lw=2, zorder=2)
            )


def _cov_ellipse(mean, cov, nsig: float = 2.0, **kw) -> Ellipse:
    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    w, h = 2 * nsig * np.sqrt(np.maximum(vals[::-1], 0))
    return Ellipse(mean, w, h, angle=angle, **kw)


def draw_snapshot(
    ax: Axes, scenario: Scenario, log_arrays: dict, k: int, trajectories: bool
) -> None:
    """One panel of Fig. 5 at step ``k``."""
    a = scenario.arena
    weights = scenario.partition_weights()  # the cells the controller covered
    pts = log_arrays["points"][k]
    poses = log_arrays["poses"][k]
    truth = log_arrays["truth"][k]
    est = log_arrays["estimates"][k]
    cov = log_arrays["covariances"][k]
    measured = log_arrays["measured"][k]
    ax.add_patch(
        Rectangle((a.xmin, a.ymin), a.xmax - a.xmin, a.ymax - a.ymin, fill=False, ec="k", lw=1.2)
    )
    _draw_zone(ax, scenario)
    large = scenario.n_robots > LARGE_TEAM
    for line in cell_boundary_polylines(pts, weights, a.bounds):
        ax.plot(line[:, 0], line[:, 1], "k-", lw=0.4 if large else 1.0, zorder=3)
    for n in range(truth.shape[0]):
        ax.add_patch(
            _cov_ellipse(
                est[n, :2], cov[n, :2, :2], fc="#9ec5ff", ec="#1f4fd1", alpha=0.55, lw=1, zorder=4
            )
        )
        for i in np.flatnonzero(measured[n]):
            ax.plot(
                [pts[i, 0], truth[n, 0]],
                [pts[i, 1], truth[n, 1]],
                "-" if large else "--",
                color="#1a9e3a",
                lw=0.4 if large else 1,
                alpha=0.5 if large else 1.0,
                zorder=5,
            )
        ax.plot(*truth[n, :2], "D", color=TARGET_COLORS[n % 4], mec="k", ms=7, zorder=8)
    if large:
        ground = np.array([r.kind == "ground" for r in scenario.robots])
        for mask, color in ((ground, GROUND_COLOR), (~ground, AERIAL_COLOR)):
            ax.plot(pts[mask, 0], pts[mask, 1], "o", color=color, mec="k", mew=0.3, ms=3.2,
                    zorder=7)  # fmt: skip
    for i, robot in enumerate(() if large else scenario.robots):
        color = GROUND_COLOR if robot.kind == "ground" else AERIAL_COLOR
        ax.add_patch(
            plt.Circle(
                pts[i],
                robot.sensing_radius,
                fill=False,
                ec="#1a9e3a",
                lw=0.8,
                ls="-",
                alpha=0.7,
                zorder=3,
            )
        )
        ax.plot(*poses[i, :2], "s", color=color, mec="k", ms=8, zorder=7)
        ax.plot([poses[i, 0], pts[i, 0]], [poses[i, 1], pts[i, 1]], "k-", lw=1.5, zorder=7)
        ax.annotate(
            str(i + 1),
            poses[i, :2],
            xytext=(5, 5),
            textcoords="offset points",
            fontsize=8,
            color="k",
            weight="bold",
            zorder=9,
        )
    if trajectories:
        T = log_arrays["truth"][: k + 1]
        E = log_arrays["estimates"][: k + 1]
        for n in range(T.shape[1]):
            for path, colors, lw, what in ((T, TARGET_COLORS, 1.5, "true"),
                                           (E, ESTIMATE_COLORS, 1.0, "estimate")):  # fmt: skip
                ax.plot(path[:, n, 0], path[:, n, 1], "-", color=colors[n % 4], lw=lw, zorder=6,
                        label=f"target {n + 1} {what}")  # fmt: skip
        if T.shape[1] <= len(TARGET_COLORS):
            ax.legend(
                loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=6, frameon=False
            )
    ax.set_xlim(a.xmin - 0.05, a.xmax + 0.05)
    ax.set_ylim(a.ymin - 0.05, a.ymax + 0.05)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"step {k + 1}", fontsize=9)


def write_cost(path: Path, scenario: Scenario, arrays: dict) -> None:
    """Fig. 3: the coverage cost (17) per step."""
    k = arrays["cost"].size
    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=150)
    ax.plot(np.arange(1, k + 1), arrays["cost"], color="#1f4fd1", lw=1.2)
    ax.set_xlabel("time step k")
    ax.set_ylabel("cost C(p, k)  (17)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("Instantaneous coverage cost (Fig. 3)")
    save(fig, path)


def write_estimation_error(path: Path, scenario: Scenario, arrays: dict) -> None:
    """Fig. 4: each target's x and y position error with its 2-sigma band."""
    truth, est, cov = arrays["truth"], arrays["estimates"], arrays["covariances"]
    k, m = truth.shape[:2]
    # constrained layout keeps the title clear of the first row however many targets
    fig, axes = plt.subplots(
        m, 2, figsize=(9, 2.4 * m), dpi=150, sharex=True, squeeze=False, layout="constrained"
    )
    steps = np.arange(1, k + 1)
    for n in range(m):
        for axis, name in enumerate("xy"):
            ax = axes[n, axis]
            err = est[:, n, axis] - truth[:, n, axis]
            two_sigma = 2 * np.sqrt(cov[:, n, axis, axis])
            ax.fill_between(steps, -two_sigma, two_sigma, color="#9ec5ff", alpha=0.6, label="±2σ")
            ax.plot(steps, err, color=TARGET_COLORS[n % 4], lw=1.0, label="error")
            ax.axhline(0, color="k", lw=0.5)
            lim = max(0.05, float(np.percentile(np.abs(err), 99)) * 1.5)
            ax.set_ylim(-lim, lim)
            ax.set_ylabel(f"{name} error (m)")
            ax.set_title(f"target {n + 1}, {name}-position", fontsize=9)
            ax.grid(True, alpha=0.3)
            if n == 0 and axis == 0:
                ax.legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time step k")
    fig.suptitle("Position estimation error with two standard deviations (Fig. 4)", fontsize=10)
    save(fig, path)


def save(fig, path: Path) -> None:
    """Lay out, write atomically (a half-written PNG never replaces a good one), close."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    try:
        with replacing(path) as tmp:
            fig.savefig(tmp)
    finally:
        plt.close(fig)


SNAPSHOT_PANELS = 12


def snapshot_steps(k: int, panels: int = SNAPSHOT_PANELS) -> list[int]:
    """The step indices of Fig. 5's panels: evenly spaced from the first to the last step."""
    return sorted({int(round(v)) for v in np.linspace(0, k - 1, min(panels, k))})


def snapshot_figure(scenario: Scenario, arrays: dict):
    """Fig. 5: twelve panels (a)-(l) from the first step to the last, the trajectories on
    the last; the caption laid out above the panels (constrained layout gives it its own
    row: tight_layout ignores a suptitle, which then ran into the panels' titles)."""
    picks = snapshot_steps(arrays["cost"].size)
    cols = 3
    rows = int(np.ceil(len(picks) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.3 * rows), dpi=120,
                             squeeze=False, layout="constrained")  # fmt: skip
    for n, (ax, p) in enumerate(zip(axes.ravel(), picks, strict=False)):
        draw_snapshot(ax, scenario, arrays, p, trajectories=(p == picks[-1]))
        ax.set_title(f"({chr(ord('a') + n)}) step {p + 1}", fontsize=9)
    for ax in axes.ravel()[len(picks) :]:
        ax.set_axis_off()
    fig.suptitle(fit_caption(snapshot_caption(scenario), fig, fontsize=9), fontsize=9)
    return fig


def fit_caption(text: str, fig, fontsize: float) -> str:
    """``text`` with each line wrapped to the figure's width (an average character is about
    half a font size wide; 15% kept as margin): a 20-robot team's list of ids ran past both
    edges of the figure as one line."""
    width_pt = fig.get_figwidth() * 72.0
    per_line = max(20, int(0.85 * width_pt / (0.5 * fontsize)))
    return "\n".join("\n".join(textwrap.wrap(line, per_line)) or line for line in text.split("\n"))


def write_snapshots(path: Path, scenario: Scenario, arrays: dict) -> None:
    """Fig. 5 (:func:`snapshot_figure`) written to ``path``."""
    save(snapshot_figure(scenario, arrays), path)


def snapshot_caption(scenario: Scenario) -> str:
    """Fig. 5's legend line, naming the scenario's own ground and aerial robots."""
    kinds = [r.kind for r in scenario.robots]
    ground = [i + 1 for i, k in enumerate(kinds) if k == "ground"]
    aerial = [i + 1 for i, k in enumerate(kinds) if k != "ground"]
    hills = "hills" if len(scenario.zones) > 1 else "hill"
    if scenario.n_robots > LARGE_TEAM:
        return (
            f"{len(ground)} ground robots (blue dots, kept off the {hills}) and {len(aerial)} "
            "aerial robots (yellow dots) at their sensor points, measurement links (green),\n"
            f"weighted Voronoi cells (black), 2σ posteriors (blue), true targets (diamonds), "
            f"{hills} (yellow); on the last panel the targets' true paths (thick) and estimates"
        )

    def span(ids: list[int]) -> str:
        if not ids:
            return "none"
        if ids == list(range(ids[0], ids[-1] + 1)) and len(ids) > 1:
            return f"{ids[0]}-{ids[-1]}"
        return ", ".join(map(str, ids))

    return (
        f"Robots (squares; {span(ground)} ground: blue, {span(aerial)} aerial: yellow), sensing "
        "circles (green), measurement links (dashed), weighted Voronoi cells (black), "
        f"2σ posteriors (blue), true targets (diamonds), {hills} (yellow)"
    )


def step_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first step, length)`` of each run of True in ``mask``, steps numbered from 1."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a) + 1, int(b - a)) for a, b in zip(starts, ends, strict=True)]


def write_measurement_raster(path: Path, scenario: Scenario, arrays: dict) -> None:
    """``measurements.png``: for each robot, the steps in which it measured each target."""
    measured = arrays["measured"]
    k, m, n = measured.shape
    if n > LARGE_TEAM:
        _write_team_raster(path, scenario, measured)
        return
    fig, axes = plt.subplots(
        n, 1, figsize=(9, 0.55 * n * max(m, 2) + 0.8), dpi=150, sharex=True, squeeze=False
    )
    for i, ax in enumerate(axes[:, 0]):
        robot = scenario.robots[i]
        for t in range(m):
            ax.broken_barh(
                step_runs(measured[:, t, i]), (t + 0.6, 0.8), color=TARGET_COLORS[t % 4], lw=0
            )
        ax.set_ylim(0.4, m + 0.6)
        ax.set_yticks(range(1, m + 1), [f"T{t + 1}" for t in range(m)], fontsize=7)
        ax.set_ylabel(
            f"robot {i + 1}\n{robot.kind}, r={robot.sensing_radius:g}",
            rotation=0, ha="right", va="center", fontsize=7,
        )  # fmt: skip
        ax.set_xlim(0, k + 1)
        ax.grid(True, axis="x", alpha=0.3)
    axes[-1, 0].set_xlabel("time step k")
    fig.suptitle(
        "Who measured which target (3): a bar over every step with a measurement", fontsize=9
    )
    save(fig, path)


def _write_team_raster(path: Path, scenario: Scenario, measured: np.ndarray) -> None:
    """``measurements.png`` for a large team: one row per robot (ground robots first), one
    column per step, coloured by how many targets the robot measured; and per target, how
    many robots measured it."""
    k, m, n = measured.shape
    order = sorted(range(n), key=lambda i: (scenario.robots[i].kind != "ground", i))
    count = measured.sum(axis=1)[:, order].T  # (robots, steps)
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(10, 7), dpi=150, sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    img = top.imshow(count, aspect="auto", interpolation="nearest", cmap="viridis",
                     extent=(0.5, k + 0.5, n + 0.5, 0.5))  # fmt: skip
    n_ground = sum(r.kind == "ground" for r in scenario.robots)
    top.axhline(n_ground + 0.5, color="w", lw=0.8)
    top.set_ylabel(f"robot (ground 1-{n_ground}, then aerial)")
    top_count = max(1, int(count.max()))
    fig.colorbar(img, ax=top, label="targets measured", ticks=range(top_count + 1))
    per_target = measured.sum(axis=2)  # (steps, targets)
    for t in range(m):
        bottom.plot(np.arange(1, k + 1), per_target[:, t], lw=0.8, color=TARGET_COLORS[t % 4])
    bottom.set_ylabel("robots measuring\neach target")
    bottom.set_xlabel("time step k")
    bottom.grid(True, alpha=0.3)
    fig.suptitle(f"Who measured what (3): {n} robots, {m} targets", fontsize=9)
    save(fig, path)


#: The figures of a run, in the order they are drawn: file name and writer.
FIGURES = (
    ("cost.png", write_cost),
    ("estimation_error.png", write_estimation_error),
    ("snapshots.png", write_snapshots),
    ("measurements.png", write_measurement_raster),
)


class LiveView:
    """Overlays drawn on the Robotarium figure during ``hetcov run --show``."""

    def __init__(self, ax: Axes, scenario: Scenario, controller, every: int = 3) -> None:
        self.ax = ax
        self.scenario = scenario
        self.controller = controller
        self.every = every
        self.artists: list = []
        _draw_zone(ax, scenario)

    def update(self, k: int, poses, out_k, truth, measurements) -> None:
        if k % self.every:
            return
        for a in self.artists:
            a.remove()
        self.artists = []
        ax = self.ax
        pts = out_k.points
        for line in cell_boundary_polylines(
            pts, self.controller.weights, self.controller.domain, 0.01
        ):
            self.artists += ax.plot(line[:, 0], line[:, 1], "k-", lw=0.8)
        for i, robot in enumerate(self.scenario.robots):
            c = plt.Circle(pts[i], robot.sensing_radius, fill=False, ec="#1a9e3a", lw=0.6)
            ax.add_patch(c)
            self.artists.append(c)
        for n, est in enumerate(self.controller.kalman.estimates):
            e = _cov_ellipse(est.x[:2], est.P[:2, :2], fc="#9ec5ff", ec="#1f4fd1", alpha=0.5)
            ax.add_patch(e)
            self.artists.append(e)
            self.artists += ax.plot(*truth[n, :2], "D", color=TARGET_COLORS[n % 4], mec="k")
        for m in measurements:
            self.artists += ax.plot(
                [pts[m.robot, 0], truth[m.target, 0]],
                [pts[m.robot, 1], truth[m.target, 1]],
                "--",
                color="#1a9e3a",
                lw=0.8,
            )
        ax.figure.canvas.draw_idle()
        ax.figure.canvas.flush_events()
