# ruff: noqa: F403, F405 - a Robotarium script in the Robotarium examples' style
"""Classic rps quirks a script can lean on without knowing: get_poses() returns the live
pose array (step() moves it in place) and set_velocities clips the caller's array in place.

`start` is meant to be where the robots began; in classic rps it follows them, so the
return leg ends where it started from.  The commands read back after set_velocities are
the clipped ones.
"""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.controllers import *
from rps.utilities.misc import *

N = 3
poses = np.array([[-0.8, 0.0, 0.8], [-0.4, 0.4, -0.4], [0.0, 1.0, 2.0]])
r = robotarium.Robotarium(number_of_robots=N, show_figure=False, initial_conditions=poses)
controller = create_clf_unicycle_position_controller()
start = r.get_poses()
r.step()
goals = np.array([[0.5, -0.5, 0.0], [0.5, 0.5, -0.5]])
clipped = 0
for k in range(600):
    x = r.get_poses()
    target = goals if k < 300 else start[:2]
    dxu = 3.0 * controller(x, target)
    r.set_velocities(np.arange(N), dxu)
    clipped += int(np.any(np.abs(dxu[0]) >= 0.2))
    r.step()
print("steps with the linear speed at its limit:", clipped)
r.call_at_scripts_end()
