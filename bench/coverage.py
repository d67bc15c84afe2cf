"""Benchmark: ``coverage_state`` exact vs the 1 cm grid, anchored to the Robotarium's own
barrier certificate timed in the same run.

For every N in (5, 20, 50, 200) and G in (2, 10): robots spread over the paper's arena with
at least 0.1 m between them, weights ``f_pc(r) = 10 r`` with ``r ~ U(0.3, 0.9)``, and a
mixture of G Gaussians (means uniform in ``[-1.2, 1.2] x [-0.7, 0.7]``, standard deviations
``U(0.05, 0.3)`` along randomly rotated axes, unit weights as in (17)).  Timed, each as the
median over ``--repeats`` calls after a warm-up call:

* ``exact``: the full ``coverage_state(...)`` call with its default method (``"exact"`` for a
  GaussianMixture), including ``dc_dp``;
* ``grid``: the same call with ``method="grid", resolution=0.01``;
* ``anchor``: ``rps.utilities.barrier_certificates.create_unicycle_barrier_certificate_with_boundary()``
  of the PyPI ``robotarium-python-simulator``, applied to ``3xN`` poses (the same robots,
  random headings) and ``2xN`` unicycle commands.

Each method is timed in its own block (calling them in turn would time each with the
other's data in the caches): three warm-up calls, then at least ``--repeats`` timed calls
(more, up to 2000, while they add up to less than a second).
Prints one JSON object ``{"results": [{"n", "gaussians", "exact_median_ms",
"grid_median_ms", "anchor_median_ms", "exact_min_ms", "grid_min_ms", "anchor_min_ms"},
...]}``; progress goes to stderr.

Usage: ``python bench/coverage.py [--repeats 20] [--seed 0] [--sizes 5,20,50,200]
[--gaussians 2,10]``.  (The grid at N = 200 takes several seconds per call; the whole run about ten minutes.)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.coverage import coverage_state  # noqa: E402
from controllers.density import GaussianMixture  # noqa: E402

DOMAIN = (-1.6, 1.6, -1.0, 1.0)
MIN_SEPARATION = 0.1


def spread_robots(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` points in the arena, pairwise at least ``MIN_SEPARATION`` apart (rejection)."""
    xmin, xmax, ymin, ymax = DOMAIN
    pts = np.empty((0, 2))
    while pts.shape[0] < n:
        q = rng.uniform((xmin, ymin), (xmax, ymax))
        if pts.shape[0] == 0 or np.min(np.hypot(*(pts - q).T)) >= MIN_SEPARATION:
            pts = np.vstack((pts, q))
    return pts


def random_mixture(rng: np.random.Generator, g: int) -> GaussianMixture:
    means = np.column_stack((rng.uniform(-1.2, 1.2, g), rng.uniform(-0.7, 0.7, g)))
    covs = np.empty((g, 2, 2))
    for k in range(g):
        sd = rng.uniform(0.05, 0.3, 2)
        a = rng.uniform(0.0, np.pi)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        covs[k] = R @ np.diag(sd * sd) @ R.T
    return GaussianMixture(means, covs)


def median_ms(times: list[float]) -> float:
    return float(np.median(times) * 1e3)


def bench_case(n: int, g: int, repeats: int, seed: int) -> dict:
    from rps.utilities.barrier_certificates import (
        create_unicycle_barrier_certificate_with_boundary,
    )

    rng = np.random.default_rng(np.random.SeedSequence([seed, n, g]))
    p = spread_robots(rng, n)
    w = 10.0 * rng.uniform(0.3, 0.9, n)
    mix = random_mixture(rng, g)
    poses = np.vstack((p.T, rng.uniform(-np.pi, np.pi, n)))
    dxu = np.vstack((rng.uniform(-0.1, 0.1, n), rng.uniform(-1.0, 1.0, n)))
    certificate = create_unicycle_barrier_certificate_with_boundary()

    def exact() -> None:
        coverage_state(p, w, DOMAIN, mix)

    def anchor() -> None:
        certificate(dxu.copy(), poses.copy())

    def grid() -> None:
        coverage_state(p, w, DOMAIN, mix, method="grid", resolution=0.01)

    times = {
        "exact": timed(exact, repeats),
        "grid": timed(grid, repeats),
        "anchor": timed(anchor, repeats),
    }
    row: dict = {"n": n, "gaussians": g}
    row.update({f"{k}_median_ms": median_ms(t) for k, t in times.items()})
    # The fastest call too: on a shared (virtualised) machine the median moves by tens of
    # percent from run to run, the minimum much less.
    row.update({f"{k}_min_ms": float(np.min(t) * 1e3) for k, t in times.items()})
    return row


def timed(call, repeats: int, min_seconds: float = 1.0, warmup: int = 3) -> list[float]:
    """Wall times of at least ``repeats`` calls (and of as many more as fit in
    ``min_seconds``, up to 2000) after ``warmup`` untimed calls."""
    for _ in range(warmup):
        call()
    out: list[float] = []
    while len(out) < repeats or (sum(out) < min_seconds and len(out) < 2000):
        t0 = time.perf_counter()
        call()
        out.append(time.perf_counter() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed calls per method (>= 20)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sizes", default="5,20,50,200")
    parser.add_argument("--gaussians", default="2,10")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be >= 1, got {args.repeats}")
    sizes = [int(v) for v in args.sizes.split(",")]
    gaussians = [int(v) for v in args.gaussians.split(",")]
    results = []
    for n in sizes:
        for g in gaussians:
            t0 = time.perf_counter()
            row = bench_case(n, g, args.repeats, args.seed)
            print(f"N={n} G={g}: {row} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
            results.append(row)
    print(json.dumps({"results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
