"""A returned Robotarium run against its simulated twin: ``sim_vs_real.json`` and
``sim_vs_real.png`` of ``hetcov robotarium results``.

Both runs are :class:`~robotarium_shim.app.runlog.RunLog` s with their metrics from
:func:`~robotarium_shim.app.metrics.compute_metrics`; compared are the per-robot position
deviation at every step (of the poses each step started from), the cost (17), RMSE and
NEES per target, the steps with a binding barrier row, the closest pair, the Robotarium's
error counts and the step time distributions.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from controllers.config import Scenario
from robotarium_shim.app.figures import GROUND_COLOR, TARGET_COLORS, _draw_zone, save
from robotarium_shim.app.metrics import closest_pair
from robotarium_shim.app.run_files import ROBOTARIUM_STEP
from robotarium_shim.app.runlog import RunLog

#: The deviation the issue expects for the same controller, seed and simulator maths.
EXPECTED_DEVIATION_M = 1e-3


def _side(log: RunLog, m: dict) -> dict:
    """One run's numbers for the comparison."""
    active = sum(np.asarray(a).sum(axis=0) for a in (log.zone_active, log.arena_active,
                                                      log.pair_active))  # fmt: skip
    return {
        "final_rmse": m["final_rmse"],
        "nees": m.get("nees", []),
        "final_cost": m["final_cost"],
        "barrier_steps": m["safety_filter"].get("barrier_steps"),
        "changed_steps": m["safety_filter"].get("changed_steps"),
        "barrier_active_steps_per_robot": [int(v) for v in np.atleast_1d(active)],
        "safety_filter": {
            k: m["safety_filter"][k] for k in ("solved", "recovering", "relaxed", "braked")
        },  # fmt: skip
        "closest_pair": closest_pair(np.asarray(log.points)),
        "collisions": m["collisions"],
        "boundary_violations": m["boundary_violations"],
        "actuator_limit_violations": m["actuator_limit_violations"],
        "step_time_ms": m["step_time_ms"],
        "loop_time_ms": m.get("loop_time_ms"),
    }


def compare_runs(
    real: RunLog, real_metrics: dict, sim: RunLog, sim_metrics: dict, *, generation: str,
    scenario_poses: np.ndarray,
) -> dict:  # fmt: skip
    """``sim_vs_real.json``: the returned run (``real``) against the simulated one.

    ``deviation_m`` is ``|p_real(k) - p_sim(k)|`` of each robot's position (m) at each
    step; ``start_offset_m`` how far the returned run's first poses were from the
    scenario's (0 on the classic generation; the 2.x start-up drive stops within 5 cm)."""
    k = min(len(real), len(sim))
    pr = np.asarray(real.poses)[:k, :, :2]
    ps = np.asarray(sim.poses)[:k, :, :2]
    dev = np.linalg.norm(pr - ps, axis=2)  # (K, N)
    cost_r, cost_s = np.asarray(real.cost[:k]), np.asarray(sim.cost[:k])
    start = np.linalg.norm(pr[0] - np.asarray(scenario_poses)[:, :2], axis=1)
    worst = np.unravel_index(int(np.argmax(dev)), dev.shape)
    return {
        "steps": k,
        "generation": generation,
        "start_offset_m": float(start.max()),
        "deviation_m": {
            "max": float(dev.max()),
            "mean": float(dev.mean()),
            "step_of_max": int(worst[0]) + 1,
            "robot_of_max": int(worst[1]) + 1,
            "max_per_robot": [float(v) for v in dev.max(axis=0)],
            "final_per_robot": [float(v) for v in dev[-1]],
            "per_step_max": [float(v) for v in dev.max(axis=1)],
            "per_robot_per_step": [[float(v) for v in row] for row in dev.T],
        },
        "within_1mm": bool(dev.max() < EXPECTED_DEVIATION_M),
        "cost": {
            "real_final": real_metrics["final_cost"],
            "sim_final": sim_metrics["final_cost"],
            "max_abs_difference": float(np.abs(cost_r - cost_s).max()),
            "max_relative_difference": float(np.max(np.abs(cost_r - cost_s) / cost_s)),
        },
        "real": _side(real, real_metrics),
        "sim": _side(sim, sim_metrics),
    }


