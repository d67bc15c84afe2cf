"""Three classic Robotarium objects in one process, each with a pair that collides.

Classic rps keeps one error dict for every object (the mutable default of
RobotariumABC._validate), so each report counts the errors of the objects before it too.
"""

import numpy as np
import rps.robotarium as robotarium

for k in range(3):
    poses = np.array([[-0.05 * (k + 1), 0.05 * (k + 1)], [0.0, 0.0], [0.0, np.pi]])
    r = robotarium.Robotarium(number_of_robots=2, show_figure=False, initial_conditions=poses)
    for _ in range(40 + 20 * k):
        x = r.get_poses()
        r.set_velocities(np.arange(2), np.array([[0.05, 0.05], [0.5, -0.5]]))
        r.step()
    print("errors of object", k, sorted((key, value) for key, value in r._errors.items()))
    r.call_at_scripts_end()
