"""Barrier certificates with rps's names and signatures (``rps.utilities.barrier_certificates``).

Every certificate is a CBF-QP solved by hetcov's :class:`~controllers.safety_filter.SafetyFilter`
(OSQP, warm-started, built lazily on the first call for each number of robots) with
the constraints rps states:

* pairs: ``2 (p_i - p_j) . (u_i - u_j) + gain h^3 >= 0``, ``h = |p_i - p_j|^2 - D^2``;
* boundary (``*_with_boundary``): ``0.4 gain (b - D/2 - x)^3`` on each of the four edges;
* obstacles (2.x ``create_uni_barrier_certificate_with_boundary``): static keep-out
  disks of radius ``D`` around each obstacle point;
* speed: rps 2.x's octagon ``|u| <= magnitude_limit``; classic rps instead scales the
  nominal velocities to ``magnitude_limit`` before solving, which the shim does too,
  bounding the result by the octagon around that circle;
* unicycles additionally keep both wheels within 99 % of 12.5 rad/s (rows of the same QP).

Unicycle certificates work on the points ``projection_distance`` ahead of the axles,
at ``D = safety_radius + projection_distance`` (classic) or ``safety_radius +
2 projection_distance`` (2.x), as rps does.  Classic names: ``create_single_integrator_*``,
``create_unicycle_*``; 2.x names: ``create_si_*``, ``create_uni_*``.  The robust
(disturbance-aware) differential-drive certificates are in
:mod:`robotarium_shim.rps.utilities.barrier_certificates2`, re-exported here under their
classic names.  As in rps, a star import also brings the transformation functions.
Differences from rps: ``ROBOTARIUM.md``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from controllers.safety_filter import ClassK, SpeedLimit
from robotarium_shim.rps.parity import improved
from robotarium_shim.rps.utilities import _rps_qp
from robotarium_shim.rps.utilities._certificates import (
    CertificateDesign,
    TwoGainCubic,
    boundary,
    distance,
    gain,
    si_certificate,
    speed,
    unicycle_certificate,
    unicycle_limits,
)
from robotarium_shim.rps.utilities._checks import FloatArray
from robotarium_shim.rps.utilities.barrier_certificates2 import (
    create_unicycle_differential_drive_barrier_certificate,
    create_unicycle_differential_drive_barrier_certificate_with_boundary,
)
from robotarium_shim.rps.utilities.transformations import (
    create_si_to_uni_dynamics,
    create_si_to_uni_dynamics_with_backwards_motion,
    create_si_to_uni_mapping,
    create_uni_to_si_dynamics,
    create_uni_to_si_mapping,
)

__all__ = [
    "np",
    "create_single_integrator_barrier_certificate",
    "create_single_integrator_barrier_certificate_with_boundary",
    "create_single_integrator_barrier_certificate2",
    "create_unicycle_barrier_certificate",
    "create_unicycle_barrier_certificate_with_boundary",
    "create_unicycle_barrier_certificate2",
    "create_unicycle_differential_drive_barrier_certificate",
    "create_unicycle_differential_drive_barrier_certificate_with_boundary",
    "create_si_barrier_certificate",
    "create_si_barrier_certificate_with_boundary",
    "create_uni_barrier_certificate",
    "create_uni_barrier_certificate_with_boundary",
    # rps's barrier_certificates star-imports the transformations, so scripts may rely on them
    "create_si_to_uni_dynamics",
    "create_si_to_uni_dynamics_with_backwards_motion",
    "create_si_to_uni_mapping",
    "create_uni_to_si_dynamics",
    "create_uni_to_si_mapping",
]

Certificate = Callable[..., FloatArray]

#: rps 2.x's private QP helper, which its ``sensors/distance_sensor_avoidance.py`` example imports.
_solve_qp = _rps_qp.solve_qp

#: The arena, ``[x_min, x_max, y_min, y_max]``.
ARENA = (-1.6, 1.6, -1.0, 1.0)
#: Default boundary of 2.x's ``create_si_barrier_certificate_with_boundary`` (rps 2.x's value).
SI_BOUNDARY_2X = (-1.7, 1.7, -1.1, 1.1)
#: Classic rps's smallest accepted safety radius (the robot's width).
CLASSIC_MIN_RADIUS = 0.12
#: Classic rps's largest accepted magnitude limit (the GRITSbot's top speed).
CLASSIC_MAX_SPEED = 0.2
CLASSIC_BASE_LENGTH = 0.105
GEN2_BASE_LENGTH = 0.11
_OCTAGON = np.cos(np.pi / 8)


def _classic_si_limit(magnitude_limit: float) -> SpeedLimit:
    # the octagon around the circle |u| <= magnitude_limit: never cuts a capped nominal
    return SpeedLimit(magnitude_limit / _OCTAGON)


def _boundary_gain(barrier_gain: float) -> ClassK:
    return ClassK(0.4 * barrier_gain, "cubic")


# ---------------------------------------------------------------- classic: single integrator


def create_single_integrator_barrier_certificate(
    barrier_gain: float = 100, safety_radius: float = 0.17, magnitude_limit: float = 0.2
) -> Certificate:
    """Collision avoidance for single integrators (classic rps).

    Args:
        barrier_gain: positive gain of the cubic class-K function.
        safety_radius: distance kept between robots (m), at least 0.12.
        magnitude_limit: nominal speeds are scaled to at most this (m/s), in (0, 0.2].

    Returns:
        ``f(dxi, x) -> dxi_safe`` for ``2xN`` velocities and ``2xN`` positions.
    """
    func = "create_single_integrator_barrier_certificate"
    g = gain(func, "barrier_gain", barrier_gain)
    r = distance(func, "safety_radius", safety_radius, CLASSIC_MIN_RADIUS)
    m = speed(func, "magnitude_limit", magnitude_limit, CLASSIC_MAX_SPEED)
    if not improved():
        return _rps_qp.si_certificate("classic", r, g, m, None, func)
    design = CertificateDesign(r, ClassK(g, "cubic"), _classic_si_limit(m), nominal_cap=m)
    return si_certificate(func, design)


def create_single_integrator_barrier_certificate_with_boundary(
    barrier_gain: float = 100,
    safety_radius: float = 0.17,
    magnitude_limit: float = 0.2,
    boundary_points: ArrayLike = np.array(ARENA),  # noqa: B008 - rps's signature
) -> Certificate:
    """Collision avoidance and a rectangular keep-in boundary for single integrators (classic).

    Args:
        barrier_gain: positive gain (boundary rows use 0.4 times it).
        safety_radius: distance kept between robots (m), at least 0.12; robots keep half
            of it from the boundary.
        magnitude_limit: nominal speeds are scaled to at most this (m/s), in (0, 0.2].
        boundary_points: ``[x_min, x_max, y_min, y_max]``.

    Returns:
        ``f(dxi, x) -> dxi_safe`` (``2xN``, ``2xN`` -> ``2xN``).
    """
    func = "create_single_integrator_barrier_certificate_with_boundary"
    g = gain(func, "barrier_gain", barrier_gain)
    r = distance(func, "safety_radius", safety_radius, CLASSIC_MIN_RADIUS)
    m = speed(func, "magnitude_limit", magnitude_limit, CLASSIC_MAX_SPEED)
    bounds = boundary(func, boundary_points, r / 2)
    if not improved():
        return _rps_qp.si_certificate("classic", r, g, m, np.array(bounds), func)
    design = CertificateDesign(
        r,
        ClassK(g, "cubic"),
        _classic_si_limit(m),
        boundary=bounds,
        boundary_gain=_boundary_gain(g),
        boundary_margin=r / 2,
        nominal_cap=m,
    )
    return si_certificate(func, design)


def create_single_integrator_barrier_certificate2(
    barrier_gain: float = 100,
    unsafe_barrier_gain: float = 1e6,
    safety_radius: float = 0.17,
    magnitude_limit: float = 0.2,
) -> Certificate:
    """Like :func:`create_single_integrator_barrier_certificate`, with the much larger
    ``unsafe_barrier_gain`` for pairs already closer than ``safety_radius`` (classic)."""
    func = "create_single_integrator_barrier_certificate2"
    g = gain(func, "barrier_gain", barrier_gain)
    gu = gain(func, "unsafe_barrier_gain", unsafe_barrier_gain)
    r = distance(func, "safety_radius", safety_radius, CLASSIC_MIN_RADIUS)
    m = speed(func, "magnitude_limit", magnitude_limit, CLASSIC_MAX_SPEED)
    design = CertificateDesign(r, TwoGainCubic(g, "cubic", gu), _classic_si_limit(m), nominal_cap=m)
    return si_certificate(func, design)


# ---------------------------------------------------------------- classic: unicycles


def _classic_unicycle(
    func: str,
    barrier_gain: object,
    safety_radius: object,
    projection_distance: object,
    magnitude_limit: object,
    boundary_points: object | None,
    unsafe_barrier_gain: object | None = None,
) -> Certificate:
    g = gain(func, "barrier_gain", barrier_gain)
    r = distance(func, "safety_radius", safety_radius, CLASSIC_MIN_RADIUS)
    l = distance(func, "projection_distance", projection_distance)
    m = speed(func, "magnitude_limit", magnitude_limit, CLASSIC_MAX_SPEED)
    d = r + l
    bounds = None if boundary_points is None else boundary(func, boundary_points, d / 2)
    if unsafe_barrier_gain is None and not improved():
        # classic rps builds its single-integrator certificate with the default speed 0.2
        si = _rps_qp.si_certificate(
            "classic", d, g, 0.2, None if bounds is None else np.array(bounds), func
        )
        return _rps_qp.unicycle_certificate("classic", si, l, func, obstacles_allowed=False)
    alpha = (
        ClassK(g, "cubic")
        if unsafe_barrier_gain is None
        else TwoGainCubic(g, "cubic", gain(func, "unsafe_barrier_gain", unsafe_barrier_gain))
    )
    # classic maps back with |w| capped at pi (create_si_to_uni_mapping's default)
    limits = unicycle_limits(CLASSIC_BASE_LENGTH, l, m / _OCTAGON, turn_limit=np.pi)
    design = CertificateDesign(
        d,
        alpha,
        limits,
        boundary=bounds,
        boundary_gain=_boundary_gain(g),
        boundary_margin=d / 2,
        nominal_cap=m,
    )
    return unicycle_certificate(func, design, l, obstacles_allowed=False)


def create_unicycle_barrier_certificate(
    barrier_gain: float = 100,
    safety_radius: float = 0.12,
    projection_distance: float = 0.05,
    magnitude_limit: float = 0.2,
) -> Certificate:
    """Collision avoidance for unicycles through points ahead of the axles (classic).

    The points ``projection_distance`` ahead keep ``safety_radius + projection_distance``
    apart; the wheels stay within their limits and ``|w| <= pi``.

    Returns:
        ``f(dxu, x) -> dxu_safe`` for ``2xN`` commands ``[v; w]`` and ``3xN`` poses.
    """
    return _classic_unicycle(
        "create_unicycle_barrier_certificate",
        barrier_gain,
        safety_radius,
        projection_distance,
        magnitude_limit,
        None,
    )


def create_unicycle_barrier_certificate_with_boundary(
    barrier_gain: float = 100,
    safety_radius: float = 0.12,
    projection_distance: float = 0.05,
    magnitude_limit: float = 0.2,
    boundary_points: ArrayLike = np.array(ARENA),  # noqa: B008 - rps's signature
) -> Certificate:
    """:func:`create_unicycle_barrier_certificate` plus the rectangular boundary (classic).

    Returns:
        ``f(dxu, x) -> dxu_safe`` (``2xN``, ``3xN`` -> ``2xN``).
    """
    return _classic_unicycle(
        "create_unicycle_barrier_certificate_with_boundary",
        barrier_gain,
        safety_radius,
        projection_distance,
        magnitude_limit,
        boundary_points,
    )


def create_unicycle_barrier_certificate2(
    barrier_gain: float = 500,
    unsafe_barrier_gain: float = 1e6,
    safety_radius: float = 0.12,
    projection_distance: float = 0.05,
    magnitude_limit: float = 0.2,
) -> Certificate:
    """:func:`create_unicycle_barrier_certificate` with ``unsafe_barrier_gain`` for pairs
    already too close (classic)."""
    return _classic_unicycle(
        "create_unicycle_barrier_certificate2",
        barrier_gain,
        safety_radius,
        projection_distance,
        magnitude_limit,
        None,
        unsafe_barrier_gain,
    )


# ---------------------------------------------------------------- 2.x names


def _gen2_si(
    func: str,
    safety_radius: object,
    barrier_gain: object,
    magnitude_limit: object,
    boundary_points: object | None,
    with_boundary: bool,
) -> Certificate:
    r = distance(func, "safety_radius", safety_radius)
    g = gain(func, "barrier_gain", barrier_gain)
    m = speed(func, "magnitude_limit", magnitude_limit)
    bounds = None
    if with_boundary:
        pts = SI_BOUNDARY_2X if boundary_points is None else boundary_points
        bounds = boundary(func, pts, r / 2)
    if not improved():
        return _rps_qp.si_certificate(
            "2.x", r, g, m, None if bounds is None else np.array(bounds), func
        )
    design = CertificateDesign(
        r,
        ClassK(g, "cubic"),
        SpeedLimit(m),
        boundary=bounds,
        boundary_gain=_boundary_gain(g),
        boundary_margin=r / 2,
    )
    return si_certificate(func, design)


def create_si_barrier_certificate(
    safety_radius: float = 0.15, barrier_gain: float = 100.0, magnitude_limit: float = 0.2
) -> Certificate:
    """Collision avoidance for single integrators, speeds within rps's octagon (2.x).

    Returns:
        ``f(dxi, x) -> dxi_safe`` for ``2xN`` velocities and positions (``x`` may be ``3xN``).
    """
    return _gen2_si(
        "create_si_barrier_certificate", safety_radius, barrier_gain, magnitude_limit, None, False
    )


def create_si_barrier_certificate_with_boundary(
    safety_radius: float = 0.15,
    barrier_gain: float = 100.0,
    magnitude_limit: float = 0.2,
    boundary_points: ArrayLike | None = None,
) -> Certificate:
    """:func:`create_si_barrier_certificate` plus a rectangular boundary (2.x; the default
    boundary is rps 2.x's ``[-1.7, 1.7, -1.1, 1.1]``)."""
    return _gen2_si(
        "create_si_barrier_certificate_with_boundary",
        safety_radius,
        barrier_gain,
        magnitude_limit,
        boundary_points,
        True,
    )


def _gen2_unicycle(
    func: str,
    safety_radius: object,
    barrier_gain: object,
    projection_distance: object,
    velocity_magnitude_limit: object,
    boundary_points: object | None,
    with_boundary: bool,
) -> Certificate:
    r = distance(func, "safety_radius", safety_radius)
    g = gain(func, "barrier_gain", barrier_gain)
    l = distance(func, "projection_distance", projection_distance)
    m = speed(func, "velocity_magnitude_limit", velocity_magnitude_limit)
    d = r + 2 * l
    bounds = None
    if with_boundary:
        bounds = boundary(func, ARENA if boundary_points is None else boundary_points, d / 2)
    if not improved():
        si = _rps_qp.si_certificate(
            "2.x", d, g, m, None if bounds is None else np.array(bounds), func
        )
        return _rps_qp.unicycle_certificate("2.x", si, l, func, obstacles_allowed=with_boundary)
    design = CertificateDesign(
        d,
        ClassK(g, "cubic"),
        unicycle_limits(GEN2_BASE_LENGTH, l, m),
        boundary=bounds,
        boundary_gain=_boundary_gain(g),
        boundary_margin=d / 2,
        obstacle_gain=ClassK(g, "cubic") if with_boundary else None,
    )
    return unicycle_certificate(func, design, l, obstacles_allowed=with_boundary)


def create_uni_barrier_certificate(
    barrier_gain: float = 100.0,
    safety_radius: float = 0.15,
    projection_distance: float = 0.05,
    velocity_magnitude_limit: float = 0.2,
) -> Certificate:
    """Collision avoidance for unicycles (2.x): points ``projection_distance`` ahead keep
    ``safety_radius + 2 projection_distance`` apart, move within rps's speed octagon,
    and the wheels stay within their limits.

    Returns:
        ``f(dxu, x) -> dxu_safe`` for ``2xN`` commands and ``3xN`` poses.
    """
    return _gen2_unicycle(
        "create_uni_barrier_certificate",
        safety_radius,
        barrier_gain,
        projection_distance,
        velocity_magnitude_limit,
        None,
        False,
    )


def create_uni_barrier_certificate_with_boundary(
    safety_radius: float = 0.12,
    barrier_gain: float = 150.0,
    projection_distance: float = 0.03,
    velocity_magnitude_limit: float = 0.2,
    boundary_points: ArrayLike | None = None,
) -> Certificate:
    """:func:`create_uni_barrier_certificate` plus the arena boundary and obstacles (2.x).

    Returns:
        ``f(dxu, x, obstacles=None) -> dxu_safe``; ``obstacles`` are ``2xM`` points that
        the controlled points stay ``safety_radius + 2 projection_distance`` away from.
    """
    return _gen2_unicycle(
        "create_uni_barrier_certificate_with_boundary",
        safety_radius,
        barrier_gain,
        projection_distance,
        velocity_magnitude_limit,
        boundary_points,
        True,
    )
