"""An rps 2.x script that reads r._errors (2.x's keys) to decide when to stop."""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.transformations import create_si_to_uni_dynamics

N = 4
poses = np.array([[-0.6, -0.2, 0.2, 0.6], [0.0, 0.3, -0.3, 0.0], [0.0, 0.0, np.pi, np.pi]])
r = robotarium.Robotarium(number_of_robots=N, initial_conditions=poses, sim_in_real_time=False)
si_to_uni = create_si_to_uni_dynamics()
steps = 0
while r._errors.get("robots_too_close", 0) < 20 and steps < 2000:
    x = r.get_poses()
    r.set_velocities(np.arange(N), si_to_uni(-0.8 * x[:2], x))
    r.step()
    steps += 1
print("stopped after", steps, "steps:", sorted(r._errors.items()))
r.debug()
