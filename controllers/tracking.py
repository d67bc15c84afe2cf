"""Target models and the Kalman filter bank (paper Sec. II and Sec. V-A).

* :func:`coordinated_turn` -- the discretised coordinated-turn model (40)-(41),
  with the transition matrix corrected as recorded in docs/maths.md (the printed
  F is not a rotation) and a series expansion for ``omega -> 0``.
* :class:`MeasurementModel` -- the linear measurement model (42)-(43) with the
  sensing condition (3).
* :class:`KalmanFilterBank` -- one Kalman filter per target which fuses the
  measurements of every robot in range (stacked H, block-diagonal R) and only
  predicts when no robot sees the target.

Everything here is pure: randomness only through a passed-in
``numpy.random.Generator``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

# Where the filter's R (43) takes its robot-target distance (KalmanFilterBank).
DISTANCE_MODES = ("reported", "predicted", "rms")

# Below this |omega T| the closed forms lose digits to cancellation; the
# Taylor series (to the order below) is exact to double precision there.
_SERIES_THRESHOLD = 1e-3


def _ct_coefficients(omega: float, T: float) -> tuple[float, float, float, float, float]:
    """Return sin(wT)/w, (1-cos wT)/w, 2(wT - sin wT)/w^3, (1-cos wT)/w^2, (wT - sin wT)/w^2."""
    x = omega * T
    if abs(x) < _SERIES_THRESHOLD:
        s_w = T * (1.0 - x * x / 6.0 + x**4 / 120.0)
        c_w = omega * T * T * (0.5 - x * x / 24.0 + x**4 / 720.0)
        m11 = 2.0 * T**3 * (1.0 / 6.0 - x * x / 120.0 + x**4 / 5040.0)
        m13 = T * T * (0.5 - x * x / 24.0 + x**4 / 720.0)
        m14 = omega * T**3 * (1.0 / 6.0 - x * x / 120.0 + x**4 / 5040.0)
        return s_w, c_w, m11, m13, m14
    s, c = np.sin(x), np.cos(x)
    return (
        s / omega,
        (1.0 - c) / omega,
        2.0 * (x - s) / omega**3,
        (1.0 - c) / omega**2,
        (x - s) / omega**2,
    )


def coordinated_turn(omega: float, T: float, S: float) -> tuple[Array, Array]:
    """Discrete coordinated-turn model: transition ``F`` and process noise ``Q``.

    State ``x = [px, py, vx, vy]``; continuous model ``x' = A x + G w`` with
    ``A = [[0,0,1,0],[0,0,0,1],[0,0,0,-omega],[0,0,omega,0]]``, ``G = [0; I]``
    and white acceleration noise of power spectral density ``S``.

    ``F = expm(A T)`` (the corrected form of the matrix printed under (40)) and
    ``Q = S * M`` as in (41).  Both are continuous in ``omega`` at 0, where the
    model becomes the constant-velocity model.

    Args:
        omega: turn rate (rad/s), any real number including 0.
        T: sampling interval (s), > 0.
        S: power spectral density of the process noise, >= 0.
    """
    omega, T, S = float(omega), float(T), float(S)
    if not np.isfinite(omega):
        raise ValueError(f"omega must be finite, got {omega!r}")
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"T must be a positive finite number, got {T!r}")
    if not (np.isfinite(S) and S >= 0):
        raise ValueError(f"S must be a non-negative finite number, got {S!r}")
    s_w, c_w, m11, m13, m14 = _ct_coefficients(omega, T)
    cs, sn = np.cos(omega * T), np.sin(omega * T)
    F = np.array(
        [
            [1.0, 0.0, s_w, -c_w],
            [0.0, 1.0, c_w, s_w],
            [0.0, 0.0, cs, -sn],
            [0.0, 0.0, sn, cs],
        ]
    )
    M = np.array(
        [
            [m11, 0.0, m13, m14],
            [0.0, m11, -m14, m13],
            [m13, -m14, T, 0.0],
            [m14, m13, 0.0, T],
        ]
    )
    return F, S * M


@dataclass(frozen=True)
class MeasurementModel:
    """Linear measurement model (42)-(43) for ``N`` robots.

    ``z_{n,i} = H x_n + zeta``, ``zeta ~ N(0, eta_i * d * M_R)``, taken only when
    the robot-target distance ``d <= r_i`` (3).  ``min_distance`` floors ``d``
    in the covariance so that R stays positive definite when a robot sits on a
    target (the paper's R vanishes there).
    """

    H: Array
    M_R: Array
    eta: Array
    radii: Array
    min_distance: float = 1e-2

    def __post_init__(self) -> None:
        H = np.atleast_2d(np.asarray(self.H, dtype=np.float64))
        M_R = np.atleast_2d(np.asarray(self.M_R, dtype=np.float64))
        eta = np.asarray(self.eta, dtype=np.float64).ravel()
        radii = np.asarray(self.radii, dtype=np.float64).ravel()
        if M_R.shape != (H.shape[0], H.shape[0]):
            raise ValueError(f"M_R must be {H.shape[0]}x{H.shape[0]} to match H, got {M_R.shape}")
        if not np.allclose(M_R, M_R.T) or np.linalg.eigvalsh(M_R).min() <= 0:
            raise ValueError(f"M_R must be symmetric positive definite, got {M_R.tolist()}")
        if eta.shape != radii.shape:
            raise ValueError(
                f"eta {eta.shape} and radii {radii.shape} must have one entry per robot"
            )
        if np.any(eta <= 0):
            raise ValueError(f"eta must be positive, got {eta.tolist()}")
        if np.any(radii <= 0):
            raise ValueError(f"radii must be positive, got {radii.tolist()}")
        if not self.min_distance > 0:
            raise ValueError(f"min_distance must be positive, got {self.min_distance!r}")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "M_R", M_R)
        object.__setattr__(self, "eta", eta)
        object.__setattr__(self, "radii", radii)

    @property
    def n_robots(self) -> int:
        return self.eta.size

    def in_range(self, sensors: ArrayLike, target_position: ArrayLike) -> NDArray[np.bool_]:
        """Sensing condition (3): which of the ``(N,2)`` sensors see the target."""
        d = np.linalg.norm(np.asarray(sensors, float) - np.asarray(target_position, float), axis=1)
        return d <= self.radii

    def noise_scales(self, robots: ArrayLike, distances: ArrayLike) -> Array:
        """The factors ``c_i = eta_i * max(d_i, min_distance)`` of ``R = c_i M_R`` (43), for
        each of ``robots`` at its ``distances``."""
        d = np.maximum(np.asarray(distances, dtype=np.float64), self.min_distance)
        return self.eta[np.asarray(robots, dtype=np.int64)] * d

    def covariance(self, robot: int, distance: float) -> Array:
        """R_{n,i} = eta_i * max(d, min_distance) * M_R, eq. (43)."""
        return float(self.noise_scales(robot, distance)) * self.M_R

    def measure(self, x_true: ArrayLike, robot: int, distance: float, xi: ArrayLike) -> Array:
        """Measurement of ``x_true`` by ``robot`` at the true ``distance`` from a standard normal
        draw ``xi``: ``z = H x + L xi`` with ``L L^T = R(distance)``."""
        L = np.linalg.cholesky(self.covariance(robot, distance))
        return self.H @ np.asarray(x_true, float) + L @ np.asarray(xi, float)

    def sample(
        self, rng: np.random.Generator, x_true: ArrayLike, robot: int, distance: float
    ) -> Array:
        """Draw one measurement of the state ``x_true`` by ``robot`` at the true ``distance``."""
        return self.measure(x_true, robot, distance, rng.standard_normal(self.H.shape[0]))


@dataclass(frozen=True)
class Measurement:
    """One robot's measurement ``z`` of one target.

    ``distance`` is the robot-target range the sensor reports with the sample, if it
    reports one (``None`` otherwise); the filter uses it for R (43) with
    ``distance_mode="reported"``.
    """

    target: int
    robot: int
    z: Array
    distance: float | None = None


@dataclass
class TargetEstimate:
    """Posterior ``x+`` (4,) and ``P+`` (4,4) of one target, and who measured it last."""

    x: Array
    P: Array
    measured_by: tuple[int, ...] = field(default_factory=tuple)


class KalmanFilterBank:
    """One Kalman filter per target (Sec. V-A), fusing every robot in range.

    The noise covariance (43) of robot ``i`` needs the robot-target distance ``d``.
    ``distance_mode`` says where it comes from:

    * ``"reported"``: the range each :class:`Measurement` carries (a sensor that
      reports range with its sample, as the simulated sensors do); the paper's R.
    * ``"predicted"``: ``|x-[:2] - p_i|`` from the predicted target position.
    * ``"rms"``: the root mean square distance under the prediction,
      ``sqrt(|x-[:2] - p_i|^2 + tr P-[:2,:2])``; an upper bound on the typical
      distance, so it overstates R (an underconfident filter).

    All of one target's measurements of a step are fused at once in information form
    (:func:`information_update`: every robot shares ``H`` and ``M_R``, so the sums over the
    robots in range collapse to one 4x4 update); ``P`` stays symmetric positive definite.
    :func:`joseph_update` (the stacked-measurement Joseph form) is the reference it is
    tested against.

    :meth:`correct` checks every measurement: its target and robot must be ``int``
    indices in range and its ``z`` must have one entry per row of ``H`` (else
    ``ValueError`` naming the field).  A measurement whose ``z`` has a NaN or inf entry
    is skipped, leaving the filter as if it had not been taken (one such sample would
    otherwise make the estimate NaN for good), and counted.

    Attributes:
        rejected_measurements: number of measurements skipped so far because their ``z``
            was not finite (one per :class:`Measurement`, not per entry).
    """

    def __init__(
        self,
        F: Sequence[ArrayLike],
        Q: Sequence[ArrayLike],
        model: MeasurementModel,
        x0: Sequence[ArrayLike],
        P0: Sequence[ArrayLike],
        distance_mode: str = "reported",
    ) -> None:
        if distance_mode not in DISTANCE_MODES:
            raise ValueError(
                f"distance_mode must be one of {list(DISTANCE_MODES)}, got {distance_mode!r}"
            )
        self.distance_mode = distance_mode
        self.rejected_measurements = 0
        self.F = [np.asarray(f, dtype=np.float64) for f in F]
        self.Q = [np.asarray(q, dtype=np.float64) for q in Q]
        self.model = model
        self.estimates = [
            TargetEstimate(np.array(x, dtype=np.float64), np.array(p, dtype=np.float64))
            for x, p in zip(x0, P0, strict=True)
        ]
        if not (len(self.F) == len(self.Q) == len(self.estimates)):
            raise ValueError(
                f"need one F, Q, x0, P0 per target, got {len(self.F)}, {len(self.Q)}, "
                f"{len(self.estimates)}"
            )
        for n, est in enumerate(self.estimates):
            if est.x.shape != (4,) or est.P.shape != (4, 4):
                raise ValueError(f"target {n}: x0 must be (4,), P0 (4,4); got {est.x.shape}")
            if np.linalg.eigvalsh(0.5 * (est.P + est.P.T)).min() <= 0:
                raise ValueError(f"target {n}: P0 must be positive definite")

    @property
    def n_targets(self) -> int:
        return len(self.estimates)

    def predict(self) -> None:
        """Prediction step: x- = F x+, P- = F P+ F^T + Q."""
        for est, F, Q in zip(self.estimates, self.F, self.Q, strict=True):
            est.x = F @ est.x
            P = F @ est.P @ F.T + Q
            est.P = 0.5 * (P + P.T)
            est.measured_by = ()

    def correct(self, sensors: ArrayLike, measurements: Sequence[Measurement]) -> None:
        """Correction step with every measurement of this step.

        Measurements with a non-finite ``z`` are skipped and counted in
        :attr:`rejected_measurements`; a target left without measurements keeps its
        prediction.

        Args:
            sensors: ``(N,2)`` sensor positions (points ahead of the axles).
            measurements: the measurements taken this step, any order.

        Raises:
            ValueError: a target or robot index that is not an ``int`` (``bool`` and
                ``float`` are refused) or out of range, a ``z`` without one entry per row
                of ``H``, ``sensors`` not ``(N,2)``, or a measuring robot's sensor position
                not finite.  Nothing is updated then.
        """
        sensors = np.asarray(sensors, dtype=np.float64)
        n_robots = self.model.n_robots
        if sensors.shape != (n_robots, 2):
            raise ValueError(f"sensors must have shape ({n_robots}, 2), got {sensors.shape}")
        by_target: dict[int, list[tuple[int, Array, float | None]]] = {}
        rejected = 0
        for m in measurements:
            n = _index(m.target, "target", self.n_targets)
            i = _index(m.robot, "robot", n_robots)
            z = self._measurement_vector(m, n, i)
            if not np.isfinite(z).all():
                rejected += 1
                continue
            if not np.isfinite(sensors[i]).all():
                raise ValueError(
                    f"sensors: position of robot {i} (measuring target {n}) is not finite: "
                    f"{sensors[i].tolist()}"
                )
            by_target.setdefault(n, []).append((i, z, m.distance))
        self.rejected_measurements += rejected
        model = self.model
        for n, ms in by_target.items():
            est = self.estimates[n]
            ms.sort(key=lambda m: m[0])
            robots = np.array([m[0] for m in ms], dtype=np.int64)
            dist = self._noise_distances(sensors, est, n, robots, [m[2] for m in ms])
            z = np.array([m[1] for m in ms])
            scales = model.noise_scales(robots, dist)  # R_i = c_i M_R (43)
            est.x, est.P = information_update(est.x, est.P, z, scales, model.H, model.M_R)
            est.measured_by = tuple(robots.tolist())

    def _noise_distances(
        self,
        sensors: Array,
        est: TargetEstimate,
        target: int,
        robots: NDArray[np.int64],
        reported: Sequence[float | None],
    ) -> Array:
        """The distance ``d`` in R (43) for each of one target's measurements (by ``robots``,
        with the ranges their sensors ``reported``)."""
        if self.distance_mode == "reported":
            missing = [int(i) for i, d in zip(robots, reported, strict=True) if d is None]
            if missing:
                raise ValueError(
                    f"distance_mode 'reported': the measurements of target {target} by "
                    f"robots {missing} carry no distance"
                )
            return np.array(reported, dtype=np.float64)
        dist = np.linalg.norm(sensors[robots] - est.x[:2], axis=1)
        if self.distance_mode == "rms":
            dist = np.sqrt(dist * dist + est.P[0, 0] + est.P[1, 1])
        return dist

    def _measurement_vector(self, m: Measurement, target: int, robot: int) -> Array:
        """``m.z`` as a float vector with one entry per row of ``H`` (else ``ValueError``)."""
        rows = self.model.H.shape[0]
        where = f"measurement of target {target} by robot {robot}"
        try:
            z = np.asarray(m.z, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: z must be {rows} numbers, got {m.z!r}") from None
        if z.ndim > 1:
            z = np.squeeze(z)
        if z.shape != (rows,):
            got = f"{z.size}" if z.ndim <= 1 else f"shape {z.shape}"
            raise ValueError(f"{where}: z must have {rows} entries, got {got}")
        return z

    def step(self, sensors: ArrayLike, measurements: Sequence[Measurement]) -> list[TargetEstimate]:
        """Predict, then correct with the measurements of this step; returns the posteriors."""
        self.predict()
        self.correct(sensors, measurements)
        return self.estimates

    def position_marginals(self) -> tuple[Array, Array]:
        """Means ``(M,2)`` and covariances ``(M,2,2)`` of the position parts of the posteriors."""
        means = np.array([e.x[:2] for e in self.estimates])
        covs = np.array([e.P[:2, :2] for e in self.estimates])
        return means, covs


def _index(value: object, name: str, count: int) -> int:
    """``value`` as an index into ``count`` items, or ``ValueError`` naming ``name``:
    an ``int`` (numpy integers too; ``bool`` and floats such as ``1.0`` are refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} index must be an int, got {value!r}")
    if not 0 <= value < count:
        kind = "of unknown target" if name == "target" else "by unknown robot"
        raise ValueError(f"measurement {kind} {value} (there are {count})")
    return int(value)


