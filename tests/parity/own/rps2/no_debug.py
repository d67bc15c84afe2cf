"""An rps 2.x script that never calls debug(): its 2.x names tell the generation."""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import create_si_barrier_certificate_with_boundary
from rps.utilities.controllers import create_si_position_controller
from rps.utilities.misc import create_at_position
from rps.utilities.transformations import create_si_to_uni_mapping

N = 4
r = robotarium.Robotarium(number_of_robots=N, show_figure=False)
barrier = create_si_barrier_certificate_with_boundary(magnitude_limit=r.MAX_LINEAR_VELOCITY * 0.75)
controller = create_si_position_controller()
si_to_uni, uni_to_si_states = create_si_to_uni_mapping()
at_position = create_at_position(position_error=0.03)
goals = -np.array(uni_to_si_states(r.get_poses()))
r.step()
done = False
for _ in range(1500):
    x = r.get_poses()
    xi = uni_to_si_states(x)
    done = at_position(xi, goals)[0]
    if done:
        break
    dxi = barrier(controller(xi, goals), xi)
    r.set_velocities(np.arange(N), si_to_uni(dxi, x))
    r.step()
print("done:", bool(done))
