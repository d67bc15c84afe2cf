"""The rps 2.x robot sensors, with rps's noise (parity) or exact (``--improved``).

rps 2.x simulates, after every step, seven infrared distance sensors per robot (rays
against line-segment obstacles and the other robots), wheel encoders, an IMU
(accelerometer, gyro), a magnetometer and a compass heading, each with its noise
model.  With ``noisy=True`` (the default for 2.x instances in parity mode) the noise is
rps's and is drawn from numpy's global generator in rps's order, so a seeded script
sees the same random stream as under rps: per step the distance rays (robot by robot,
ray by ray, only rays that hit: dropout ``rand``, outlier ``rand`` and ``uniform``, or
a Gaussian ``randn``), then ``randn(2, N)`` for the encoders, ``randn(3, N)`` each for the
accelerometer, gyro and magnetometer, and ``randn(N)`` for the compass.  As in rps the
accelerometer's motion terms are zero (rps stores the new command as the old one before
differencing).  With ``noisy=False`` the readings are exact and nothing is drawn.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from robotarium_shim.rps.generations import GenerationSpec
from robotarium_shim.rps.validation import wheel_speeds

Array = NDArray[np.float64]

#: Sensor mounting in the robot frame: x, y (m) and direction (rad) of each of the 7 rays.
DISTANCE_SENSORS_ORIENTATION = np.array(
    [
        [-0.04, 0.0, 0.04, 0.05, 0.04, 0.0, -0.04],
        [0.04, 0.06, 0.05, 0.0, -0.05, -0.06, -0.04],
        [np.pi, np.pi / 2, np.pi / 4, 0.0, -np.pi / 4, -np.pi / 2, -np.pi],
    ]
)
DISTANCE_SENSOR_RANGE = 1.2  # m
CENTER_OFFSET = 0.01  # m, collider centre ahead of the axle (rays start from it)
ENCODER_COUNTS_PER_REVOLUTION = 28
MOTOR_GEAR_RATIO = 100.37
IMU_POSITION = np.array([0.0594 - 0.00319, 0.0344628 - 0.0475])  # m, robot frame
MAGNETOMETER_XY = 6.0712  # uT
MAGNETOMETER_Z = -39.8594  # uT
GRAVITY = 9.81
#: rps 2.x's noise model.
DISTANCE_SENSOR_ERROR = 0.03  # fraction of the distance (std)
DISTANCE_SENSOR_DROPOUT_PROB = 0.035
DISTANCE_SENSOR_OUTLIER_PROB = 0.014
ENCODER_NOISE_STD = 0.25  # counts, times sqrt(max(|counts|, 1))
ACCELEROMETER_NOISE_STDS = np.array([0.012929, 0.012127, 0.052979])  # m/s^2
GYRO_NOISE_STDS = np.array([0.001663, 0.001216, 0.002372])  # rad/s
MAGNETOMETER_NOISE_STDS = np.array([3.275843, 2.365798, 5.232685])  # uT
ORIENTATION_NOISE_STD = 0.310830  # degrees
NOISE_CONSTANTS = (
    "DISTANCE_SENSOR_ERROR",
    "DISTANCE_SENSOR_DROPOUT_PROB",
    "DISTANCE_SENSOR_OUTLIER_PROB",
    "ENCODER_NOISE_STD",
    "ACCELEROMETER_NOISE_STDS",
    "GYRO_NOISE_STDS",
    "MAGNETOMETER_NOISE_STDS",
    "ORIENTATION_NOISE_STD",
)


def check_obstacles(obstacles: object) -> Array:
    """Return obstacles as an ``Mx2x2`` float array of segments (``[k, 0]`` start, ``[k, 1]`` end).

    ``None`` gives no obstacles.

    Raises:
        TypeError: not numeric.  ValueError: wrong shape or non-finite values.
    """
    if obstacles is None:
        return np.zeros((0, 2, 2))
    try:
        segs = np.array(obstacles, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(
            f"obstacles must be an Mx2x2 array of line segments, got {obstacles!r}"
        ) from None
    if segs.size == 0:
        return np.zeros((0, 2, 2))
    if segs.ndim != 3 or segs.shape[1:] != (2, 2):
        raise ValueError(
            f"obstacles must be an Mx2x2 array of segments ([k,0] start, [k,1] end), "
            f"got shape {segs.shape}"
        )
    if not np.all(np.isfinite(segs)):
        raise ValueError("obstacles must be finite")
    return segs


def ray_distances(poses: Array, obstacles: Array, robot_diameter: float) -> Array:
    """Exact readings ``7xN`` of the distance sensors: metres to the first hit, -1 for none.

    Each ray starts at its sensor (mounted relative to the collider centre,
    :data:`CENTER_OFFSET` ahead of the axle) and reaches :data:`DISTANCE_SENSOR_RANGE`.
    It hits obstacle segments and the other robots' colliders (disks of
    ``robot_diameter``); a robot whose disk contains the sensor is not seen.
    """
    n = poses.shape[1]
    k = DISTANCE_SENSORS_ORIENTATION.shape[1]
    out = np.full((k, n), -1.0)
    if n == 0:
        return out
    c, s = np.cos(poses[2]), np.sin(poses[2])
    centres = poses[:2] + CENTER_OFFSET * np.vstack((c, s))  # 2xN
    sx, sy, sa = DISTANCE_SENSORS_ORIENTATION
    # start points and unit directions, (K, N)
    px = centres[0][None, :] + c[None, :] * sx[:, None] - s[None, :] * sy[:, None]
    py = centres[1][None, :] + s[None, :] * sx[:, None] + c[None, :] * sy[:, None]
    ang = poses[2][None, :] + sa[:, None]
    dx, dy = np.cos(ang), np.sin(ang)
    rng = DISTANCE_SENSOR_RANGE
    best = np.full((k, n), np.inf)

    for seg in obstacles:
        ax, ay = seg[0]
        ex, ey = seg[1] - seg[0]
        denom = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((ax - px) * ey - (ay - py) * ex) / denom  # along the ray (m)
            u = ((ax - px) * dy - (ay - py) * dx) / denom  # along the segment (0..1)
        hit = (np.abs(denom) > 1e-12) & (t >= 0) & (t <= rng) & (u >= 0) & (u <= 1)
        best = np.where(hit, np.minimum(best, t), best)

    radius = robot_diameter / 2.0
    for m in range(n):
        ox = centres[0, m] - px
        oy = centres[1, m] - py
        along = ox * dx + oy * dy
        perp2 = ox * ox + oy * oy - along * along
        half = np.sqrt(np.maximum(radius * radius - perp2, 0.0))
        first = along - half
        inside = ox * ox + oy * oy < radius * radius
        hit = (perp2 <= radius * radius) & (first >= 0) & (first <= rng) & ~inside
        hit[:, m] = False
        best = np.where(hit, np.minimum(best, first), best)

    found = best < rng
    out[found] = best[found]
    return out


def ray_endpoints(poses: Array, distances: Array) -> Array:
    """Points ``2x7xN`` where the rays of ``distances`` ended (NaN for -1 readings)."""
    n = poses.shape[1]
    k = DISTANCE_SENSORS_ORIENTATION.shape[1]
    ends = np.full((2, k, n), np.nan)
    if n == 0:
        return ends
    c, s = np.cos(poses[2]), np.sin(poses[2])
    centres = poses[:2] + CENTER_OFFSET * np.vstack((c, s))
    sx, sy, sa = DISTANCE_SENSORS_ORIENTATION
    px = centres[0][None, :] + c[None, :] * sx[:, None] - s[None, :] * sy[:, None]
    py = centres[1][None, :] + s[None, :] * sx[:, None] + c[None, :] * sy[:, None]
    ang = poses[2][None, :] + sa[:, None]
    ok = distances >= 0
    ends[0] = np.where(ok, px + distances * np.cos(ang), np.nan)
    ends[1] = np.where(ok, py + distances * np.sin(ang), np.nan)
    return ends


class Gen2Sensors:
    """The readings a 2.x ``Robotarium`` returns from its ``get_*`` sensor methods.

    Args:
        spec: the generation constants (wheel radius, base length, period).
        number_of_robots: team size.
        obstacles: ``Mx2x2`` segments the distance sensors see.
        distance_sensors: whether the distance sensors are simulated (2.x's
            ``use_distance_sensors``); without them the distances stay NaN.
    """

    def __init__(
        self,
        spec: GenerationSpec,
        number_of_robots: int,
        obstacles: Array,
        distance_sensors: bool,
        noisy: bool = False,
    ) -> None:
        n = number_of_robots
        self.noisy = noisy
        self.spec = spec
        self.obstacles = obstacles
        self.distance_sensors = distance_sensors
        self.distances = np.full((DISTANCE_SENSORS_ORIENTATION.shape[1], n), np.nan)
        self.endpoints = np.full((2, DISTANCE_SENSORS_ORIENTATION.shape[1], n), np.nan)
        self.encoders = np.zeros((2, n))
        self.accelerations = np.zeros((3, n))
        self.gyros = np.zeros((3, n))
        self.magnetic_fields = np.zeros((3, n))
        self.orientations = np.zeros(n)
        self._previous = np.zeros((2, n))

    def update(self, poses: Array, applied: Array) -> None:
        """Read every sensor after a step that ended at ``poses`` under commands ``applied``."""
        dt = self.spec.time_step
        n = poses.shape[1]
        if self.distance_sensors:
            self.distances = ray_distances(poses, self.obstacles, self.spec.robot_diameter)
            if self.noisy:
                self.distances = _noisy_distances(self.distances)
            self.endpoints = ray_endpoints(poses, self.distances)
        counts = (
            wheel_speeds(applied, self.spec)
            * dt
            * ENCODER_COUNTS_PER_REVOLUTION
            * MOTOR_GEAR_RATIO
            / (2.0 * np.pi)
        )
        if self.noisy:
            spread = ENCODER_NOISE_STD * np.sqrt(np.maximum(np.abs(counts), 1.0))
            counts = counts + spread * np.random.randn(*counts.shape)  # noqa: NPY002 - rps's global stream
        self.encoders += np.round(counts)
        previous = applied if self.noisy else self._previous  # rps differences v with itself
        dv = (applied[0] - previous[0]) / dt
        dw = (applied[1] - previous[1]) / dt
        w = applied[1]
        ix, iy = IMU_POSITION
        self.accelerations = np.vstack(
            (dv - dw * iy - w * w * ix, dw * ix - w * w * iy, np.full(n, -GRAVITY))
        )
        self.gyros = np.vstack((np.zeros(n), np.zeros(n), w))
        theta = poses[2]
        self.magnetic_fields = np.vstack(
            (
                MAGNETOMETER_XY * np.cos(theta),
                -MAGNETOMETER_XY * np.sin(theta),
                np.full(n, MAGNETOMETER_Z),
            )
        )
        self.orientations = np.mod(np.degrees(theta), 360.0)
        self._previous = applied.copy()
        if self.noisy:
            self.accelerations += ACCELEROMETER_NOISE_STDS[:, None] * np.random.randn(3, n)  # noqa: NPY002 - rps's global stream
            self.gyros += GYRO_NOISE_STDS[:, None] * np.random.randn(3, n)  # noqa: NPY002 - rps's global stream
            self.magnetic_fields += MAGNETOMETER_NOISE_STDS[:, None] * np.random.randn(3, n)  # noqa: NPY002 - rps's global stream
            degrees = theta * (180.0 / np.pi) + ORIENTATION_NOISE_STD * np.random.randn(n)  # noqa: NPY002 - rps's global stream
            self.orientations = np.mod(degrees, 360.0)


def _noisy_distances(exact: Array) -> Array:
    """rps 2.x's dropout / outlier / Gaussian model on exact readings (-1: no hit)."""
    out = exact.copy()
    for i in range(exact.shape[1]):
        for j in range(exact.shape[0]):
            d = exact[j, i]
            if d < 0:
                continue
            if np.random.rand() < DISTANCE_SENSOR_DROPOUT_PROB:  # noqa: NPY002 - rps's global stream
                out[j, i] = -1.0
            elif np.random.rand() < DISTANCE_SENSOR_OUTLIER_PROB:  # noqa: NPY002 - rps's global stream
                out[j, i] = np.random.uniform(0, DISTANCE_SENSOR_RANGE)  # noqa: NPY002 - rps's global stream
            else:
                noise = DISTANCE_SENSOR_ERROR * d * np.random.randn()  # noqa: NPY002 - rps's global stream
                out[j, i] = np.clip(d + noise, 0, DISTANCE_SENSOR_RANGE)
    return out
