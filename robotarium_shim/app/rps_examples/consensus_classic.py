"""Consensus on a ring, for the classic rps (the PyPI ``robotarium-python-simulator``).

Five robots run the single-integrator consensus law dx_i = sum_j (x_j - x_i) over their
ring neighbours for the point just ahead of each axle (``create_si_to_uni_mapping``), made
safe by the barrier certificate with the arena's boundary on those points, and driven as
unicycles through the same mapping.  The barrier keeps the points 0.22 m apart, so the
robots' centres stay more than 0.11 m (classic's collision distance) apart whichever way
they face, and one factor for the whole team keeps every wheel under its limit (a common
factor keeps every barrier row, a per-robot one would not).  Runs unchanged on the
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
from rps.utilities.transformations import create_si_to_uni_mapping

N = 5
ITERATIONS = 600
SPEED = 0.08  # m/s, the consensus velocity's cap
PROJECTION = 0.05  # m ahead of the axle
WHEEL_SHARE = 0.95  # share of the wheels' top rim speed (classic rps: max_linear_velocity)

r = robotarium.Robotarium(
    number_of_robots=N,
    show_figure=True,
    initial_conditions=generate_initial_conditions(N, spacing=0.4),
    sim_in_real_time=True,
)
ring = cycle_GL(N)
make_safe = create_single_integrator_barrier_certificate_with_boundary(
    safety_radius=0.22, magnitude_limit=SPEED
)
to_unicycle, to_points = create_si_to_uni_mapping(projection_distance=PROJECTION)

for _ in range(ITERATIONS):
    x = r.get_poses()
    p = to_points(x)
    dxi = np.zeros((2, N))
    for i in range(N):
        for j in topological_neighbors(ring, i):
            dxi[:, i] += p[:, j] - p[:, i]
    speeds = np.maximum(np.linalg.norm(dxi, axis=0), 1e-9)
    dxi *= np.minimum(1.0, SPEED / speeds)
    dxi = make_safe(dxi, p)
    dxu = to_unicycle(dxi, x)
    wheels = np.abs(dxu[0]) + 0.5 * r.base_length * np.abs(dxu[1])  # rim speeds, m/s
    dxu *= min(1.0, WHEEL_SHARE * r.max_linear_velocity / max(wheels.max(), 1e-9))
    r.set_velocities(np.arange(N), dxu)
    r.step()

r.call_at_scripts_end()
