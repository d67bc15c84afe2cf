"""Bench: the rps 2.x start-up drive against the real rps 2.x's recorded start-ups.

    python bench/startup.py                        # 300 starts each of 3, 6, 10 robots
    python bench/startup.py --robots 10 --starts 20 --solver cvxopt

Each start ``k`` seeds ``np.random`` and ``random`` with ``k`` and builds a 2.x
``Robotarium(number_of_robots=N, show_figure=False, sim_in_real_time=False)`` through
``tests/parity/startup.py``, which also recorded the same starts on the real rps 2.x into
``tests/parity/data/startup.json`` (some seeds with their step count only, some not yet:
those are timed, not compared): rps's own draws give the charger slots, the initial
conditions and the deadlock waypoints, and the drive runs to them.  Per team size it
prints how many starts end with rps's step count, the largest gap to rps's final poses
(m / rad), and the drive's cost per step, wall and CPU milliseconds and each as a
multiple of ``anchor_s`` / ``anchor_cpu_s``, a fixed numpy workload timed in the same run
(the machine is shared: only the ratios compare across runs, CPU time the more stable).  ``--solver cvxopt`` solves rps's QP with cvxopt itself,
as rps does, instead of hetcov's numpy transcription of cvxopt's algorithm
(``robotarium_shim/rps/utilities/_coneqp.py``).  One JSON object on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "parity"))

import startup as recorder  # noqa: E402 - tests/parity/startup.py

from robotarium_shim.rps.utilities import _rps_qp  # noqa: E402

DATA = ROOT / "tests" / "parity" / "data" / "startup.json"


def anchor() -> tuple[float, float]:
    """Wall and CPU seconds of a fixed workload (2000 small dense systems, five times)."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((2000, 12, 12)) + 12 * np.eye(12)
    b = rng.standard_normal((2000, 12))
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(5):
        np.linalg.solve(a, b[..., None])
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, nargs="+", default=[3, 6, 10])
    parser.add_argument("--starts", type=int, default=300, help="starts per team size")
    parser.add_argument("--solver", choices=("fast", "cvxopt"), default="fast")
    parser.add_argument("--limit", type=int, default=30000)
    args = parser.parse_args(argv)
    real = json.loads(DATA.read_text())["starts"]
    if args.solver == "cvxopt":
        _rps_qp.solve_qp = _rps_qp.solve_qp_cvxopt
    cls = recorder.robotarium_class("shim")
    anchors = [anchor()]
    out: dict = {"solver": args.solver, "limit": args.limit}
    for n in args.robots:
        recorded = real.get(str(n), [])[: args.starts]
        recorded += [None] * (args.starts - len(recorded))  # not recorded: timed only
        same, compared, with_poses, gap, steps, seconds, cpu = 0, 0, 0, 0.0, 0, 0.0, 0.0
        for seed, theirs in enumerate(recorded):
            t0, c0 = time.perf_counter(), time.process_time()
            ours = recorder.one_start(cls, n, seed, args.limit, "shim")
            seconds += time.perf_counter() - t0
            cpu += time.process_time() - c0
            steps += ours["steps"] or args.limit
            if theirs is None:
                continue
            compared += 1
            same += ours["steps"] == theirs["steps"]
            if ours["poses"] is not None and theirs["poses"] is not None:
                with_poses += 1
                gap = max(gap, float(np.max(np.abs(np.subtract(ours["poses"], theirs["poses"])))))
            print(
                f"# N={n} seed={seed} steps={ours['steps']} rps={theirs['steps']}", file=sys.stderr
            )
        anchors.append(anchor())
        ms = 1000 * seconds / steps
        out[str(n)] = {
            "cpu_ms_per_step": round(1000 * cpu / steps, 3),
            "starts": len(recorded),
            "compared_with_rps": compared,
            "same_steps": same,
            "poses_compared": with_poses,
            "max_pose_gap": gap,
            "steps": steps,
            "ms_per_step": round(ms, 3),
        }
    out["anchor_s"] = round(float(np.median([a[0] for a in anchors])), 4)
    out["anchor_cpu_s"] = round(float(np.median([a[1] for a in anchors])), 4)
    for n in args.robots:
        out[str(n)]["cpu_per_step_over_anchor"] = round(
            out[str(n)]["cpu_ms_per_step"] / 1000 / out["anchor_cpu_s"], 4
        )
        out[str(n)]["per_step_over_anchor"] = round(
            out[str(n)]["ms_per_step"] / 1000 / out["anchor_s"], 3
        )
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
