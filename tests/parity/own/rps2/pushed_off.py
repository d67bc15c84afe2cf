"""rps 2.x start-up into a cluster where robots that reach their pose early are pushed off
it again by the barrier while the others squeeze past (found by search: five push-offs).

rps picks the robots its deadlock logic looks at with isin(arange(N), at_pose(...)[1]),
a boolean mask, so it keeps looking at robots 2.. when they are at their pose and keeps
resetting their stall timers; a robot pushed off then carries a fresh timer.
"""

import numpy as np
import rps.robotarium as robotarium

poses = np.array(
    [
        [-0.11, -0.42, 0.37, 0.19, -0.11],
        [-0.23, 0.26, -0.03, 0.25, 0.15],
        [1.6, -2.65, -2.27, 1.57, 1.29],
    ]
)
N = poses.shape[1]
r = robotarium.Robotarium(number_of_robots=N, initial_conditions=poses, sim_in_real_time=False)
for _ in range(30):
    r.get_poses()
    r.set_velocities(np.arange(N), np.zeros((2, N)))
    r.step()
r.debug()
