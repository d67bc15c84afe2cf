"""rps 2.x start-up: drive the robots from their chargers to the initial conditions.

Parity (the default) is rps 2.x's ``Robotarium.initialize`` (``rps/robotarium.py``) step
for step, its quirks included:

* every robot is steered to its pose by the 2.x hybrid pose controller (turn rate
  <= pi/3, its stored phase reset whenever it is called for another number of robots,
  which the per-robot calls below do) through the 2.x unicycle barrier certificate,
  until every robot is within 5 cm and 0.2 rad of its pose;
* the robots the deadlock logic looks at are ``arange(N)[~isin(arange(N), at_pose(...)[1])]``;
  ``at_pose`` returns a *boolean mask* there, so ``isin`` compares robot numbers with
  ``False``/``True``: robot 0 is skipped whenever some robot is away from its pose,
  robot 1 whenever some robot is at its pose, and every other robot is looked at
  whether it is at its pose or not (its timer keeps being reset while it is there);
* a robot looked at that has been 150 steps without moving 10 cm from where it last made
  progress gets a random waypoint within 25 cm (three ``np.random.uniform`` draws, the
  bounds passed swapped as rps passes them) until it has moved 10 cm; one whose waypoint
  has not got it moving after another 150 steps gets a new one; a small own command to
  its pose (norm <= 0.1) counts as progress;
* the first waypoints are ``generate_random_poses(N, 0.4, 2.75, 1.75)`` (drawn, never
  used before they are replaced); rps has no step limit (the shim stops with
  ``RuntimeError`` after ``max_steps``).

Under ``--improved`` the drive is hetcov's: only robots away from their pose are looked
at, the controller keeps each robot's phase, the certificate is hetcov's, a robot held
near its pose by a neighbour's barrier gets a waypoint after :data:`NEAR_STALL_STEPS`
steps, and the waypoints come from a private fixed-seed generator (the script's random
stream is not touched).  The drive runs through the ``Robotarium``'s own ``get_poses`` /
``set_velocities`` / ``step`` (call-order rules hold, the steps count towards the run's
duration, no errors are counted while it runs).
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
#: --improved: steps a robot may stall near its pose (small command, no arrival) before it
#: gets a waypoint (rps has no such guard).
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
        at_pose = create_at_pose(position_error=0.05, rotation_error=0.2)
    return barrier, controller, at_pose


def drive_to_initial_conditions(robotarium: Any, target: Array, max_steps: int) -> int:
    """Drive ``robotarium``'s robots to the ``3xN`` poses ``target``; return the loop's steps.

    Raises:
        RuntimeError: the robots are not all there after ``max_steps`` steps.
    """
    n = robotarium.number_of_robots
    print(f"Initializing {n} robots to initial conditions...")
    label = None
    axes = getattr(robotarium, "_hc_axes", None)
    if axes is not None:
        label = axes.text(
            0, -0.5, "...INITIALIZING...", color="b", fontweight="bold",
            ha="center", va="center", zorder=999,
        )  # fmt: skip
    drive = _hetcov_drive if defaults.current().improved else _rps_drive
    step = drive(robotarium, target, max_steps)
    print("At initial conditions... Starting Experiment")
    if label is not None:
        label.remove()
    return step


def _stuck(x: Array, target: Array, at_pose: Any, max_steps: int) -> RuntimeError:
    missing = np.flatnonzero(~at_pose(x, target)[1]).tolist()
    return RuntimeError(
        f"robots {missing} did not reach their initial conditions in {max_steps} steps; "
        "are the initial conditions reachable (inside the arena, about 0.25 m apart)?"
    )


def _rps_drive(robotarium: Any, target: Array, max_steps: int) -> int:
    """rps 2.x's loop, as its source has it (see the module docstring)."""
    from robotarium_shim.rps.utilities.misc import generate_random_poses

    n = robotarium.number_of_robots
    barrier, controller, at_pose = _utilities()
    bounds = robotarium.spec.bounds
    x = robotarium.get_poses()
    step = 0
    timers = np.zeros(n, dtype=np.int64)
    anchor = x.copy()
    waypointing = np.zeros(n, dtype=bool)
    waypoints = (
        generate_random_poses(n, spacing=0.4, width=2.75, height=1.75) if n else np.zeros((3, 0))
    )
    ids = np.arange(n)
    robotarium.step()
    while not at_pose(x, target)[0]:
        if step >= max_steps:
            raise _stuck(x, target, at_pose, max_steps)
        x = robotarium.get_poses()
        dxu = controller(x, target)
        mask = at_pose(x, target)[1]
        for i in ids[~np.isin(ids, mask)]:  # rps's mix-up of a mask with indices, kept
            moved = np.linalg.norm(anchor[:2, i] - x[:2, i])
            if waypointing[i]:
                dxu[:, i] = controller(x[:, i].reshape(-1, 1), waypoints[:, i].reshape(-1, 1))[:, 0]
                if moved > DEADLOCK_DISTANCE:
                    waypointing[i] = False
                elif step - timers[i] > DEADLOCK_STEPS:
                    waypoints[:, i] = _waypoint(np.random, x[:, i], bounds)
                    timers[i] = step
            elif step - timers[i] > DEADLOCK_STEPS and moved < DEADLOCK_DISTANCE:
                waypointing[i] = True
                waypoints[:, i] = _waypoint(np.random, x[:, i], bounds)
                timers[i] = step
            elif (
                moved > DEADLOCK_DISTANCE
                or np.linalg.norm(
                    controller(x[:, i].reshape(-1, 1), target[:, i].reshape(-1, 1))[:, 0]
                )
                <= SMALL_COMMAND
            ):
                timers[i] = step
                anchor[:, i] = x[:, i].copy()
        step += 1
        robotarium.set_velocities(ids, barrier(dxu, x))
        robotarium.step()
    return step


def _hetcov_drive(robotarium: Any, target: Array, max_steps: int) -> int:
    """The --improved drive (see the module docstring)."""
    n = robotarium.number_of_robots
    barrier, controller, at_pose = _utilities()
    rng = np.random.RandomState(WAYPOINT_SEED)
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
            raise _stuck(x, target, at_pose, max_steps)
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
