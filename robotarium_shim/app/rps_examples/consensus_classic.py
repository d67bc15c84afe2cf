"""Consensus on a ring, for the classic rps (the PyPI ``robotarium-python-simulator``).

Five robots run the single-integrator consensus law dx_i = sum_j (x_j - x_i) over their
ring neighbours, capped at 0.1 m/s, made safe by the barrier certificate with the arena's boundary, and
driven as unicycles through the point just ahead of each axle.  Runs unchanged on the
Robotarium, under the PyPI rps (``python consensus_classic.py``) and under hetcov
(``hetcov robotarium run consensus_classic.py``).
"""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import (
    create_single_integrator_barrier_certificate_with_boundary,
)
from rps.utilities.graph import cycle_GL, topological_neighbors
from rps.utilities.misc import generate_initial_conditions
from rps.utilities.transformations import create_si_to_uni_dynamics

N = 5
ITERATIONS = 600
SPEED = 0.1  # m/s: with the turn-rate cap below, every wheel stays within its limit

r = robotarium.Robotarium(
    number_of_robots=N,
    show_figure=True,
    initial_conditions=generate_initial_conditions(N, spacing=0.4),
    sim_in_real_time=True,
)
ring = cycle_GL(N)
make_safe = create_single_integrator_barrier_certificate_with_boundary(magnitude_limit=SPEED)
# classic rps scales atan2 (up to pi) by limit / (pi / 2): turn rates reach twice the limit
to_unicycle = create_si_to_uni_dynamics(angular_velocity_limit=np.pi / 4)

for _ in range(ITERATIONS):
    x = r.get_poses()
    dxi = np.zeros((2, N))
    for i in range(N):
        for j in topological_neighbors(ring, i):
            dxi[:, i] += x[:2, j] - x[:2, i]
    speeds = np.maximum(np.linalg.norm(dxi, axis=0), 1e-9)
    dxi *= np.minimum(1.0, SPEED / speeds)
    dxi = make_safe(dxi, x[:2, :])
    r.set_velocities(np.arange(N), to_unicycle(dxi, x))
    r.step()

r.call_at_scripts_end()
