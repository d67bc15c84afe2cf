"""One object that runs the whole control step (docs/architecture.md, "One control step, as data").

poses -> sensor points -> Kalman predict/correct -> Gaussian-mixture density
-> weighted Voronoi coverage (16)-(37) -> nominal velocity (39) -> CBF-QP (15)
-> unicycle commands within the wheel limits.

:meth:`CoverageTracker.step` is :meth:`~CoverageTracker.plan` (estimate, cover, dc/dt)
followed by :meth:`~CoverageTracker.actuate` ((39), the filter and the unicycle mapping).
``actuate``'s velocity argument is the seam: another velocity (a learned policy's) takes the
place of (39) and goes through the same filter and mapping.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.cells import CellGeometry
from controllers.config import ControllerConfig, Scenario, ZoneConfig
from controllers.coverage import CoverageState, coverage_state
from controllers.density import GaussianMixture
from controllers.dynamics import centroid_rate, coverage_velocity
from controllers.safety_filter import (
    ClassK,
    DiskKeepOut,
    EllipseKeepOut,
    FilterResult,
    PairBarrier,
    PolygonKeepOut,
    RectangleKeepIn,
    SafetyFilter,
    SpeedLimit,
    UnicycleLimits,
    Zone,
)
from controllers.tracking import KalmanFilterBank, Measurement, MeasurementModel, coordinated_turn
from controllers.unicycle import DifferentialDriveParams, projection_points, si_to_uni

Array = NDArray[np.float64]

GROUND = "unicycle"
HOLONOMIC = "holonomic"


@dataclass(frozen=True)
class Plan:
    """The first half of a control step: estimate and cover, up to the nominal velocity
    (39) (:meth:`CoverageTracker.nominal_velocity`).

    Attributes:
        poses: ``(N,3)`` the poses the step starts from.
        points: ``(N,2)`` controlled points (sensor positions).
        frozen: ``(N,)`` robots out of the loop this step (lost contact).
        density: the posterior Gaussian mixture.
        coverage: the coverage state under it.
        dc_dt: ``(A,2)`` the centroid rate (38) of the active robots, or None.
    """

    poses: Array
    points: Array
    frozen: NDArray[np.bool_]
    density: GaussianMixture
    coverage: CoverageState
    dc_dt: Array | None

    @property
    def active(self) -> NDArray[np.int64]:
        return np.flatnonzero(~self.frozen)


@dataclass(frozen=True)
class StepOutput:
    """Everything one control step produced.

    Attributes:
        commands: ``(N,2)`` per robot: ``[v, w]`` for unicycles, ``[vx, vy]`` for holonomic robots.
        points: ``(N,2)`` controlled points (sensor positions).
        u_nominal: ``(N,2)`` the velocities that entered the filter: the coverage velocities
            (39), or those given to :meth:`CoverageTracker.actuate` in their place.
        u_safe: ``(N,2)`` filtered velocities (15) (with the filter off, ``u_nominal``).
        coverage: the coverage state under the posterior density.
        density: the posterior Gaussian mixture.
        safety: the safety filter's report.
    """

    commands: Array
    points: Array
    u_nominal: Array
    u_safe: Array
    coverage: CoverageState
    density: GaussianMixture
    safety: FilterResult


def measurement_model(scenario: Scenario) -> MeasurementModel:
    """The measurement model (42)-(43) of a scenario's robots."""
    tr = scenario.tracking
    return MeasurementModel(
        H=np.asarray(tr.measurement_matrix),
        M_R=np.asarray(tr.noise_shape),
        eta=[r.noise_eta for r in scenario.robots],
        radii=[r.sensing_radius for r in scenario.robots],
        min_distance=tr.min_noise_distance,
    )


def _xy(indices: NDArray[np.int64]) -> NDArray[np.int64]:
    """Rows/columns ``2i, 2i+1`` of the robots ``indices`` in a ``(2N,...)`` array."""
    return np.stack((2 * indices, 2 * indices + 1), axis=-1).ravel()


