"""The metrics of a run, computed from its :class:`~robotarium_shim.app.runlog.RunLog`
whatever produced it: ``hetcov run``, a sweep, a MAVLink run, the exported Robotarium
submission (its summary line) and ``hetcov robotarium results`` (a returned run and its
simulated twin) all call :func:`compute_metrics`.  The keys are listed in the README,
"Outputs".

This module is copied into the Robotarium export (``hetcov_metrics.py``): it imports only
numpy, the standard library and the controller's modules.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from controllers.config import Scenario
from controllers.coverage import CoverageState, coverage_state
from controllers.tracker import CoverageTracker, zone_from_config
from robotarium_shim.app.runlog import RunLog

Array = NDArray[np.float64]

# Robot and team shares are taken after the first SHARE_FROM steps (the approach), the
# NEES after NEES_FROM (the prior's transient), as in the README's "Outputs".
SHARE_FROM = 200
NEES_FROM = 100
# final_rmse and final_cost are taken over the last FINAL_STEPS steps; the safety filter
# changed a step's velocities where it moved one by more than INTERVENTION_TOL (m/s), which
# includes the wheel limits; its barriers intervened where a zone, arena or pair row binds.
FINAL_STEPS = 200
INTERVENTION_TOL = 1e-6


def compute_metrics(
    scenario: Scenario,
    log: RunLog,
    errors: dict[str, int],
    seed: int,
    final_points: Array | None = None,
) -> dict:
    """The run's metrics (see README, "Outputs"); ``errors`` are the Robotarium's error
    counts (``collision``, ``boundary``, ``actuator``), ``final_points`` the controlled
    points after the last step."""
    k = len(log)
    metrics: dict = {"scenario": scenario.name, "steps": k, "seed": seed}
    metrics["cost"] = [float(c) for c in log.cost]
    pts = np.asarray(log.points) if k else np.zeros((0, scenario.n_robots, 2))
    if final_points is not None:
        pts = np.concatenate((pts, np.asarray(final_points)[None]), axis=0)
    closest = closest_pair(pts)
    metrics["min_pairwise_distance"] = None if closest is None else closest["distance"]
    margins = []
    for r_idx, robot in enumerate(scenario.robots):
        for zname in robot.zones:
            zone = zone_from_config(scenario.zone(zname))
            margins += [float(zone.barrier(p)[0].min()) for p in pts[:, r_idx]]
    metrics["min_zone_margin"] = min(margins) if margins else None
    metrics["collisions"] = int(errors.get("collision", 0))
    metrics["boundary_violations"] = int(errors.get("boundary", 0))
    metrics["actuator_limit_violations"] = int(errors.get("actuator", 0))
    within, rmse = [], []
    if k:
        truth = np.asarray(log.truth)
        est = np.asarray(log.estimates)
        cov = np.asarray(log.covariances)
        err = est[:, :, :2] - truth[:, :, :2]
        sig = np.sqrt(np.stack((cov[:, :, 0, 0], cov[:, :, 1, 1]), axis=-1))
        for n_t in range(truth.shape[1]):
            after = _after(k, NEES_FROM)
            e, s = np.abs(err[after, n_t]), sig[after, n_t]
            within.append(float(np.mean(e <= 2.0 * s)))
            last = err[-FINAL_STEPS:, n_t]
            rmse.append(float(np.sqrt(np.mean(np.sum(last * last, axis=1)))))
    metrics["within_2sigma"] = within
    metrics["final_rmse"] = rmse
    metrics["step_time_ms"] = time_stats_ms(log.step_time)
    if log.loop_time:
        metrics["loop_time_ms"] = time_stats_ms(log.loop_time)
    statuses = np.asarray(log.filter_status)
    metrics["safety_filter"] = {
        s: int(np.sum(statuses == s)) for s in ("solved", "recovering", "relaxed", "braked")
    }
    metrics["final_cost"] = float(np.mean(log.cost[-FINAL_STEPS:])) if k else None
    if k:  # steps in which a barrier row binds / the filter changed a nominal velocity at all
        rows = (np.asarray(a).any(axis=1) for a in (log.zone_active, log.arena_active,
                                                     log.pair_active))  # fmt: skip
        metrics["safety_filter"]["barrier_steps"] = int(np.sum(np.logical_or.reduce(list(rows))))
        change = np.abs(np.asarray(log.u_safe) - np.asarray(log.u_nominal)).max(axis=(1, 2))
        metrics["safety_filter"]["changed_steps"] = int(np.sum(change > INTERVENTION_TOL))
    if k:
        measured = np.asarray(log.measured)
        metrics["measurement_steps"] = [
            int(np.sum(np.any(measured[:, n_t], axis=1))) for n_t in range(measured.shape[1])
        ]
        metrics.update(team_metrics(log, pts))
        metrics["nees"] = position_nees(log)
    return metrics


def metric_windows(steps: int) -> dict[str, str]:
    """The steps each windowed metric of a ``steps``-step run is taken over, in words:
    ``final`` (final_rmse, final_cost), ``nees`` (nees, within_2sigma) and ``shares``
    (measuring_fraction, multi_robot_fraction)."""

    def after(start: int) -> str:
        return f"after step {start}" if steps > start else f"all {steps} steps"

    final = f"last {FINAL_STEPS} steps" if steps > FINAL_STEPS else f"all {steps} steps"
    return {"final": final, "nees": after(NEES_FROM), "shares": after(SHARE_FROM)}


def time_stats_ms(seconds) -> dict:
    """``median``, ``p95`` and ``max`` of durations given in seconds, in milliseconds
    (None each when there are none)."""
    t = np.asarray(seconds, dtype=np.float64) * 1e3
    if not t.size:
        return {"median": None, "p95": None, "max": None}
    return {
        "median": float(np.median(t)),
        "p95": float(np.percentile(t, 95)),
        "max": float(t.max()),
    }


def closest_pair(points: Array) -> dict | None:
    """The closest two controlled points over all steps of ``points`` ``(K, N, 2)``:
    ``distance`` (m), ``robots`` (numbered from 1) and ``step`` (from 1); None for fewer
    than two robots or no step."""
    n = points.shape[1]
    if n < 2 or not points.shape[0]:
        return None
    i, j = np.triu_indices(n, k=1)
    d = np.linalg.norm(points[:, i] - points[:, j], axis=2)
    step, pair = np.unravel_index(int(np.argmin(d)), d.shape)
    return {
        "distance": float(d[step, pair]),
        "robots": [int(i[pair]) + 1, int(j[pair]) + 1],
        "step": int(step) + 1,
    }


def sensing_cost(scenario: Scenario, controller: CoverageTracker, out_k, lost) -> float:
    """The cost (17) of this step with the scenario's weights f_pc(r): the controller's own
    cost, or, when it partitions with other weights (the ``homogeneous`` variant), (17)
    evaluated at its points under its posterior, so that costs compare across variants
    (:func:`sensing_state`)."""
    return float(sensing_state(scenario, controller, out_k, lost).cost)


def sensing_state(scenario: Scenario, controller: CoverageTracker, step, lost) -> CoverageState:
    """The coverage of a step (a ``StepOutput`` or a ``Plan``) with the scenario's weights
    f_pc(r), whose ``cost`` is (17) and ``cell_costs`` each robot's share: the controller's
    own, or, when it partitions with other weights (the ``homogeneous`` variant), evaluated
    at its points under its posterior."""
    weights = scenario.sensing_weights()
    if np.array_equal(weights, controller.weights):
        return step.coverage
    active = np.setdiff1d(np.arange(weights.size), np.asarray(lost, dtype=np.int64))
    c = scenario.controller
    state = coverage_state(
        step.points[active], weights[active], scenario.arena.bounds, step.density,
        c.coverage_method, c.grid_resolution, mass_floor=c.mass_floor, jacobian=False,
    )  # fmt: skip
    cells = np.zeros(weights.size)
    cells[active] = state.cell_costs
    return CoverageState(
        state.masses, state.first_moments, state.centroids, state.cost, None, None,
        state.method, cell_costs=cells,
    )  # fmt: skip


def _after(k: int, start: int) -> slice:
    """Steps after ``start``, or all of them for a run too short to have any."""
    return slice(start, None) if k > start else slice(0, None)


def team_metrics(log: RunLog, points: Array) -> dict:
    """``per_robot`` (path length of the controlled point, measuring share, steps with an
    active zone / arena / pair row) and ``multi_robot_fraction`` per target."""
    k = len(log)
    measured = np.asarray(log.measured)  # (K, M, N)
    later = measured[_after(k, SHARE_FROM)]
    path = np.linalg.norm(np.diff(points, axis=0), axis=2).sum(axis=0)
    zone, arena, pair = (
        np.asarray(a) for a in (log.zone_active, log.arena_active, log.pair_active)
    )
    per_robot = [
        {
            "robot": i + 1,
            "distance_travelled": float(path[i]),
            "measuring_fraction": float(np.mean(np.any(later[:, :, i], axis=1))),
            "zone_active_steps": int(zone[:, i].sum()),
            "arena_active_steps": int(arena[:, i].sum()),
            "pair_active_steps": int(pair[:, i].sum()),
        }
        for i in range(measured.shape[2])
    ]
    multi = [float(np.mean(later[:, n].sum(axis=1) >= 2)) for n in range(measured.shape[1])]
    return {"per_robot": per_robot, "multi_robot_fraction": multi}


def position_nees(log: RunLog) -> list[float]:
    """Mean position NEES per target, ``e^T P[:2,:2]^-1 e`` (expectation 2 for a consistent
    filter), over the steps after ``NEES_FROM``."""
    k = len(log)
    err = (np.asarray(log.estimates) - np.asarray(log.truth))[_after(k, NEES_FROM), :, :2]
    cov = np.asarray(log.covariances)[_after(k, NEES_FROM), :, :2, :2]
    nees = np.einsum("kni,kni->kn", err, np.linalg.solve(cov, err[..., None])[..., 0])
    return [float(v) for v in nees.mean(axis=0)]
