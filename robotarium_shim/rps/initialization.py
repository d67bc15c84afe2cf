"""rps 2.x start-up: drive the robots from their chargers to the initial conditions.

The algorithm is rps 2.x's (``Robotarium.initialize``): every robot is steered to its
pose by the 2.x hybrid pose controller (turn rate <= pi/3; its phase memory as in rps)
through the 2.x unicycle barrier certificate, until every robot is within 5 cm and
0.2 rad of its pose.  A robot that has been away from its pose for more than 150 steps
without moving 10 cm from where it last made progress, and whose own command to its
pose is larger than 0.1 (a small command counts as progress, as in rps), gets a random
waypoint within 25 cm (inside the arena) until it has moved 10 cm; a robot whose
waypoint has not got it moving after another 150 steps gets a new one.

In parity mode (the default) the utilities are rps 2.x's (its loosely solved QP) and
the random numbers come from ``np.random`` exactly where rps draws them: the initial
waypoints ``generate_random_poses(N, 0.4, 2.75, 1.75)`` and three ``uniform`` calls
per new waypoint.  Under ``--improved`` the certificate is hetcov's and the waypoints
come from a private fixed-seed generator, leaving the script's stream untouched.

One guard is added (both modes): rps resets a robot's stall timer whenever its own
command is small, so a robot held a few centimetres from its pose by a neighbour's
barrier can wait forever; here such a robot still gets a waypoint after
:data:`NEAR_STALL_STEPS` steps without reaching its pose.  The drive runs through the
``Robotarium``'s own ``get_poses`` / ``set_velocities`` / ``step`` (call-order rules
hold, the steps count towards the run's duration, no errors are counted while it runs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from robotarium_shim.rps import defaults

Array = NDArray[np.float64]

DEADLOCK_STEPS = 5 * 30
DEADLOCK_DISTANCE = 0.1
SMALL_COMMAND = 0.1
WAYPOINT_REACH = 0.25
WAYPOINT_SEED = 20260
#: Steps a robot may stall near its pose (small command, no arrival) before it gets a waypoint.
NEAR_STALL_STEPS = 4 * DEADLOCK_STEPS


def _utilities() -> tuple[Any, Any, Any]:
    """The 2.x certificate, hybrid controller and arrival test, in this run's mode."""
    from robotarium_shim.rps.utilities.barrier_certificates import create_uni_barrier_certificate
    from robotarium_shim.rps.utilities.controllers import create_pose_controller_hybrid
    from robotarium_shim.rps.utilities.misc import create_at_pose

    with defaults.using(generation="2.x"):
        barrier = create_uni_barrier_certificate()
        controller = create_pose_controller_hybrid(
            angular_velocity_limit=np.pi / 3.0,
            position_epsilon=0.03,
            position_error=0.05,
            rotation_error=0.1,
        )
    return barrier, controller, create_at_pose(position_error=0.05, rotation_error=0.2)


def drive_to_initial_conditions(robotarium: Any, target: Array, max_steps: int) -> int:
    """Drive ``robotarium``'s robots to the ``3xN`` poses ``target``; return the steps taken.

    Raises:
        RuntimeError: the robots are not all there after ``max_steps`` steps.
    """
    n = robotarium.number_of_robots
    print(f"Initializing {n} robots to initial conditions...")
    label = None
    if robotarium.axes is not None:
        label = robotarium.axes.text(
            0, -0.5, "...INITIALIZING...", color="b", fontweight="bold",
            ha="center", va="center", zorder=999,
        )  # fmt: skip
    barrier, controller, at_pose = _utilities()
    if defaults.current().improved:
        rng: Any = np.random.RandomState(WAYPOINT_SEED)
    else:
        from robotarium_shim.rps.utilities.misc import generate_random_poses

        rng = np.random  # rps's draws, in rps's order
        if n > 0:
            generate_random_poses(n, spacing=0.4, width=2.75, height=1.75)  # rps's first waypoints
    bounds = robotarium.spec.bounds

    x = robotarium.get_poses()
    timers = np.zeros(n, dtype=np.int64)
    arrived_at = np.zeros(n, dtype=np.int64)  # last step each robot was at its pose
    anchor = x.copy()
    waypointing = np.zeros(n, dtype=bool)
    waypoints = target.copy()
    step = 0
    robotarium.step()
    while not at_pose(x, target)[0]:
        if step >= max_steps:
            missing = np.flatnonzero(~at_pose(x, target)[1]).tolist()
            raise RuntimeError(
                f"robots {missing} did not reach their initial conditions in {max_steps} steps; "
                "are the initial conditions reachable (inside the arena, about 0.25 m apart)?"
            )
        x = robotarium.get_poses()
        dxu = controller(x, target)
        there = at_pose(x, target)[1]
        arrived_at[there] = step
        for i in np.flatnonzero(~there):
            moved = np.linalg.norm(anchor[:2, i] - x[:2, i])
            stalled = step - timers[i] > DEADLOCK_STEPS
            if waypointing[i]:
                dxu[:, i] = controller(x[:, [i]], waypoints[:, [i]])[:, 0]
                if moved > DEADLOCK_DISTANCE:
                    waypointing[i] = False
                elif stalled:
                    waypoints[:, i] = _waypoint(rng, x[:, i], bounds)
                    timers[i] = step
            elif stalled and moved < DEADLOCK_DISTANCE:
                waypointing[i] = True
                waypoints[:, i] = _waypoint(rng, x[:, i], bounds)
                timers[i] = step
            elif moved > DEADLOCK_DISTANCE or (
                np.linalg.norm(controller(x[:, [i]], target[:, [i]])[:, 0]) <= SMALL_COMMAND
                and step - arrived_at[i] <= NEAR_STALL_STEPS
            ):
                timers[i] = step
                anchor[:, i] = x[:, i]
        step += 1
        robotarium.set_velocities(np.arange(n), barrier(dxu, x))
        robotarium.step()
    print("At initial conditions... Starting Experiment")
    if label is not None:
        label.remove()
    return step


def _waypoint(rng: Any, pose: Array, bounds: tuple[float, float, float, float]) -> Array:
    """rps 2.x's deadlock waypoint: uniform within 25 cm of ``pose`` (clipped to the arena)
    and a uniform heading, drawn as rps draws it (``uniform(low=min(x + r, max),
    high=max(x - r, min))``, i.e. with the bounds swapped, which ``uniform`` allows)."""
    x0, x1, y0, y1 = bounds
    r = WAYPOINT_REACH
    return np.array(
        [
            rng.uniform(low=min(pose[0] + r, x1), high=max(pose[0] - r, x0)),
            rng.uniform(low=min(pose[1] + r, y1), high=max(pose[1] - r, y0)),
            rng.uniform(low=-np.pi, high=np.pi),
        ]
    )
