"""Closed-loop controller step at swarm scale: ``CoverageTracker.step`` per control period.

For each team size N and target count M, the ``swarm`` scenario family
(``controllers.swarm.swarm_mapping(N, M, default_rng(0))``: N robots, half ground and kept
off the hills, half aerial, M coordinated-turn targets, an arena that grows with N) runs in
closed loop: the world moves the targets and draws the measurements, the controller steps,
and the robots follow its unicycle commands by exact unicycle integration over one period.
Only ``CoverageTracker.step`` is timed (the world and the integration are not), over
``--steps`` steps after ``--warmup`` warm-up steps; its three phases are timed as well
(the Kalman predict/correct, the coverage calls, the safety filter's QP).

The anchor, timed in the same run: the Robotarium's own barrier certificate
``rps.utilities.barrier_certificates.create_unicycle_barrier_certificate_with_boundary``
(PyPI robotarium-python-simulator; the scenario's arena as its boundary) on the same poses
and nominal commands, ``--anchor-calls`` calls at N <= 100 and fewer beyond (it takes
seconds a call at N = 200); above ``--anchor-max-n`` (200) it is not timed -- at N = 500 it
builds a dense 124,750 x 1000 constraint matrix (over 3 GB with cvxopt's copies) -- and
``anchor_median_ms`` is null.

Prints one JSON object on stdout, ``{"results": [{"n", "targets", "step_median_ms",
"step_p95_ms", "kalman_median_ms", "coverage_median_ms", "qp_median_ms", "anchor_median_ms",
...}, ...], "load": [...], ...}``; progress on stderr.  ``--json-out PATH`` also writes it to
PATH (what ``bench/plot_step.py PATH docs/step_scaling.png`` draws and tabulates)::

    python bench/step.py --json-out step.json
    python bench/plot_step.py step.json docs/step_scaling.png   # prints the table
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rps.utilities.barrier_certificates import (  # noqa: E402
    create_unicycle_barrier_certificate_with_boundary,
)

from controllers.config import draw_priors, scenario_from_mapping  # noqa: E402
from controllers.swarm import swarm_mapping  # noqa: E402
from controllers.tracker import CoverageTracker, measurement_model  # noqa: E402
from vehicles.targets import VirtualTargets, world_streams  # noqa: E402


class PhaseTimer:
    """Wraps a callable and adds its wall time to a per-step total."""

    def __init__(self, fn):
        self.fn = fn
        self.total = 0.0

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - t0

    def take(self) -> float:
        t, self.total = self.total, 0.0
        return t


def integrate_unicycle(poses: np.ndarray, commands: np.ndarray, dt: float) -> np.ndarray:
    """Exact unicycle motion over ``dt`` under constant ``[v, w]`` (poses ``(N,3)``)."""
    v, w = commands[:, 0], commands[:, 1]
    th = poses[:, 2]
    small = np.abs(w) < 1e-9
    ws = np.where(small, 1.0, w)
    dx = np.where(small, v * dt * np.cos(th), v / ws * (np.sin(th + w * dt) - np.sin(th)))
    dy = np.where(small, v * dt * np.sin(th), -v / ws * (np.cos(th + w * dt) - np.cos(th)))
    out = poses.copy()
    out[:, 0] += dx
    out[:, 1] += dy
    out[:, 2] = np.arctan2(np.sin(th + w * dt), np.cos(th + w * dt))
    return out


def closed_loop(n: int, m: int, steps: int, warmup: int, seed: int, anchor_calls: int) -> dict:
    """Run the closed loop for ``warmup + steps`` steps and time it (module docstring);
    ``anchor_calls = 0``: the anchor is not timed."""
    scenario = scenario_from_mapping(swarm_mapping(n, m, np.random.default_rng(0)))
    target_rng, sensor_rng, prior_rng = world_streams(seed)
    scenario = draw_priors(scenario, prior_rng)
    ctl = CoverageTracker.from_scenario(scenario)
    world = VirtualTargets.from_scenario(scenario)
    sensing = measurement_model(scenario)
    kalman = PhaseTimer(ctl.kalman.step)
    ctl.kalman.step = kalman  # type: ignore[method-assign]
    qp = PhaseTimer(ctl.safety.filter)
    ctl.safety.filter = qp  # type: ignore[method-assign]
    coverage = PhaseTimer(ctl.coverage)  # the tracker's own coverage function (39)'s input
    ctl.coverage = coverage
    dt = scenario.platform.time_step
    poses = np.array([r.initial_pose for r in scenario.robots], dtype=np.float64)
    rows = {"step": [], "kalman": [], "coverage": [], "qp": []}
    sampled: list[tuple[np.ndarray, np.ndarray]] = []
    every = max(1, steps // max(1, anchor_calls))
    status: dict[str, int] = {}
    measured = 0
    try:
        for k in range(warmup + steps):
            world.step(target_rng)
            ms = world.measure(sensor_rng, ctl.sensor_points(poses), sensing)
            kalman.take(), coverage.take(), qp.take()
            t0 = time.perf_counter()
            out = ctl.step(poses, ms)
            elapsed = time.perf_counter() - t0
            if k >= warmup:
                rows["step"].append(elapsed)
                rows["kalman"].append(kalman.take())
                rows["coverage"].append(coverage.take())
                rows["qp"].append(qp.take())
                status[out.safety.status] = status.get(out.safety.status, 0) + 1
                measured += len(ms)
                if (k - warmup) % every == 0 and len(sampled) < anchor_calls:
                    sampled.append((out.commands.T.copy(), poses.T.copy()))
            poses = integrate_unicycle(poses, out.commands, dt)
    finally:
        ctl.coverage = coverage.fn
    a = scenario.arena
    certificate = create_unicycle_barrier_certificate_with_boundary(
        boundary_points=np.array([a.xmin, a.xmax, a.ymin, a.ymax])
    )
    anchor: list[float] = []
    for dxu, x in sampled:
        t0 = time.perf_counter()
        certificate(dxu.copy(), x.copy())
        anchor.append(time.perf_counter() - t0)
    ms_of = {k: 1e3 * np.asarray(v) for k, v in rows.items()}
    return {
        "n": n,
        "targets": m,
        "steps": steps,
        "step_median_ms": float(np.median(ms_of["step"])),
        "step_p95_ms": float(np.percentile(ms_of["step"], 95)),
        "step_max_ms": float(ms_of["step"].max()),
        "kalman_median_ms": float(np.median(ms_of["kalman"])),
        "coverage_median_ms": float(np.median(ms_of["coverage"])),
        "qp_median_ms": float(np.median(ms_of["qp"])),
        "anchor_median_ms": float(1e3 * np.median(anchor)) if anchor else None,
        "anchor_calls": len(anchor),
        "measurements_per_step": measured / steps,
        "filter_status": status,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="5,50,100,200,500", help="team sizes N")
    parser.add_argument("--targets", default="2,10", help="target counts M")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--anchor-calls", type=int, default=20, help="anchor calls at N <= 100 (fewer beyond)"
    )
    parser.add_argument("--anchor-max-n", type=int, default=200, help="no anchor above this N")
    parser.add_argument("--json-out", type=Path, help="also write the JSON object to this file")
    args = parser.parse_args(argv)
    results = []
    started = time.perf_counter()
    load_before = os.getloadavg()
    for n in (int(s) for s in args.sizes.split(",")):
        for m in (int(s) for s in args.targets.split(",")):
            calls = args.anchor_calls if n <= 100 else max(2, args.anchor_calls * 100 // (n * 4))
            if n > args.anchor_max_n:
                calls = 0
            print(f"bench/step.py: N={n} M={m} ...", file=sys.stderr, flush=True)
            row = closed_loop(n, m, args.steps, args.warmup, args.seed, calls)
            results.append(row)
            print(
                f"  step median {row['step_median_ms']:.2f} ms, p95 {row['step_p95_ms']:.2f} ms "
                f"(kalman {row['kalman_median_ms']:.2f}, coverage {row['coverage_median_ms']:.2f}, "
                f"qp {row['qp_median_ms']:.2f}); anchor {row['anchor_median_ms']} ms; "
                f"{time.perf_counter() - started:.0f} s so far",
                file=sys.stderr,
                flush=True,
            )
    out = {
        "results": results,
        "load_before": list(load_before),
        "load_after": list(os.getloadavg()),
        "seconds": round(time.perf_counter() - started, 1),
        "date": time.strftime("%Y-%m-%d"),
    }
    text = json.dumps(out, indent=1)
    print(text)
    if args.json_out is not None:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
