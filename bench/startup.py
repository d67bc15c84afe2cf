"""Bench: the rps 2.x start-up drive from seeded random starts (issue 15's 1000-start line).

    python bench/startup.py                      # 250 starts each of 3, 6, 10 and 20 robots
    python bench/startup.py --robots 3 6 --starts 20 --improved

Each start ``k`` seeds ``np.random`` and ``random`` with ``k`` and builds a 2.x
``Robotarium`` (not paced, no figure), so rps's own draws give the charger slots and the
initial conditions (``generate_random_poses`` at rps's 0.5 m spacing; 20 robots do not
fit there, so they get 0.35 m spacing from the same function) and the drive runs to
them.  A start fails if the drive has not finished within ``--limit`` steps (3000).
Prints one JSON object: per team size the number of starts, failures, the median, 95th
percentile and largest step counts, and the seconds taken; ``anchor_s`` is the time of
a fixed numpy workload in the same run, so timings compare across machines.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import sys
import time

import numpy as np

from robotarium_shim.rps import defaults
from robotarium_shim.rps.robotarium import Robotarium
from robotarium_shim.rps.utilities.misc import generate_random_poses


def anchor() -> float:
    """Seconds for a fixed workload (solving 2000 small dense systems)."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((2000, 12, 12)) + 12 * np.eye(12)
    b = rng.standard_normal((2000, 12))
    t0 = time.perf_counter()
    for _ in range(5):
        np.linalg.solve(a, b[..., None])
    return time.perf_counter() - t0


def one_start(n: int, seed: int, limit: int) -> int | None:
    """Steps the drive took from start ``seed`` with ``n`` robots, None if over ``limit``."""
    np.random.seed(seed)  # noqa: NPY002 - rps's global stream
    random.seed(seed)
    initial = np.array([])
    if n > 19:
        initial = generate_random_poses(n, spacing=0.35, width=2.75, height=1.75)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            robotarium = _drive(n, initial, limit)
    except RuntimeError:
        return None
    return robotarium.iterations - 1  # the first step() is the one before the loop


def _drive(n: int, initial: np.ndarray, limit: int) -> Robotarium:
    from robotarium_shim.rps import robotarium as module

    saved = module.MAX_INITIALIZATION_STEPS
    module.MAX_INITIALIZATION_STEPS = limit
    try:
        return Robotarium(
            number_of_robots=n,
            show_figure=False,
            sim_in_real_time=False,
            initial_conditions=initial,
            generation="2.x",
        )
    finally:
        module.MAX_INITIALIZATION_STEPS = saved


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, nargs="+", default=[3, 6, 10, 20])
    parser.add_argument("--starts", type=int, default=250, help="starts per team size")
    parser.add_argument("--first", type=int, default=0, help="first seed")
    parser.add_argument("--limit", type=int, default=3000)
    parser.add_argument("--improved", action="store_true")
    args = parser.parse_args(argv)
    out: dict = {"anchor_s": round(anchor(), 4), "limit": args.limit, "improved": args.improved}
    with defaults.using(improved=args.improved):
        for n in args.robots:
            t0 = time.perf_counter()
            steps, failed = [], []
            for seed in range(args.first, args.first + args.starts):
                s = one_start(n, seed, args.limit)
                if s is None:
                    failed.append(seed)
                else:
                    steps.append(s)
                print(f"# N={n} seed={seed} steps={s}", file=sys.stderr, flush=True)
            arr = np.array(steps) if steps else np.zeros(1)
            out[str(n)] = {
                "starts": args.starts,
                "failed": failed,
                "median": float(np.median(arr)),
                "p95": float(np.percentile(arr, 95)),
                "max": int(arr.max()),
                "seconds": round(time.perf_counter() - t0, 1),
            }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