def zone_from_config(z: ZoneConfig) -> Zone:
    """Build the barrier zone described by a scenario zone."""
    alpha = ClassK(z.gain, z.class_k)  # type: ignore[arg-type]
    if z.kind == "ellipse":
        return EllipseKeepOut(a=z.a, b=z.b, alpha=alpha, center=z.center)
    if z.kind == "disk":
        return DiskKeepOut(center=z.center, radius=z.radius, alpha=alpha)
    if z.kind == "polygon":
        return PolygonKeepOut(vertices=z.vertices, alpha=alpha)
    raise ValueError(f"unknown zone kind {z.kind!r}")


class CoverageTracker:
    """The paper's controller for ``N`` robots and ``M`` targets.

    Build it with :meth:`from_scenario`; call :meth:`step` once per control period.
    """

    def __init__(
        self,
        weights: ArrayLike,
        domain: tuple[float, float, float, float],
        kalman: KalmanFilterBank,
        safety: SafetyFilter,
        drives: Sequence[str],
        platform: DifferentialDriveParams,
        dt: float,
        settings: ControllerConfig,
        coverage: Callable[..., CoverageState] = coverage_state,
    ) -> None:
        """``settings``: kappa, N_l, dc/dt on or off and the coverage method of (39) (a
        scenario's ``[controller]`` table, its variant resolved: ``weight_gain`` and
        ``equal_weights`` are already in ``weights``, ``zones_for_all`` in ``safety``).
        ``coverage``: the function with :func:`~controllers.coverage.coverage_state`'s
        signature that computes the coverage (default: that function; another must return
        what it returns, e.g. a memo shared by two trackers that cover the same density)."""
        self.weights = np.asarray(weights, dtype=np.float64)
        self.domain = tuple(float(v) for v in domain)
        self.kalman = kalman
        self.safety = safety
        self.drives = tuple(drives)
        if any(d not in (GROUND, HOLONOMIC) for d in self.drives):
            raise ValueError(f"drives must be {GROUND!r} or {HOLONOMIC!r}, got {self.drives}")
        self.platform = platform
        self.dt = float(dt)
        self.kappa = float(settings.kappa)
        self.neumann_terms = int(settings.neumann_terms)
        self.coverage_kwargs = {
            "method": settings.coverage_method,
            "resolution": settings.grid_resolution,
            "mass_floor": settings.mass_floor,
        }
        self.use_centroid_rate = bool(settings.centroid_rate)
        self.coverage = coverage
        self._previous_density: GaussianMixture | None = None
        self._previous_active: tuple[int, ...] = ()
        self._geometry: CellGeometry | None = None
        self._geometry_active: tuple[int, ...] = ()
        self._holonomic = np.array([d == HOLONOMIC for d in self.drives])

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        drives: Sequence[str] | None = None,
        qp_solver: str = "auto",
        coverage: Callable[..., CoverageState] = coverage_state,
    ) -> CoverageTracker:
        """The controller a scenario describes; ``drives`` overrides the kinematics per robot
        (default: every robot a unicycle, as on the Robotarium); ``qp_solver`` is the safety
        filter's back end (``"auto"``: OSQP below 50 robots and PIQP from there on;
        ``"osqp"``, ``"piqp"``, or ``"cvxopt"`` where neither is installed); ``coverage`` as
        in the constructor."""
        n = scenario.n_robots
        drives = tuple(drives) if drives is not None else (GROUND,) * n
        if len(drives) != n:
            raise ValueError(f"drives must name {n} robots, got {len(drives)}")
        pf = platform = scenario.platform
        tr = scenario.tracking
        undrawn = [k + 1 for k, t in enumerate(scenario.targets) if t.prior_mean is None]
        if undrawn:
            raise ValueError(
                f"targets {undrawn} have no prior_mean: draw it first "
                "(controllers.config.draw_priors(scenario, rng))"
            )
        model = measurement_model(scenario)
        models = [
            coordinated_turn(t.turn_rate, tr.time_step, t.noise_psd) for t in scenario.targets
        ]
        kalman = KalmanFilterBank(
            F=[m[0] for m in models],
            Q=[m[1] for m in models],
            model=model,
            x0=[t.prior_mean for t in scenario.targets],
            P0=[np.diag(np.square(t.prior_std)) for t in scenario.targets],
            distance_mode=tr.noise_distance,
        )
        sc = scenario.safety
        a = scenario.arena
        arena = RectangleKeepIn(
            a.xmin,
            a.xmax,
            a.ymin,
            a.ymax,
            ClassK(sc.arena_gain, sc.arena_class_k),
            sc.arena_margin,  # type: ignore[arg-type]
        )
        zones = [
            (arena, *(zone_from_config(scenario.zone(zn)) for zn in r.zones))
            for r in scenario.robots
        ]
        limits = [
            SpeedLimit(sc.aerial_max_speed)
            if d == HOLONOMIC
            else UnicycleLimits(platform, sc.wheel_limit_fraction)
            for d in drives
        ]
        pair = PairBarrier(sc.pair_distance, ClassK(sc.pair_gain, sc.pair_class_k), sc.pair_cutoff)  # type: ignore[arg-type]
        safety = SafetyFilter(zones, limits, pair, dt=pf.time_step, solver=qp_solver)
        return cls(
            weights=scenario.partition_weights(),  # f_pc(r), or equal (controllers/variants.py)
            domain=a.bounds,
            kalman=kalman,
            safety=safety,
            drives=drives,
            platform=platform,
            dt=pf.time_step,
            settings=scenario.controller,
            coverage=coverage,
        )

    @property
    def n_robots(self) -> int:
        return self.weights.size

    def _coverage(
        self,
        points: Array,
        density: GaussianMixture,
        active: NDArray[np.int64],
        previous: GaussianMixture | None,
    ) -> tuple[CoverageState, Array | None]:
        """Coverage of the active robots, reported for the whole team (inactive robots: no
        mass, centroid at their own point, zero Jacobian blocks); and the active robots'
        centroids under ``previous`` on the same cells (for dc/dt (38)), if given."""
        # The previous step's cells warm-start this step's while the same robots take part.
        same = self._geometry is not None and self._geometry_active == tuple(active)
        cov = self.coverage(
            points, self.weights[active], self.domain, density, previous=previous,
            warm_start=self._geometry if same else True, **self.coverage_kwargs,
        )  # fmt: skip
        self._geometry, self._geometry_active = cov.geometry, tuple(active)
        before = cov.previous_centroids
        if active.size == self.n_robots:
            return cov, before
        n = self.n_robots
        masses = np.zeros(n)
        moments = np.zeros((n, 2))
        centroids = np.zeros((n, 2))
        cells = np.zeros(n)
        dc_dp = np.zeros((2 * n, 2 * n))
        masses[active], moments[active], centroids[active] = (
            cov.masses,
            cov.first_moments,
            cov.centroids,
        )
        if cov.cell_costs is not None:
            cells[active] = cov.cell_costs
        dc_dp[np.ix_(_xy(active), _xy(active))] = cov.dc_dp
        neighbors = frozenset((int(active[i]), int(active[j])) for i, j in cov.neighbors)
        team = CoverageState(
            masses, moments, centroids, cov.cost, dc_dp, neighbors, cov.method, cell_costs=cells
        )
        return team, before

    def sensor_points(self, poses: ArrayLike) -> Array:
        """Controlled points ``(N,2)``: ahead of the axle for unicycles, the position itself otherwise."""
        P = np.asarray(poses, dtype=np.float64)
        pts = projection_points(P, self.platform.projection_distance)
        pts[self._holonomic] = P[self._holonomic, :2]
        return pts

    def step(
        self, poses: ArrayLike, measurements: Sequence[Measurement], inactive: Sequence[int] = ()
    ) -> StepOutput:
        """One control step: :meth:`plan`, then :meth:`actuate` with the coverage velocities.

        Args:
            poses: ``(N,3)`` robot poses ``[x, y, theta]``.
            measurements: this step's measurements (from the robots in range).
            inactive: robots that are out of the loop (lost contact): they take no part in
                the coverage, their measurements are ignored, and the safety filter keeps
                them still as fixed obstacles for the others.
        """
        return self.actuate(self.plan(poses, measurements, inactive))

    def plan(
        self, poses: ArrayLike, measurements: Sequence[Measurement], inactive: Sequence[int] = ()
    ) -> Plan:
        """The first half of :meth:`step` (same arguments): Kalman predict/correct, the
        posterior density, its coverage and dc/dt (38) (:meth:`cover`)."""
        P = np.asarray(poses, dtype=np.float64)
        if P.shape != (self.n_robots, 3):
            raise ValueError(f"poses must be ({self.n_robots},3), got {P.shape}")
        frozen = np.zeros(self.n_robots, dtype=bool)
        frozen[list(inactive)] = True
        active = np.flatnonzero(~frozen)
        points = self.sensor_points(P)
        self.kalman.step(points, [m for m in measurements if not frozen[m.robot]])
        means, covs = self.kalman.position_marginals()
        density = GaussianMixture(means, covs)
        cov, dc_dt = self.cover(points, density, active)
        return Plan(P, points, frozen, density, cov, dc_dt)

    def nominal(
        self, points: Array, density: GaussianMixture, active: NDArray[np.int64] | None = None
    ) -> tuple[CoverageState, Array]:
        """Coverage (16)-(37) of ``density`` by the ``active`` robots (default: all) at
        ``points`` ``(N,2)``, and their velocities (39) ``(N,2)`` (zero for the others):
        :meth:`cover`, then (39)."""
        if active is None:
            active = np.arange(self.n_robots)
        cov, dc_dt = self.cover(points, density, active)
        return cov, self._velocity(points, cov, dc_dt, active)

    def cover(
        self, points: Array, density: GaussianMixture, active: NDArray[np.int64]
    ) -> tuple[CoverageState, Array | None]:
        """Coverage (16)-(37) of ``density`` by the ``active`` robots at ``points``, and
        their dc/dt (38), or None: it compares with the density of the previous call, when
        that call had the same active robots (and the scenario uses it); this call's
        density becomes the next call's reference."""
        rate = (
            self.use_centroid_rate
            and self._previous_density is not None
            and self._previous_active == tuple(active)
        )
        # dc/dt (38): the centroids of this step's cells under the previous density, from the
        # same cell construction (the robots have not moved since)
        previous = self._previous_density if rate else None
        cov, before = self._coverage(points[active], density, active, previous)
        dc_dt = None
        if before is not None:
            dc_dt = centroid_rate(cov.centroids[active], before, self.dt)
        self._previous_density = density
        self._previous_active = tuple(active)
        return cov, dc_dt

    def nominal_velocity(self, plan: Plan) -> Array:
        """The nominal velocities (39) ``(N,2)`` of a plan (zero for frozen robots)."""
        return self._velocity(plan.points, plan.coverage, plan.dc_dt, plan.active)

    def _velocity(
        self, points: Array, cov: CoverageState, dc_dt: Array | None, active: NDArray[np.int64]
    ) -> Array:
        u_nom = np.zeros((self.n_robots, 2))
        dc_dp = cov.dc_dp[np.ix_(_xy(active), _xy(active))]
        u_nom[active] = coverage_velocity(
            points[active], cov.centroids[active], dc_dp, dc_dt, self.kappa, self.neumann_terms
        )
        return u_nom

    def actuate(self, plan: Plan, u: ArrayLike | None = None, *, safety: bool = True) -> StepOutput:
        """The second half of :meth:`step`: the velocities ``u`` ``(N,2)`` (default: the
        plan's coverage velocities (39), :meth:`nominal_velocity`) through the CBF-QP (15),
        then to unicycle commands.

        ``safety=False`` skips the filter (frozen robots are still held at zero): ``u`` goes
        to the unicycle mapping as it is, and the report's status is ``"off"``.
        """
        n = self.n_robots
        u_in = self.nominal_velocity(plan) if u is None else np.array(u, dtype=np.float64)
        if u_in.shape != (n, 2):
            raise ValueError(f"velocities must be ({n},2), got {u_in.shape}")
        if safety:
            result = self.safety.filter(plan.points, u_in, plan.poses, frozen=plan.frozen)
        else:
            held = np.where(plan.frozen[:, None], 0.0, u_in)
            result = FilterResult(held, "off", "safety filter off")
        commands = si_to_uni(result.u, plan.poses, self.platform.projection_distance)
        commands[self._holonomic] = result.u[self._holonomic]
        return StepOutput(
            commands=commands,
            points=plan.points,
            u_nominal=u_in,
            u_safe=result.u,
            coverage=plan.coverage,
            density=plan.density,
            safety=result,
        )
