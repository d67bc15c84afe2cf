"""The ``swarm`` family of scenarios: the paper's team and targets, scaled up.

:func:`swarm_mapping` builds the plain mapping of a scenario with ``n_robots`` robots (half
ground, half aerial, alternating) and ``n_targets`` coordinated-turn targets (40)-(41) in an
arena whose area grows with the team, so that the team physically fits with room to move:

* the arena keeps the paper's 3:2 aspect ratio and gives every robot ``AREA_PER_ROBOT``
  (0.12 m^2), never smaller than the paper's 3.2 m x 2 m (200 robots: 6 m x 4 m);
* hills are the paper's ellipse (a = 0.7, b = 0.4, alpha(h) = 500 h^3), one per
  ``AREA_PER_HILL`` of arena, kept apart and away from the edges; ground robots keep off
  every hill, aerial robots are free (Sec. V);
* sensing radii are uniform on [0.3, 0.9] m and ``eta = r`` (the paper pairs them too), so
  the multiplicative weights ``f_pc(r) = 10 r`` spread by a factor of three;
* robots start with their points ahead of the axle on a hexagonal lattice of spacing
  ``LATTICE_SPACING`` (0.3 m), off the hills and inside the arena margin, at random lattice
  sites and headings;
* the pair distance is ``PAIR_DISTANCE`` (0.22 m between the points ahead of the axles:
  the GRITSbot's 0.11 m body plus twice its 0.05 m projection, plus 1 cm), so a pair that keeps
  its barrier cannot collide;
* targets start anywhere at least 0.5 m inside the arena, at 0.4 m/s in a random direction, with
  turn rates ``+-U(1, 2)`` and the paper's S = 3e-2; the Kalman prior is the paper scenario's
  (std 0.1, mean drawn per seed).

Everything random comes from the ``numpy.random.Generator`` passed in: one seed, one scenario.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

AREA_PER_ROBOT = 0.12
AREA_PER_HILL = 8.0
LATTICE_SPACING = 0.3
PAIR_DISTANCE = 0.22
HILL_A, HILL_B = 0.7, 0.4
#: The paper's arena, the smallest a swarm scenario gets.
MIN_WIDTH, MIN_HEIGHT = 3.2, 2.0
ARENA_MARGIN = 0.1
PROJECTION = 0.05  # the GRITSbot's point ahead of the axle


def arena_size(n_robots: int) -> tuple[float, float]:
    """Width and height (m) of the arena for ``n_robots`` (rounded up to 0.1 m)."""
    width = max(MIN_WIDTH, math.sqrt(1.5 * n_robots * AREA_PER_ROBOT))
    width = math.ceil(width * 10.0 - 1e-9) / 10.0
    height = max(MIN_HEIGHT, math.ceil(width / 1.5 * 10.0 - 1e-9) / 10.0)
    return width, height


def _hill_centres(
    width: float, height: float, rng: np.random.Generator
) -> list[tuple[float, float]]:
    """Centres of the hills: one per ``AREA_PER_HILL``, 1 m inside the edges, at least
    ``2 a + 0.4`` m apart (rejection sampling; fewer hills if they do not fit)."""
    count = max(1, round(width * height / AREA_PER_HILL))
    lo = np.array([-width / 2 + HILL_A + 0.3, -height / 2 + HILL_B + 0.3])
    hi = -lo
    centres: list[np.ndarray] = []
    for _ in range(200 * count):
        if len(centres) == count:
            break
        c = rng.uniform(lo, hi)
        if all(np.linalg.norm(c - o) >= 2 * HILL_A + 0.4 for o in centres):
            centres.append(c)
    return [(round(float(c[0]), 3), round(float(c[1]), 3)) for c in centres]


def _lattice(width: float, height: float, margin: float) -> np.ndarray:
    """Sites of a hexagonal lattice of spacing ``LATTICE_SPACING`` inside the arena shrunk by
    ``margin``."""
    s = LATTICE_SPACING
    dy = s * math.sqrt(3.0) / 2.0
    x0, y0 = -width / 2 + margin, -height / 2 + margin
    rows = int((height - 2 * margin) / dy) + 1
    cols = int((width - 2 * margin) / s) + 1
    pts = [(x0 + (j + 0.5 * (k % 2)) * s, y0 + k * dy) for k in range(rows) for j in range(cols)]
    p = np.array(pts)
    keep = (p[:, 0] <= width / 2 - margin) & (p[:, 1] <= height / 2 - margin)
    return p[keep]


def swarm_mapping(n_robots: int, n_targets: int, rng: np.random.Generator) -> dict[str, Any]:
    """The scenario mapping (for :func:`controllers.config.scenario_from_mapping`) of a swarm
    of ``n_robots`` robots tracking ``n_targets`` targets (module docstring).

    Raises:
        ValueError: ``n_robots`` < 1 or ``n_targets`` < 1, or more robots than lattice sites
            (cannot happen with the module's constants; guarded all the same).
    """
    if isinstance(n_robots, bool) or not isinstance(n_robots, int) or n_robots < 1:
        raise ValueError(f"n_robots must be a positive integer, got {n_robots!r}")
    if isinstance(n_targets, bool) or not isinstance(n_targets, int) or n_targets < 1:
        raise ValueError(f"n_targets must be a positive integer, got {n_targets!r}")
    width, height = arena_size(n_robots)
    hills = _hill_centres(width, height, rng)
    # Robots start 0.1 m clear of every hill (the hill's ellipse grown by 0.1 m in a and b) and
    # their points ahead of the axle (0.05 m) inside the arena margin.
    sites = _lattice(width, height, ARENA_MARGIN + 0.1)
    clear = np.ones(len(sites), dtype=bool)
    for cx, cy in hills:
        u = (sites[:, 0] - cx) / (HILL_A + 0.1)
        v = (sites[:, 1] - cy) / (HILL_B + 0.1)
        clear &= u * u + v * v > 1.0
    sites = sites[clear]
    if len(sites) < n_robots:
        raise ValueError(f"n_robots: {n_robots} robots do not fit on {len(sites)} start sites")
    chosen = sites[rng.choice(len(sites), size=n_robots, replace=False)]
    radii = rng.uniform(0.3, 0.9, n_robots)
    headings = rng.uniform(-math.pi, math.pi, n_robots)
    hill_names = [f"hill{k + 1}" for k in range(len(hills))]
    robots = []
    for i in range(n_robots):
        ground = i % 2 == 0
        r = round(float(radii[i]), 3)
        robots.append(
            {
                "kind": "ground" if ground else "aerial",
                "sensing_radius": r,
                "noise_eta": r,
                "zones": hill_names if ground else [],
                # the lattice site is the point ahead of the axle (the pair barrier's point)
                "initial_pose": [
                    round(float(chosen[i, 0] - PROJECTION * math.cos(headings[i])), 4),
                    round(float(chosen[i, 1] - PROJECTION * math.sin(headings[i])), 4),
                    round(float(headings[i]), 4),
                ],
            }
        )
    targets = []
    for _ in range(n_targets):
        pos = rng.uniform(
            [-width / 2 + 0.5, -height / 2 + 0.5], [width / 2 - 0.5, height / 2 - 0.5]
        )
        heading = rng.uniform(-math.pi, math.pi)
        turn = float(rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 2.0))
        targets.append(
            {
                "turn_rate": round(turn, 3),
                "noise_psd": 3e-2,
                "initial_state": [
                    round(float(pos[0]), 3),
                    round(float(pos[1]), 3),
                    round(0.4 * math.cos(heading), 4),
                    round(0.4 * math.sin(heading), 4),
                ],
                "prior_std": [0.1, 0.1, 0.1, 0.1],
            }
        )
    eye = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
    shape = [[(10.0 if i < 2 else 1.0) if i == j else 0.0 for j in range(4)] for i in range(4)]
    return {
        "meta": {
            "name": f"swarm-{n_robots}x{n_targets}",
            "description": (
                f"{n_robots} heterogeneous robots (half ground, kept off {len(hills)} hills; half "
                f"aerial) tracking {n_targets} coordinated-turn targets in a {width:g} m x "
                f"{height:g} m arena"
            ),
        },
        "arena": {"xmin": -width / 2, "xmax": width / 2, "ymin": -height / 2, "ymax": height / 2},
        "platform": {
            "time_step": 0.033,
            "wheel_radius": 0.016,
            "base_length": 0.105,
            "robot_diameter": 0.11,
            "max_linear_velocity": 0.2,
            "projection_distance": PROJECTION,
        },
        "zones": [
            {
                "name": name,
                "type": "ellipse",
                "a": HILL_A,
                "b": HILL_B,
                "center": list(c),
                "class_k": "cubic",
                "gain": 500.0,
            }
            for name, c in zip(hill_names, hills, strict=True)
        ],
        "robots": robots,
        "targets": targets,
        "tracking": {
            "time_step": 3e-3,
            "measurement_matrix": eye,
            "noise_shape": shape,
            "min_noise_distance": 0.01,
            "noise_distance": "reported",
        },
        "controller": {
            "kappa": 1.0,
            "neumann_terms": 1,
            "weight_gain": 10.0,
            "coverage_method": "exact",
            "grid_resolution": 0.01,
            "centroid_rate": True,
        },
        "safety": {
            "pair_distance": PAIR_DISTANCE,
            "pair_class_k": "cubic",
            "pair_gain": 100.0,
            "arena_margin": ARENA_MARGIN,
            "arena_class_k": "linear",
            "arena_gain": 5.0,
            "wheel_limit_fraction": 0.99,
        },
        "run": {"steps": 1000, "seed": 0},
    }
