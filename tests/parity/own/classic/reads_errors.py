# ruff: noqa: F403, F405 - a Robotarium script in the Robotarium examples' style
"""A classic script that reads r._errors (classic's keys) to decide when to stop."""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.misc import *
from rps.utilities.transformations import *

N = 4
poses = np.array([[-0.6, -0.2, 0.2, 0.6], [0.0, 0.1, -0.1, 0.0], [0.0, 0.0, np.pi, np.pi]])
r = robotarium.Robotarium(number_of_robots=N, show_figure=False, initial_conditions=poses)
si_to_uni = create_si_to_uni_mapping()[0]
goal = np.zeros((2, N))
steps = 0
while r._errors.get("collision", 0) < 25 and steps < 2000:
    x = r.get_poses()
    dxi = 0.8 * (goal - x[:2])
    r.set_velocities(np.arange(N), si_to_uni(dxi, x))
    r.step()
    steps += 1
print("stopped after", steps, "steps with", r._errors.get("collision"), "collisions")
r.call_at_scripts_end()