def write_comparison_figure(
    path, scenario: Scenario, real: dict, sim: dict, comparison: dict
) -> None:
    """``sim_vs_real.png``: deviation per robot over time, the paths, the cost, RMSE and
    NEES per target, the step time distributions and a table of the rest."""
    fig = plt.figure(figsize=(17, 9), dpi=110, layout="constrained")
    grid = fig.add_gridspec(2, 4)
    dev_ax = fig.add_subplot(grid[0, :2])
    path_ax = fig.add_subplot(grid[0, 2])
    cost_ax = fig.add_subplot(grid[0, 3])
    rmse_ax, nees_ax, time_ax, table_ax = (fig.add_subplot(grid[1, c]) for c in range(4))
    k = comparison["steps"]
    steps = np.arange(1, k + 1)
    colors = plt.colormaps["tab10"]
    dev = np.asarray(comparison["deviation_m"]["per_robot_per_step"]) * 1e3
    for i, row in enumerate(dev):
        dev_ax.plot(steps, row, lw=1.0, color=colors(i % 10), label=f"robot {i + 1}")
    dev_ax.axhline(1.0, color="k", lw=0.6, ls=":", label="1 mm")
    dev_ax.set_xlabel("time step k")
    dev_ax.set_ylabel("|p_real - p_sim| (mm)")
    d = comparison["deviation_m"]
    where = (
        "bit for bit at every step"
        if d["max"] == 0
        else f"robot {d['robot_of_max']}, step {d['step_of_max']}"
    )
    dev_ax.set_title(
        f"Position deviation per robot: max {d['max'] * 1e3:.3g} mm ({where}); start offset "
        f"{comparison['start_offset_m'] * 1e3:.3g} mm",
        fontsize=9,
    )
    dev_ax.legend(fontsize=7, ncol=6, loc="upper left")
    dev_ax.grid(True, alpha=0.3)
    _draw_paths(path_ax, scenario, real, sim, k, colors)
    cost_ax.plot(steps, real["cost"][:k], color="#c0392b", lw=1.2, label="returned (real)")
    cost_ax.plot(steps, sim["cost"][:k], color=GROUND_COLOR, lw=1.0, ls="--", label="simulated")
    cost_ax.set_yscale("log")
    cost_ax.set_xlabel("time step k")
    cost_ax.set_title("Coverage cost (17)", fontsize=9)
    cost_ax.legend(fontsize=7)
    cost_ax.grid(True, which="both", alpha=0.3)
    r, s = comparison["real"], comparison["sim"]
    _bars(rmse_ax, r["final_rmse"], s["final_rmse"], "final RMSE (m), last 200 steps")
    _bars(nees_ax, r["nees"], s["nees"], "position NEES (2: consistent)")
    nees_ax.axhline(2.0, color="k", lw=0.6, ls=":")
    _step_times(time_ax, real, sim)
    _table(table_ax, comparison)
    fig.suptitle(
        f"Returned Robotarium run (rps {comparison['generation']}) against the local simulator: "
        f"same scenario, seed and controller, {k} steps", fontsize=11,
    )  # fmt: skip
    save(fig, path)


