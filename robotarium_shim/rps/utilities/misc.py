"""Pose generation, arrival checks and plot sizing helpers (``rps.utilities.misc``).

Names from the classic (PyPI) ``rps``: :func:`generate_initial_conditions`,
:func:`at_pose`, :func:`at_position`, :func:`determine_marker_size`,
:func:`determine_font_size`.  Added by the 2.x ``rps``:
:func:`generate_initial_poses`, :func:`generate_random_poses`,
:func:`generate_random_positions`, :func:`create_at_pose`,
:func:`create_at_position`, :func:`rotation_matrix`, :func:`unique_filename`.

Randomness comes from the same global generators that rps uses (numpy's
legacy ``np.random`` functions, and Python's :mod:`random` for
:func:`generate_initial_poses`), drawn in the same order, so a script that
seeds them gets the same poses as with rps.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from datetime import datetime
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robotarium_shim.rps.utilities._checks import (
    FloatArray,
    as_int,
    as_matrix,
    as_real,
    describe,
    same_columns,
)

__all__ = [
    "np",
    "plt",  # noqa: F822 - module __getattr__
    "generate_initial_conditions",
    "generate_initial_poses",
    "generate_random_poses",
    "generate_random_positions",
    "at_pose",
    "at_position",
    "create_at_pose",
    "create_at_position",
    "determine_marker_size",
    "determine_font_size",
    "rotation_matrix",
    "unique_filename",
]

#: Number of candidate points tried by the rejection samplers (as in rps 2.x).
RANDOM_POSE_ATTEMPTS = 10000

Convention = Literal["auto", "classic", "2.x"]


# --------------------------------------------------------------------------- poses


def generate_initial_conditions(
    N: int, spacing: float = 0.3, width: float = 3, height: float = 1.8
) -> FloatArray:
    """Draw ``N`` random poses on a grid of pitch ``spacing`` (classic rps).

    The grid has ``floor(width/spacing)`` columns and ``floor(height/spacing)``
    rows anchored at ``(-width/2, -height/2)``; distinct grid cells are drawn
    without replacement with ``np.random.choice`` and headings uniformly from
    ``[-pi, pi)`` with ``np.random.rand``, consuming the global numpy
    generator exactly as rps does.  Any two poses are at least ``spacing``
    apart.

    Args:
        N: number of robots (positive).
        spacing: positive grid pitch (m).
        width: positive width of the area (m).
        height: positive height of the area (m).

    Returns:
        ``3xN`` array of poses ``[x; y; theta]``.

    Raises:
        ValueError: if the grid has fewer than ``N + 1`` cells (the rps rule).
    """
    func = "generate_initial_conditions"
    count = as_int(func, "N", N, minimum=1)
    pitch = as_real(func, "spacing", spacing, positive=True, allow_inf=False)
    area_w = as_real(func, "width", width, positive=True, allow_inf=False)
    area_h = as_real(func, "height", height, positive=True, allow_inf=False)

    columns = int(np.floor(area_w / pitch))
    rows = int(np.floor(area_h / pitch))
    if columns == 0 or rows == 0:
        raise ValueError(
            f"{func}: spacing={pitch!r} leaves no grid cell in a {area_w!r} x {area_h!r} area"
        )
    if columns * rows <= count:
        raise ValueError(
            f"{func}: cannot place N={count} robots {pitch!r} m apart in a "
            f"{area_w!r} x {area_h!r} area (the grid has {columns * rows} cells; "
            f"more than N are required)"
        )

    # rps numbers the cells 1..columns*rows and splits the number with divmod.
    cells = np.random.choice(columns * rows, count, replace=False) + 1  # noqa: NPY002
    headings = np.random.rand(count)  # noqa: NPY002
    column_index, row_index = np.divmod(cells, rows)
    poses = np.empty((3, count), dtype=np.float64)
    poses[0] = column_index * pitch - area_w / 2
    poses[1] = row_index * pitch - area_h / 2
    poses[2] = headings * 2 * np.pi - np.pi
    return poses


def generate_initial_poses(N: int, width: float = 3.0, height: float = 1.0) -> FloatArray:
    """Pick ``N`` of the 22 charger poses where rps 2.x robots enter the arena.

    The charger slots are at 11 evenly spaced ``x`` in ``[-width/2, width/2]``
    on the two lines ``y = -height/2`` (facing ``+pi/2``) and ``y = height/2``
    (facing ``-pi/2``).  Slots are drawn without replacement with
    ``random.sample`` from Python's global generator, over the same slot order
    as rps 2.x (by ``x``, bottom slot first), so seeding :mod:`random` gives
    the rps 2.x result.

    Args:
        N: number of robots, ``0 <= N <= 22``.
        width: width spanned by the chargers (m).
        height: distance between the two charger lines (m).

    Returns:
        ``3xN`` array of poses ``[x; y; theta]``.
    """
    func = "generate_initial_poses"
    count = as_int(func, "N", N, minimum=0)
    span_w = as_real(func, "width", width, nonnegative=True, allow_inf=False)
    span_h = as_real(func, "height", height, nonnegative=True, allow_inf=False)
    xs = np.linspace(-span_w / 2, span_w / 2, 11)
    slots = [
        (float(x), y, np.pi / 2 if y < 0 else -np.pi / 2)
        for x in xs
        for y in (-span_h / 2, span_h / 2)
    ]
    if count > len(slots):
        raise ValueError(f"{func}: argument 'N' must be at most {len(slots)}, got {count!r}")
    chosen = random.sample(slots, count)
    poses = np.zeros((3, count), dtype=np.float64)
    if count:
        poses[:, :] = np.array(chosen, dtype=np.float64).T
    return poses


def _spaced_points(
    func: str, N: Any, spacing: Any, width: Any, height: Any, what: str
) -> tuple[int, FloatArray]:
    """Rejection-sample ``N`` points at least ``spacing`` apart (rps 2.x algorithm).

    Each attempt draws ``x`` then ``y`` with ``np.random.rand``; the loop stops
    as soon as ``N`` points are accepted.
    """
    count = as_int(func, "N", N, minimum=1)
    gap = as_real(func, "spacing", spacing, positive=True, allow_inf=False)
    area_w = as_real(func, "width", width, positive=True, allow_inf=False)
    area_h = as_real(func, "height", height, positive=True, allow_inf=False)
    capacity = int(np.floor((area_w * area_h) / (gap**2)))
    if count > capacity:
        raise ValueError(
            f"{func}: cannot fit N={count} {what} {gap!r} m apart in a {area_w!r} x "
            f"{area_h!r} area (at most about {capacity})"
        )
    accepted = np.empty((count, 2), dtype=np.float64)
    found = 0
    for _ in range(RANDOM_POSE_ATTEMPTS):
        if found == count:
            break
        x = (np.random.rand() - 0.5) * area_w  # noqa: NPY002
        y = (np.random.rand() - 0.5) * area_h  # noqa: NPY002
        candidate = np.array([x, y])
        if found == 0 or np.all(np.linalg.norm(accepted[:found] - candidate, axis=1) >= gap):
            accepted[found] = candidate
            found += 1
    if found < count:
        raise ValueError(
            f"{func}: placed only {found} of N={count} {what} {gap!r} m apart after "
            f"{RANDOM_POSE_ATTEMPTS} attempts; reduce N or spacing"
        )
    return count, accepted.T.copy()


def generate_random_poses(
    N: int, spacing: float = 0.5, width: float = 3.0, height: float = 1.8
) -> FloatArray:
    """Draw ``N`` random poses at least ``spacing`` apart (rps 2.x).

    Positions are uniform in the ``width x height`` rectangle centred at the
    origin (rejection sampling, at most :data:`RANDOM_POSE_ATTEMPTS`
    candidates); headings are then drawn uniformly from ``[-pi, pi)``.  The
    global numpy generator is consumed exactly as in rps 2.x.

    Args:
        N: number of robots (positive).
        spacing: positive minimum distance between positions (m).
        width: positive width of the rectangle (m).
        height: positive height of the rectangle (m).

    Returns:
        ``3xN`` array of poses ``[x; y; theta]``.

    Raises:
        ValueError: if ``N > floor(width*height/spacing**2)`` or sampling fails.
    """
    count, positions = _spaced_points("generate_random_poses", N, spacing, width, height, "poses")
    poses = np.empty((3, count), dtype=np.float64)
    poses[:2] = positions
    poses[2] = np.random.rand(count) * 2 * np.pi - np.pi  # noqa: NPY002
    return poses


def generate_random_positions(
    N: int, spacing: float = 0.5, width: float = 3.0, height: float = 1.8
) -> FloatArray:
    """Draw ``N`` random positions at least ``spacing`` apart (rps 2.x).

    Same sampler as :func:`generate_random_poses`, without headings.

    Returns:
        ``2xN`` array of positions ``[x; y]``.
    """
    return _spaced_points("generate_random_positions", N, spacing, width, height, "positions")[1]


# ------------------------------------------------------------------ arrival checks


def _pose_errors(func: str, states: ArrayLike, poses: ArrayLike) -> tuple[FloatArray, FloatArray]:
    current = as_matrix(func, "states", states, rows=3, meaning="3xN [x; y; theta]")
    goal = as_matrix(func, "poses", poses, rows=3, meaning="3xN [x; y; theta]")
    same_columns(func, ("states", current), ("poses", goal))
    turn = current[2] - goal[2]
    rotation = np.abs(np.arctan2(np.sin(turn), np.cos(turn)))
    distance = np.linalg.norm(current[:2] - goal[:2], 2, 0)
    return distance, rotation


def _position_errors(
    func: str, current: FloatArray, points: ArrayLike, points_name: str
) -> FloatArray:
    goal = as_matrix(func, points_name, points, rows=2, meaning="2xN [x; y]")
    same_columns(func, ("states", current), (points_name, goal))
    return np.linalg.norm(current[:2] - goal, 2, 0)


def at_pose(
    states: ArrayLike,
    poses: ArrayLike,
    position_error: float = 0.05,
    rotation_error: float = 0.2,
) -> tuple[NDArray[np.intp]]:
    """Find the robots within ``position_error`` and ``rotation_error`` of their poses.

    Args:
        states: ``3xN`` current poses.
        poses: ``3xN`` goal poses.
        position_error: distance tolerance (m), inclusive.
        rotation_error: heading tolerance (rad, wrapped), inclusive.

    Returns:
        The ``np.nonzero`` tuple ``(indices,)`` of the robots that are there,
        as classic rps returns it (``np.size`` of it counts them).
    """
    func = "at_pose"
    tol_p = as_real(func, "position_error", position_error)
    tol_r = as_real(func, "rotation_error", rotation_error)
    distance, rotation = _pose_errors(func, states, poses)
    return np.nonzero((rotation <= tol_r) & (distance <= tol_p))


def at_position(
    states: ArrayLike, points: ArrayLike, position_error: float = 0.02
) -> tuple[NDArray[np.intp]]:
    """Find the robots within ``position_error`` of their goal points.

    Args:
        states: ``3xN`` current poses.
        points: ``2xN`` goal positions.
        position_error: distance tolerance (m), inclusive.

    Returns:
        The ``np.nonzero`` tuple ``(indices,)`` of the robots that are there.
    """
    func = "at_position"
    tol_p = as_real(func, "position_error", position_error)
    current = as_matrix(func, "states", states, rows=3, meaning="3xN [x; y; theta]")
    return np.nonzero(_position_errors(func, current, points, "points") <= tol_p)


def create_at_pose(
    position_error: float = 0.05, rotation_error: float = 0.2
) -> Callable[[ArrayLike, ArrayLike], tuple[bool, NDArray[np.bool_]]]:
    """Build an arrival check on poses (rps 2.x).

    Args:
        position_error: distance tolerance (m), inclusive.
        rotation_error: heading tolerance (rad, wrapped), inclusive.

    Returns:
        ``check(states, poses) -> (all_there, mask)`` for ``3xN`` arrays, where
        ``mask`` is a length-``N`` boolean array and ``all_there`` a ``bool``.
    """
    func = "create_at_pose"
    tol_p = as_real(func, "position_error", position_error)
    tol_r = as_real(func, "rotation_error", rotation_error)

    def check_at_pose(states: ArrayLike, poses: ArrayLike) -> tuple[bool, NDArray[np.bool_]]:
        """Return ``(all robots there, per-robot mask)`` for ``3xN`` states and goals."""
        distance, rotation = _pose_errors("check_at_pose", states, poses)
        mask = (distance <= tol_p) & (rotation <= tol_r)
        return bool(np.all(mask)), mask

    return check_at_pose


def create_at_position(
    position_error: float = 0.05,
) -> Callable[[ArrayLike, ArrayLike], tuple[bool, NDArray[np.bool_]]]:
    """Build an arrival check on positions (rps 2.x).

    Args:
        position_error: distance tolerance (m), inclusive.

    Returns:
        ``check(states, positions) -> (all_there, mask)`` where ``states`` has
        at least two rows (``x``, ``y`` first) and ``positions`` is ``2xN``.
    """
    tol_p = as_real("create_at_position", "position_error", position_error)

    def check_at_position(
        states: ArrayLike, positions: ArrayLike
    ) -> tuple[bool, NDArray[np.bool_]]:
        """Return ``(all robots there, per-robot mask)`` for states and ``2xN`` goals."""
        name = "check_at_position"
        current = as_matrix(name, "states", states, min_rows=2, meaning="[x; y; ...] by N")
        distance = _position_errors(name, current, positions, "positions")
        mask = distance <= tol_p
        return bool(np.all(mask)), mask

    return check_at_position


# ------------------------------------------------------------------- plot sizing


def _classic_view(robotarium_instance: Any) -> tuple[Any, list[float]] | None:
    """Return ``(axes, [x, y, width, height])`` for a classic-style instance."""
    axes = getattr(robotarium_instance, "axes", None)
    bounds = getattr(robotarium_instance, "boundaries", None)
    if axes is None or bounds is None or not hasattr(axes, "transData"):
        return None
    return axes, [float(b) for b in bounds]


def _new_view(robotarium_instance: Any) -> tuple[Any, Any, list[float]] | None:
    """Return ``(figure, axes, [x_min, x_max, y_min, y_max])`` for a 2.x-style instance."""
    figure = getattr(robotarium_instance, "_fig", None)
    axes = getattr(robotarium_instance, "_axes_handle", None)
    bounds = getattr(robotarium_instance, "BOUNDARIES", None)
    if figure is None or bounds is None:
        return None
    return figure, axes, [float(b) for b in bounds]


def _view_error(func: str, robotarium_instance: Any) -> TypeError:
    return TypeError(
        f"{func}: argument 'robotarium_instance' must provide matplotlib '.axes' and "
        f"'.boundaries' ([x, y, width, height], classic rps) or '._fig', '._axes_handle' "
        f"and '.BOUNDARIES' ([x_min, x_max, y_min, y_max], rps 2.x); got "
        f"{describe(robotarium_instance)}"
    )


def _pick_convention(
    func: str, robotarium_instance: Any, convention: Convention
) -> tuple[str, Any]:
    if convention not in ("auto", "classic", "2.x"):
        raise ValueError(
            f"{func}: argument 'convention' must be 'auto', 'classic' or '2.x', got {convention!r}"
        )
    classic = _classic_view(robotarium_instance)
    new = _new_view(robotarium_instance)
    if convention in ("auto", "classic") and classic is not None:
        return "classic", classic
    if convention in ("auto", "2.x") and new is not None:
        return "2.x", new
    if convention == "classic" and new is not None and new[1] is not None:
        b = new[2]
        return "classic", (new[1], [b[0], b[2], b[1] - b[0], b[3] - b[2]])
    if convention == "2.x" and classic is not None:
        axes, b = classic
        return "2.x", (axes.figure, axes, [b[0], b[0] + b[2], b[1], b[1] + b[3]])
    raise _view_error(func, robotarium_instance)


def determine_marker_size(robotarium_instance: Any, marker_size_meters: float) -> float:
    """Return a scatter marker area (``s=``) for a marker ``marker_size_meters`` wide.

    Uses the classic rps rule: the display ``x`` coordinate of the data point
    ``(width, height)`` of the arena, times ``marker_size_meters / width``,
    squared.  Works with a classic-style instance (``.axes``,
    ``.boundaries = [x, y, width, height]``) or a 2.x-style one
    (``._axes_handle``, ``.BOUNDARIES = [x_min, x_max, y_min, y_max]``); rps
    2.x itself has no such function.

    Args:
        robotarium_instance: object holding the matplotlib axes and arena bounds.
        marker_size_meters: non-negative marker width in metres.

    Returns:
        The marker area in points squared (as a float).
    """
    func = "determine_marker_size"
    size = as_real(func, "marker_size_meters", marker_size_meters, nonnegative=True)
    _, (axes, bounds) = _pick_convention(func, robotarium_instance, "classic")
    corner = axes.transData.transform(np.array([[bounds[2], bounds[3]]], dtype=np.float64))
    return float((corner[0, 0] * (size / bounds[2])) ** 2.0)


def determine_font_size(
    robotarium_instance: Any, font_height_meters: float, *, convention: Convention = "auto"
) -> float:
    """Return a font size matching a text height of ``font_height_meters``.

    Two rules exist:

    * classic rps (instance with ``.axes`` and ``.boundaries``): the axes
      height in pixels divided by ``boundaries[2]`` (the arena *width*, as rps
      does), times ``font_height_meters``;
    * rps 2.x (instance with ``._fig`` and ``.BOUNDARIES``): the figure height
      in pixels (after drawing the canvas) times ``font_height_meters`` over
      the arena height.

    ``convention="auto"`` uses the classic rule when the instance provides the
    classic attributes and the 2.x rule otherwise; ``"classic"`` or ``"2.x"``
    forces one.

    Args:
        robotarium_instance: object holding the matplotlib figure/axes and bounds.
        font_height_meters: non-negative text height in metres.
        convention: ``"auto"``, ``"classic"`` or ``"2.x"`` (keyword only).

    Returns:
        The font size (as a float).
    """
    func = "determine_font_size"
    height = as_real(func, "font_height_meters", font_height_meters, nonnegative=True)
    kind, view = _pick_convention(func, robotarium_instance, convention)
    if kind == "classic":
        axes, bounds = view
        bottom, top = axes.get_window_extent().get_points()[:, 1]
        return float((top - bottom) / bounds[2] * height)
    figure, _, bounds = view
    figure.canvas.draw()
    figure_height_px = figure.get_size_inches()[1] * figure.dpi
    return float(figure_height_px * (height / (bounds[3] - bounds[2])))


# ---------------------------------------------------------------------- odds and ends


def rotation_matrix(theta: ArrayLike) -> FloatArray:
    """Return planar rotations embedded in 3x3 matrices, stacked as ``3x3xN`` (rps 2.x).

    Args:
        theta: an angle or array of angles (rad); flattened to length ``N``.

    Returns:
        ``R`` with ``R[:, :, k] = [[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]]``.
    """
    try:
        angles = np.atleast_1d(np.asarray(theta, dtype=np.float64)).ravel()
    except (TypeError, ValueError):
        raise TypeError(
            f"rotation_matrix: argument 'theta' must be numeric, got {describe(theta)}"
        ) from None
    cos_t = np.cos(angles)
    sin_t = np.sin(angles)
    rotations = np.zeros((3, 3, angles.size), dtype=np.float64)
    rotations[0, 0] = cos_t
    rotations[0, 1] = -sin_t
    rotations[1, 0] = sin_t
    rotations[1, 1] = cos_t
    rotations[2, 2] = 1.0
    return rotations


def unique_filename(file_name: str) -> str:
    """Return ``file_name`` with a ``_YYYY_MM_DD_HH_MM_SS`` timestamp and ``.npy`` (rps 2.x)."""
    if not isinstance(file_name, str):
        raise TypeError(
            f"unique_filename: argument 'file_name' must be a string, got {describe(file_name)}"
        )
    return f"{file_name}_{datetime.now().strftime('%Y_%m_%d_%H_%M_%S')}.npy"


def __getattr__(name: str) -> Any:
    """``plt``: classic rps's ``misc`` imports ``matplotlib.pyplot as plt``, and scripts rely on
    it arriving through ``from rps.utilities.misc import *``; pyplot is imported on first use."""
    if name == "plt":
        import matplotlib.pyplot as plt

        return plt
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
