"""Six robots to poses on a circle, for rps 2.x (robotarium/robotarium_python_simulator).

The robots drive from the chargers to random start poses (2.x's start-up drive), then each
heads for its place on a 0.6 m circle, facing along it, under the CLF pose controller and
the unicycle barrier certificate with the arena's boundary, the team's commands scaled
together to the wheels' limits.  From some random starts (about 1 in 8) two robots block
each other under the barrier short of their places; the script then says that not every
robot reached its place, and the run is still free of errors and warnings.  Runs unchanged on the
Robotarium, under rps 2.x and under hetcov (``hetcov robotarium run
poses_on_a_circle_2x.py``).
"""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import create_uni_barrier_certificate_with_boundary
from rps.utilities.controllers import create_pose_controller_clf
from rps.utilities.misc import create_at_pose, generate_random_poses

N = 6
MAX_ITERATIONS = 3000

r = robotarium.Robotarium(
    number_of_robots=N, show_figure=True, initial_conditions=generate_random_poses(N, spacing=0.5)
)
angles = 2 * np.pi * np.arange(N) / N
goals = np.vstack((0.6 * np.cos(angles), 0.6 * np.sin(angles), angles + np.pi / 2))
goals[2] = np.arctan2(np.sin(goals[2]), np.cos(goals[2]))


def within_wheel_limits(dxu):
    """``dxu`` scaled by one common factor so that no wheel exceeds its limit.  One factor
    for the whole team keeps the barrier certificate's guarantee (each of its rows still
    holds when every velocity shrinks alike); a factor per robot would not."""
    r_w, base = r.WHEEL_RADIUS, r.BASE_LENGTH
    wheels = np.abs(np.vstack((2 * dxu[0] - base * dxu[1], 2 * dxu[0] + base * dxu[1])))
    fastest = wheels.max() / (2 * r_w)
    return dxu * min(1.0, 0.99 * r.MAX_WHEEL_VELOCITY / fastest) if fastest > 0 else dxu


controller = create_pose_controller_clf()
make_safe = create_uni_barrier_certificate_with_boundary()
arrived = create_at_pose(position_error=0.05, rotation_error=0.2)

x = r.get_poses()
r.step()
for iteration in range(1, MAX_ITERATIONS + 1):
    x = r.get_poses()
    if arrived(x, goals)[0]:
        print(f"every robot at its place on the circle after {iteration} iterations")
        break
    r.set_velocities(np.arange(N), within_wheel_limits(make_safe(controller(x, goals), x)))
    r.step()
else:
    print(f"not every robot reached its place within {MAX_ITERATIONS} iterations")

r.debug()
