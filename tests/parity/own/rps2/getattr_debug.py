"""An rps 2.x script whose only 2.x name is reached through getattr(r, "debug")."""

import numpy as np
import rps.robotarium as robotarium

N = 3
r = robotarium.Robotarium(number_of_robots=N, show_figure=False)
for _ in range(300):
    x = r.get_poses()
    centre = np.mean(x[:2], axis=1, keepdims=True)
    heading = np.arctan2(centre[1] - x[1], centre[0] - x[0])
    turn = np.arctan2(np.sin(heading - x[2]), np.cos(heading - x[2]))
    r.set_velocities(np.arange(N), np.vstack((0.05 * np.ones(N), 2.0 * turn)))
    r.step()
getattr(r, "debug")()  # noqa: B009 - the point of this script
