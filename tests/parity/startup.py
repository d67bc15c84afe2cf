"""Record the rps 2.x start-up drive from seeded starts, on the real package or on the shim.

    python tests/parity/startup.py --target real --robots 3 6 10 --starts 300 \
        --out tests/parity/data/startup.json            # in a venv with the real rps 2.x
    PYTHONPATH=. python tests/parity/startup.py --target shim --robots 10 --starts 20

Start ``k`` seeds ``np.random`` and ``random`` with ``k`` and builds a 2.x ``Robotarium``
with ``number_of_robots=N``, ``show_figure=False`` and ``sim_in_real_time=False``, nothing
else: rps draws the charger slots (``random.sample``), the initial conditions
(``generate_random_poses(N, 0.5, 2.75, 1.75)``) and the drive's waypoints from those
streams, and drives the robots from the chargers to the initial conditions.  Recorded per
start: ``steps``, the ``step()`` calls the constructor made (the drive's loop plus the one
step before it), and ``poses``, the ``3xN`` poses when the constructor returned (rounded to
1e-9 m / rad).  A start still driving after ``--limit`` steps is stopped and recorded with
``steps: null``.  The JSON (compact) also holds the package versions and the seeds.  This
file imports nothing of hetcov at module level, so it runs in a venv with only the real rps.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import sys
import time
from pathlib import Path
from typing import Any

DECIMALS = 9


class StepLimit(Exception):
    """The drive took more steps than allowed."""


def robotarium_class(target: str) -> Any:
    """The ``Robotarium`` class of the real rps 2.x or of the shim."""
    if target == "real":
        import rps.robotarium as real

        if not hasattr(real.Robotarium, "debug"):
            raise SystemExit("the installed rps is not rps 2.x (its Robotarium has no debug())")
        return real.Robotarium
    from robotarium_shim.rps.robotarium import Robotarium

    return Robotarium


def one_start(cls: Any, n: int, seed: int, limit: int, target: str) -> dict[str, Any]:
    """The drive of start ``seed`` with ``n`` robots: its steps and final poses."""
    import numpy as np

    np.random.seed(seed)  # noqa: NPY002 - rps's global stream
    random.seed(seed)
    counter = {"steps": 0}
    original = cls.step

    def step(self: Any) -> None:
        if counter["steps"] >= limit:
            raise StepLimit
        counter["steps"] += 1
        original(self)

    cls.step = step
    kwargs: dict[str, Any] = {
        "number_of_robots": n,
        "show_figure": False,
        "sim_in_real_time": False,
    }
    if target == "shim":
        kwargs["generation"] = "2.x"
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            r = cls(**kwargs)
    except StepLimit:
        return {"steps": None, "poses": None}
    finally:
        cls.step = original
    poses = r._poses if hasattr(r, "_poses") else r.get_poses()
    return {
        "steps": counter["steps"],
        "poses": np.round(np.asarray(poses, dtype=float), DECIMALS).tolist(),
    }


def versions() -> dict[str, str]:
    import importlib.metadata as metadata

    out = {"python": sys.version.split()[0]}
    for package in ("robotarium_python_simulator", "numpy", "matplotlib", "cvxopt"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[package] = metadata.version(package)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", choices=("real", "shim"), required=True)
    parser.add_argument("--robots", type=int, nargs="+", default=[3, 6, 10])
    parser.add_argument("--starts", type=int, default=300)
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--limit", type=int, default=30000)
    parser.add_argument("--out", type=Path, help="write the JSON here (default: stdout)")
    args = parser.parse_args(argv)
    cls = robotarium_class(args.target)
    seeds = list(range(args.first, args.first + args.starts))
    data: dict[str, Any] = {
        "target": args.target,
        "versions": versions(),
        "seeds": [seeds[0], seeds[-1]],
        "limit": args.limit,
        "starts": {},
    }
    for n in args.robots:
        t0 = time.perf_counter()
        runs = []
        for seed in seeds:
            runs.append(one_start(cls, n, seed, args.limit, args.target))
            print(f"# N={n} seed={seed} steps={runs[-1]['steps']}", file=sys.stderr, flush=True)
        data["starts"][str(n)] = runs
        print(f"# N={n}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    text = json.dumps(data, separators=(",", ":"), sort_keys=True) + "\n"
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
