"""Written for either rps: the end-of-run call is whichever the Robotarium object has."""

import numpy as np
import rps.robotarium as robotarium

N = 2
poses = np.array([[-0.5, 0.5], [0.0, 0.0], [0.0, np.pi]])
r = robotarium.Robotarium(number_of_robots=N, show_figure=False, initial_conditions=poses)
for _ in range(200):
    x = r.get_poses()
    r.set_velocities(np.arange(N), np.array([[0.1, 0.1], [0.0, 0.0]]))
    r.step()
if hasattr(r, "debug"):
    r.debug()
else:
    r.call_at_scripts_end()