def joseph_update(x: Array, P: Array, z: Array, H: Array, R: Array) -> tuple[Array, Array]:
    """Kalman correction with the Joseph-form covariance update."""
    S = H @ P @ H.T + R
    S = 0.5 * (S + S.T)
    # K = P H^T S^-1 via a Cholesky solve (S is SPD).
    L = np.linalg.cholesky(S)
    K = np.linalg.solve(L.T, np.linalg.solve(L, H @ P)).T
    x_new = x + K @ (z - H @ x)
    I_KH = np.eye(P.shape[0]) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x_new, 0.5 * (P_new + P_new.T)


def information_update(
    x: Array, P: Array, z: Array, scales: Array, H: Array, M_R: Array
) -> tuple[Array, Array]:
    """Kalman correction with ``k`` measurements ``z`` ``(k, rows)`` of one state, each
    ``z_i = H x + v_i``, ``v_i ~ N(0, c_i M_R)`` independent (``scales`` = ``c_i``), in
    information form:

    ``P+^-1 = P-^-1 + sum_i H^T R_i^-1 H = P-^-1 + (sum_i 1/c_i) H^T M_R^-1 H`` and
    ``x+ = x- + P+ sum_i H^T R_i^-1 (z_i - H x-)``,

    the same posterior as the update with the stacked ``H`` and block-diagonal ``R``
    (:func:`joseph_update`), in O(k) instead of O(k^3).  ``P+`` is formed from the Cholesky
    factor of the information matrix and symmetrised, so it stays symmetric positive
    definite.
    """
    Ht_Minv = np.linalg.solve(M_R, H).T  # H^T M_R^-1 (M_R symmetric)
    inv_c = 1.0 / np.asarray(scales, dtype=np.float64)
    eye = np.eye(P.shape[0])
    Lp = np.linalg.cholesky(P)
    P_inv = np.linalg.solve(Lp.T, np.linalg.solve(Lp, eye))
    Y = P_inv + inv_c.sum() * (Ht_Minv @ H)
    Ly = np.linalg.cholesky(0.5 * (Y + Y.T))
    P_new = np.linalg.solve(Ly.T, np.linalg.solve(Ly, eye))
    P_new = 0.5 * (P_new + P_new.T)
    innovation = inv_c @ (np.asarray(z, dtype=np.float64) - x @ H.T)  # sum_i (z_i - H x) / c_i
    return x + P_new @ (Ht_Minv @ innovation), P_new