def _draw_paths(ax, scenario: Scenario, real: dict, sim: dict, k: int, colors) -> None:
    a = scenario.arena
    ax.add_patch(plt.Rectangle((a.xmin, a.ymin), a.xmax - a.xmin, a.ymax - a.ymin, fill=False,
                               ec="k", lw=1.0))  # fmt: skip
    _draw_zone(ax, scenario)
    for i in range(real["poses"].shape[1]):
        ax.plot(real["poses"][:k, i, 0], real["poses"][:k, i, 1], "-", color=colors(i % 10),
                lw=1.2)  # fmt: skip
        ax.plot(sim["poses"][:k, i, 0], sim["poses"][:k, i, 1], "--", color="k", lw=0.6)
        ax.plot(*real["poses"][0, i, :2], "o", color=colors(i % 10), ms=4)
    for n in range(real["truth"].shape[1]):
        ax.plot(real["truth"][:k, n, 0], real["truth"][:k, n, 1], ":",
                color=TARGET_COLORS[n % 4], lw=1.0)  # fmt: skip
    ax.set_xlim(a.xmin - 0.05, a.xmax + 0.05)
    ax.set_ylim(a.ymin - 0.05, a.ymax + 0.05)
    ax.set_aspect("equal")
    ax.set_title("Robot paths: returned (colour), simulated (black dashed);\ntargets (dotted)",
                 fontsize=9)  # fmt: skip


def _bars(ax, real: list, sim: list, title: str) -> None:
    x = np.arange(len(real))
    ax.bar(x - 0.2, real, 0.4, color="#c0392b", label="returned")
    ax.bar(x + 0.2, sim, 0.4, color=GROUND_COLOR, label="simulated")
    ax.set_xticks(x, [f"target {n + 1}" for n in x])
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, axis="y", alpha=0.3)


def _step_times(ax, real: dict, sim: dict) -> None:
    series = [("returned: controller step", real["step_time"], "#c0392b"),
              ("simulated: controller step", sim["step_time"], GROUND_COLOR)]  # fmt: skip
    if "loop_time" in real:
        series.append(("returned: loop between step() calls", real["loop_time"], "#7d3c98"))
    top = max(float(np.max(t)) for _, t, _ in series) * 1e3
    bins = np.linspace(0.0, max(top, ROBOTARIUM_STEP * 1e3) * 1.05, 60)
    for label, t, color in series:
        ax.hist(np.asarray(t) * 1e3, bins=bins, histtype="step", lw=1.2, color=color, label=label)
    ax.axvline(ROBOTARIUM_STEP * 1e3, color="k", lw=0.8, ls=":", label="0.033 s")
    ax.set_xlabel("ms")
    ax.set_ylabel("steps")
    ax.set_title("Step time distributions", fontsize=9)
    ax.legend(fontsize=6)


def _table(ax, c: dict) -> None:
    r, s = c["real"], c["sim"]

    def pair(p):
        if p is None:
            return "-"
        return f"{p['distance']:.3f} m ({p['robots'][0]}-{p['robots'][1]}, k {p['step']})"

    rows = [
        ("barrier steps", r["barrier_steps"], s["barrier_steps"]),
        ("filter changed", r["changed_steps"], s["changed_steps"]),
        ("closest pair", pair(r["closest_pair"]), pair(s["closest_pair"])),
        ("collisions", r["collisions"], s["collisions"]),
        ("boundary", r["boundary_violations"], s["boundary_violations"]),
        ("actuator", r["actuator_limit_violations"], s["actuator_limit_violations"]),
        ("relaxed / braked", f"{r['safety_filter']['relaxed']} / {r['safety_filter']['braked']}",
         f"{s['safety_filter']['relaxed']} / {s['safety_filter']['braked']}"),
        ("final cost", f"{c['cost']['real_final']:.4g}", f"{c['cost']['sim_final']:.4g}"),
        ("max cost diff.", f"{100 * c['cost']['max_relative_difference']:.3g} %", ""),
    ]  # fmt: skip
    ax.set_axis_off()
    table = ax.table(cellText=[[a, str(b), str(d)] for a, b, d in rows],
                     colLabels=["", "returned", "simulated"], loc="center", cellLoc="left",
                     colWidths=[0.3, 0.35, 0.35], bbox=(-0.05, 0.1, 1.1, 0.8))  # fmt: skip
    table.auto_set_font_size(False)
    table.set_fontsize(7)
    ax.set_title("The rest", fontsize=9)
