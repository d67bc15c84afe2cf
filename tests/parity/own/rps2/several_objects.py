"""Two rps 2.x Robotarium objects in one process, each driven from the chargers to its
initial conditions and then into a collision; 2.x counts each object's errors alone."""

import numpy as np
import rps.robotarium as robotarium

for k in range(2):
    poses = np.array([[-0.3, 0.3], [0.2 * k, 0.2 * k], [0.0, np.pi]])
    r = robotarium.Robotarium(number_of_robots=2, initial_conditions=poses, sim_in_real_time=False)
    for _ in range(120 + 40 * k):
        x = r.get_poses()
        r.set_velocities(np.arange(2), np.array([[0.1, 0.1], [0.0, 0.0]]))
        r.step()
    print("errors of object", k, sorted(r._errors.items()))
    r.debug()
