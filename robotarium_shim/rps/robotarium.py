"""``Robotarium``: the rps front end, both generations, over hetcov's backends.

The constructor, ``get_poses`` / ``set_velocities`` / ``step`` and their call-order
rules, command handling, error checks, real-time pacing, figure and end-of-run
report follow the Robotarium's own simulator, so a script written for rps runs here
unchanged.  Which rps is imitated is the *generation* (:mod:`robotarium_shim.rps.generations`),
and ``Robotarium(...)`` returns an object of that generation's class (both are named
``Robotarium``, as in rps, and both are subclasses of this one):

* ``classic`` (PyPI ``robotarium-python-simulator``, ``rps/robotarium.py`` and
  ``rps/robotarium_abc.py``): robots start at their initial conditions; ``get_poses()``
  returns the live pose array, which ``step()`` updates in place; ``set_velocities``
  clips ``v`` and ``w`` to the GRITSbot's limits (in the caller's array, as rps does);
  errors are counted per robot and per pair into one dict shared by every classic
  object of the run; ``call_at_scripts_end()`` prints the report.  It has classic's
  attribute names and no others (no ``debug``, no upper-case constants, no sensors).
* ``2.x`` (GitHub rps, ``rps/robotarium.py`` and ``rps/robotarium_abc.py``): robots start
  on their chargers and are driven to their initial conditions (unless
  ``skip_initialization``); ``set_velocities`` stores the columns as given and ``step``
  saturates the wheels; errors are counted per step into the object's own dict;
  ``debug()`` prints the report; the upper-case constants are class attributes; the
  sensor getters.  It has 2.x's attribute names and no classic ones.

Under ``--improved`` (:mod:`robotarium_shim.rps.parity`) each object counts its own
errors and has both generations' names: ``call_at_scripts_end()`` and ``debug()`` both
print its generation's report, and the sensor getters work on classic objects too.

``generation="auto"`` (default) picks 2.x when a 2.x-only keyword is given, otherwise
the process default (classic, or what ``hetcov robotarium run`` detected).  hetcov's own
extras, names neither rps has: ``.generation``, ``.spec``, ``.backend``, ``.errors``,
``.iterations``, ``.initial_poses``, ``.report()``.

The ``backend`` chooses what moves: ``"sim"`` (default, the local simulator), a
:class:`~robotarium_shim.backends.base.Backend` instance, a name registered with
:func:`~robotarium_shim.backends.registry.register_backend`, or ``"rps"``: the real
rps ``Robotarium`` built with the same arguments, every call and attribute delegated
to it (what runs on the Robotarium itself, see :mod:`robotarium_shim.rps.real_rps`).
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robotarium_shim.backends.base import Backend
from robotarium_shim.backends.registry import create_backend
from robotarium_shim.backends.sim import SimBackend
from robotarium_shim.rps import defaults, sensors
from robotarium_shim.rps.generations import (
    CLASSIC,
    GEN2,
    GEN2_KEYWORDS,
    GenerationSpec,
    resolve_generation,
)
from robotarium_shim.rps.reports import classic_report, gen2_report
from robotarium_shim.rps.sensors import (
    CENTER_OFFSET,
    DISTANCE_SENSOR_RANGE,
    DISTANCE_SENSORS_ORIENTATION,
    ENCODER_COUNTS_PER_REVOLUTION,
    MOTOR_GEAR_RATIO,
    NOISE_CONSTANTS,
    Gen2Sensors,
    check_obstacles,
)
from robotarium_shim.rps.validation import (
    add_errors,
    error_counts,
    saturate_wheels,
    step_errors,
    wheel_speeds,
)

Array = NDArray[np.float64]

#: Classic rps's positional order of the constructor's arguments.
POSITIONAL = ("number_of_robots", "show_figure", "sim_in_real_time", "initial_conditions")
#: Constructor arguments that only the shim has (never passed to a real rps).
SHIM_ONLY = ("generation", "backend", "backend_options")

#: Give up driving to the initial conditions (2.x) after this many steps (~16 min).
MAX_INITIALIZATION_STEPS = 30000


class CallOrderError(RuntimeError, AssertionError):
    """``get_poses``/``step`` were called out of the order the Robotarium requires.

    Also an :class:`AssertionError`, which is what rps raises.
    """


class Robotarium:
    """A Robotarium object as in rps, classic or 2.x (see the module docstring).

    Args:
        number_of_robots: how many robots (0..50).
        show_figure: draw the arena and robots in a matplotlib window (default: True for
            classic, False for 2.x, as in rps).
        sim_in_real_time: pace ``step()`` at 0.033 s of wall-clock time (classic paces
            only while drawing the figure, 2.x always, as in rps).
        initial_conditions: ``3xN`` initial poses (empty: random, as rps draws them).
        use_distance_sensors: 2.x: simulate the seven distance sensors.
        obstacles: 2.x: ``Mx2x2`` line segments the distance sensors see (and the figure draws).
        skip_initialization: 2.x: start at the initial conditions instead of the chargers.
        show_arena_boundaries, show_robot_patches, show_distance_endpoints,
        show_distance_rays, show_obstacles: 2.x figure switches.
        generation: ``"auto"`` (default), ``"classic"`` or ``"2.x"``.
        backend: ``"sim"`` (default), ``"rps"``, a registered backend name or a
            :class:`Backend` instance.
        backend_options: keyword arguments for a named backend's factory.
        arena: hetcov only (not in rps): ``(x_min, x_max, y_min, y_max)`` of an arena other
            than the Robotarium's, for teams it does not hold (the ``swarm`` scenarios); the
            boundary check and the figure use it and the 50-robot limit is lifted.

    Raises:
        TypeError: an argument of the wrong kind.
        ValueError: an argument of the right kind with an unusable value.
    """

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        backend = kwargs.get("backend")
        if backend is None:
            backend = defaults.current().backend
        if isinstance(backend, str) and backend == "rps":
            from robotarium_shim.rps.real_rps import RealRobotarium

            return RealRobotarium(**_rps_keywords(args, kwargs))
        if cls is Robotarium or cls in _CONCRETE:
            given = [k for k in GEN2_KEYWORDS if kwargs.get(k) is not None]
            requested = kwargs.get("generation", "auto")
            if isinstance(requested, str):
                try:
                    spec = resolve_generation(requested, given, defaults.current().generation)
                except ValueError:
                    spec = None  # __init__ raises the error
                if spec is not None:
                    cls = _class_of(spec.name, defaults.current().improved)
        return super().__new__(cls)

    def __init__(
        self,
        number_of_robots: int = -1,
        show_figure: bool | None = None,
        sim_in_real_time: bool = True,
        initial_conditions: ArrayLike = np.array([]),  # noqa: B008 - rps's signature
        *,
        use_distance_sensors: bool | None = None,
        obstacles: ArrayLike | None = None,
        skip_initialization: bool | None = None,
        show_arena_boundaries: bool | None = None,
        show_robot_patches: bool | None = None,
        show_distance_endpoints: bool | None = None,
        show_distance_rays: bool | None = None,
        show_obstacles: bool | None = None,
        generation: str = "auto",
        backend: str | Backend | None = None,
        backend_options: Mapping[str, Any] | None = None,
        arena: tuple[float, float, float, float] | None = None,
    ) -> None:
        given2 = {
            "use_distance_sensors": use_distance_sensors,
            "obstacles": obstacles,
            "skip_initialization": skip_initialization,
            "show_arena_boundaries": show_arena_boundaries,
            "show_robot_patches": show_robot_patches,
            "show_distance_endpoints": show_distance_endpoints,
            "show_distance_rays": show_distance_rays,
            "show_obstacles": show_obstacles,
        }
        for name, value in given2.items():
            if name != "obstacles":
                _check_optional_bool(name, value)
        _check_optional_bool("show_figure", show_figure)
        _check_bool("sim_in_real_time", sim_in_real_time)
        if not isinstance(generation, str):
            raise TypeError(f"generation must be 'auto', 'classic' or '2.x', got {generation!r}")
        run = defaults.current()
        spec = resolve_generation(
            generation, [k for k, v in given2.items() if v is not None], run.generation
        )
        if arena is not None:
            spec = _with_arena(spec, arena)
        n = _check_count(number_of_robots, spec)
        target = _check_initial_conditions(initial_conditions, n)
        self.spec: GenerationSpec = spec
        self.generation: str = spec.name
        self.number_of_robots = n
        gen2 = spec.name == "2.x"

        if show_figure is None:
            show_figure = not gen2
        self.show_figure = bool(show_figure) and not run.force_no_figure
        self._hc_real_time = bool(sim_in_real_time) and not run.force_no_real_time
        self._hc_distance_sensors = bool(use_distance_sensors)
        self._hc_skip = bool(skip_initialization)
        segments = check_obstacles(obstacles)
        self._hc_obstacles = None if obstacles is None else segments
        self._hc_switches = {
            k: v for k, v in given2.items() if k.startswith("show_") and v is not None
        }

        start, target = self._starting_poses(target, initial_conditions)
        self.initial_poses: Array = target
        self.backend = self._make_backend(backend, backend_options, start, run)
        if self.backend.number_of_robots != n:
            raise ValueError(
                f"backend drives {self.backend.number_of_robots} robots, number_of_robots is {n}"
            )
        if isinstance(self.backend, SimBackend):
            self.backend.rps_order = spec.name
        self._hc_unicycle = np.array([k == "unicycle" for k in self.backend.kinds()], dtype=bool)
        script = run.classic_errors is not None and not run.improved  # a parity script run
        self._hc_shared = run.classic_errors if script and not gen2 else None
        self._hc_live = script and not gen2 and isinstance(self.backend, SimBackend)
        self._hc_commands = np.zeros((2, n))
        self._hc_poses = self._initial_pose_array(start, initial_conditions)
        self._errors: dict = {}
        self._hc_iterations = 0
        self._called_step_already = True
        self._checked_poses_already = False
        self._hc_render_time = time.perf_counter()
        self._hc_initializing = False
        self._hc_sensors = Gen2Sensors(
            spec, n, segments, self._hc_distance_sensors, noisy=gen2 and not run.improved
        )
        self._figure = None
        self._hc_axes = None
        self._rps_attributes()
        if self.show_figure:
            self._open_figure(segments)
        self._hc_render_time = time.perf_counter()  # rps: after the figure is made
        if gen2 and not self._hc_skip:
            from robotarium_shim.rps.initialization import drive_to_initial_conditions

            self._hc_initializing = True
            try:
                drive_to_initial_conditions(self, target, MAX_INITIALIZATION_STEPS)
            finally:
                self._hc_initializing = False

    # ------------------------------------------------------------ construction

    def _starting_poses(self, target: Array | None, given: object) -> tuple[Array, Array]:
        """Where the robots start and where the script wants them (``initial_conditions``)."""
        from robotarium_shim.rps.utilities import misc

        n = self.number_of_robots
        if n == 0:
            empty = np.zeros((3, 0))
            return empty, empty.copy()
        if self.generation == "classic":
            if target is None:
                target = misc.generate_initial_conditions(n, spacing=0.2, width=2.5, height=1.5)
            return target.copy(), target
        x0, x1, y0, y1 = self.spec.bounds
        d = self.spec.robot_diameter
        chargers = None
        if not self._hc_skip or n <= 22:
            # rps 2.x draws the charger slots (Python's random) even when it skips driving
            chargers = misc.generate_initial_poses(n, width=x1 - x0 - d, height=y1 - y0 - d)
        if target is None:
            target = misc.generate_random_poses(n, spacing=0.5, width=2.75, height=1.75)
        if self._hc_skip or chargers is None:
            return target.copy(), target
        return chargers, target

    def _initial_pose_array(self, start: Array, given: object) -> Array:
        """The pose array the object keeps: classic rps keeps the caller's own
        ``initial_conditions`` array (and moves it in place), when it is a float ``3xN``."""
        if (
            self._hc_live
            and isinstance(given, np.ndarray)
            and given.dtype == np.float64
            and given.shape == start.shape
            and given.size > 0
        ):
            return given
        return self.backend.poses()

    def _make_backend(
        self,
        backend: str | Backend | None,
        options: Mapping[str, Any] | None,
        start: Array,
        run: defaults.RobotariumDefaults,
    ) -> Backend:
        if isinstance(backend, Backend):
            if options:
                raise ValueError("backend_options only apply to a backend given by name")
            return backend
        if backend is None:
            backend, options = (
                run.backend,
                (options if options is not None else run.backend_options),
            )
        if not isinstance(backend, str):
            raise TypeError(
                f"backend must be a backend name or a Backend instance, got {backend!r}"
            )
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"backend_options must be a mapping, got {options!r}")
        return create_backend(backend, start, self.spec.time_step, **dict(options or {}))

    def _rps_attributes(self) -> None:
        """The data attributes of this generation's rps object (see the subclasses)."""

    def _open_figure(self, segments: Array) -> None:
        from robotarium_shim.rps.arena_figure import ArenaFigure, FigureOptions

        sw = self._hc_switches
        if self.generation == "2.x":
            options = FigureOptions(
                arena_boundaries=sw.get("show_arena_boundaries", True),
                robot_patches=sw.get("show_robot_patches", True),
                distance_endpoints=self._hc_distance_sensors
                and sw.get("show_distance_endpoints", True),
                distance_rays=self._hc_distance_sensors and sw.get("show_distance_rays", False),
                obstacles=sw.get("show_obstacles", True),
            )
        else:
            options = FigureOptions()
        self._figure = ArenaFigure(
            self.spec.bounds, self.spec.robot_diameter / 2, self._hc_poses, options, segments
        )
        self._hc_axes = self._figure.axes
        self._figure_attributes(self._figure.figure, self._figure.axes)

    def _figure_attributes(self, figure: Any, axes: Any) -> None:
        """Expose the figure under this generation's names (see the subclasses)."""

    # ------------------------------------------------------------------ rps API

    def get_poses(self) -> Array:
        """``3xN`` poses ``[x; y; theta]``, once per ``step()``.

        classic (parity): the live array, which ``step()`` moves in place (as rps's);
        otherwise a copy.
        """
        if self._checked_poses_already:
            raise CallOrderError(self._hc_messages[0])
        self._called_step_already = False
        self._checked_poses_already = True
        if self._hc_live:
            return self._hc_poses
        self._hc_poses = self.backend.poses()
        return self._hc_poses.copy()

    def set_velocities(self, ids: ArrayLike, velocities: ArrayLike) -> None:
        """Set the commands ``[v; w]`` (m/s, rad/s) for the next ``step()``.

        classic: ``velocities`` is ``2xN`` (``ids`` is ignored, as in classic rps) and is
        clipped to the linear and angular limits (in parity mode in the caller's own
        float array, which the object then holds, as rps does).  2.x: the columns ``ids``
        are set to the ``2xlen(ids)`` ``velocities`` as given (``step`` saturates the
        wheels).  Columns of holonomic robots (``backend.kinds()``) are ``[vx; vy]`` and
        never clipped.
        """
        try:
            v = np.array(velocities, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"velocities must be a numeric 2xN array, got {velocities!r}") from None
        if v.ndim != 2 or v.shape[0] != 2:
            raise ValueError(f"velocities must be a 2xN array, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("velocities must be finite (got NaN or inf)")
        n = self.number_of_robots
        if n == 0:
            self._hc_commands = np.zeros((2, 0))
            return
        if self.generation == "classic":
            if v.shape != (2, n):
                raise ValueError(f"velocities must be 2x{n}, got shape {v.shape}")
            if (
                self._hc_live
                and isinstance(velocities, np.ndarray)
                and velocities.dtype == np.float64
            ):
                v = velocities  # rps clips the caller's array and keeps it
            u = self._hc_unicycle
            v[0, u] = np.clip(
                v[0, u], -self.spec.max_linear_velocity, self.spec.max_linear_velocity
            )
            w = self.spec.max_angular_velocity
            v[1, u] = np.clip(v[1, u], -w, w)
            self._hc_commands = v
            return
        index = _check_ids(ids, n)
        if v.shape[1] != index.size:
            raise ValueError(
                f"velocities must have one column per id ({index.size}), got shape {v.shape}"
            )
        self._hc_commands[:, index] = v

    def step(self) -> None:
        """Advance one period: check errors, send the commands, move, read sensors, draw."""
        if self._called_step_already:
            raise CallOrderError(self._hc_messages[1])
        self._called_step_already = True
        self._checked_poses_already = False
        gen2 = self.generation == "2.x"
        if self._hc_live:
            self.backend.place(self._hc_poses)  # the script may have moved the live array
        if not self._hc_initializing:
            self._count_errors(self._hc_poses, self._hc_commands)
        self._hc_iterations += 1
        if gen2:
            self._hc_commands = saturate_wheels(self._hc_commands, self.spec, self._hc_unicycle)
        self.backend.command(np.array(self._hc_commands, dtype=np.float64))
        self.backend.advance()
        after = self.backend.poses()
        self._hc_sensors.update(after, self._hc_commands)
        if self._hc_live:
            self._hc_poses[...] = after
        else:
            self._hc_poses = after
        if self._figure is not None:
            if not gen2:
                self._pace()
            self._figure.update(
                after, self._hc_sensors.endpoints if self._hc_distance_sensors else None
            )
        if gen2:
            self._pace()

    def _count_errors(self, poses: Array, commands: Array) -> None:
        new = step_errors(poses, commands, self._hc_unicycle, self.spec)
        if self._hc_shared is not None:
            # classic rps: RobotariumABC._validate(errors={}) -- one dict for every object
            self._errors = add_errors(self._hc_shared, new, self.generation)
        else:
            add_errors(self._errors, new, self.generation)

    def _end_of_run(self) -> None:
        print(self.report(), end="")
        self.backend.close()

    # ------------------------------------------------------------------ extras

    def report(self) -> str:
        """The text the end-of-run call (``call_at_scripts_end`` / ``debug``) prints."""
        make = gen2_report if self.generation == "2.x" else classic_report
        return make(self._hc_iterations, self.errors, self.spec.time_step)

    @property
    def errors(self) -> dict[str, int]:
        """Error counts so far as the report prints them: ``boundary``, ``collision``,
        ``actuator`` (classic in parity mode: the counts shared by the run's objects)."""
        return error_counts(self._errors, self.generation)

    @property
    def iterations(self) -> int:
        """Number of ``step()`` calls so far (2.x: including the drive to the initial conditions)."""
        return self._hc_iterations

    def _pace(self) -> None:
        if not self._hc_real_time:
            return
        wait = self.spec.time_step - (time.perf_counter() - self._hc_render_time)
        if wait > 0:
            time.sleep(wait)
        self._hc_render_time = time.perf_counter()


class _ClassicNames:
    """classic rps's own names: ``call_at_scripts_end`` and the data attributes."""

    _hc_messages = (
        "Can only call get_poses() once per call of step().",
        "Make sure to call get_poses before calling step() again.",
    )

    def call_at_scripts_end(self) -> None:
        """Print the end-of-run report of this generation and release the backend."""
        self._end_of_run()  # type: ignore[attr-defined]


class _Gen2Names:
    """rps 2.x's own names: ``debug``, the sensor getters, ``robot_colormap``."""

    _hc_messages = (
        "Can only call get_poses() once per call of step()!",
        "Make sure you call get_poses before calling step()!",
    )

    def debug(self) -> None:
        """Print the end-of-run report of this generation and release the backend."""
        self._end_of_run()  # type: ignore[attr-defined]

    def robot_colormap(self) -> Any:
        """The colour map rps 2.x uses for per-robot colours (matplotlib ``tab20``)."""
        import matplotlib

        return matplotlib.colormaps["tab20"]

    def get_distances(self) -> Array:
        """``7xN`` distance sensor readings (m; -1 no hit; NaN before the first step or
        without ``use_distance_sensors``)."""
        return self._hc_sensors.distances.copy()  # type: ignore[attr-defined]

    def get_distance_endpoints(self) -> Array:
        """``2x7xN`` points where the distance rays hit (NaN where they did not)."""
        return self._hc_sensors.endpoints.copy()  # type: ignore[attr-defined]

    def get_accelerations(self) -> Array:
        """``3xN`` accelerometer readings (m/s^2, robot frame, gravity on z)."""
        return self._hc_sensors.accelerations.copy()  # type: ignore[attr-defined]

    def get_orientations(self) -> Array:
        """Length-``N`` compass headings in degrees, ``[0, 360)``."""
        return self._hc_sensors.orientations.copy()  # type: ignore[attr-defined]

    def get_magnetic_fields(self) -> Array:
        """``3xN`` magnetometer readings (uT, robot frame)."""
        return self._hc_sensors.magnetic_fields.copy()  # type: ignore[attr-defined]

    def get_gyros(self) -> Array:
        """``3xN`` gyro readings (rad/s, robot frame)."""
        return self._hc_sensors.gyros.copy()  # type: ignore[attr-defined]

    def get_encoders(self) -> NDArray[np.int32]:
        """``2xN`` wheel encoder counts (left, right) since the start."""
        return np.int32(self._hc_sensors.encoders)  # type: ignore[attr-defined]


def _gen2_constants(spec: GenerationSpec) -> dict[str, Any]:
    """rps 2.x's ``ARobotarium`` class constants (``rps/robotarium_abc.py``)."""
    constants = {
        "TIME_STEP": spec.time_step,
        "MAX_LINEAR_VELOCITY": spec.max_linear_velocity,
        "ROBOT_DIAMETER": spec.robot_diameter,
        "WHEEL_RADIUS": spec.wheel_radius,
        "BASE_LENGTH": spec.base_length,
        "COLLISION_DIAMETER": spec.collision_diameter,
        "COLLISION_OFFSET": spec.collision_offset,
        "BOUNDARIES": np.array(spec.bounds, dtype=np.float64),
        "CENTER_OFFSET": CENTER_OFFSET,
        "DISTANCE_SENSOR_RANGE": DISTANCE_SENSOR_RANGE,
        "DISTANCE_SENSORS_ORIENTATION": DISTANCE_SENSORS_ORIENTATION.copy(),
        "ENCODER_COUNTS_PER_REVOLUTION": ENCODER_COUNTS_PER_REVOLUTION,
        "MOTOR_GEAR_RATIO": MOTOR_GEAR_RATIO,
        "IMU_ORIENTATION": np.array([*sensors.IMU_POSITION, 0.0]),
        "MAGNETOMETER_Z_AVG": sensors.MAGNETOMETER_Z,
        "MAGNETOMETER_XY_AVG": sensors.MAGNETOMETER_XY,
        "MAX_WHEEL_VELOCITY": spec.max_wheel_velocity,
        "MAX_ANGULAR_VELOCITY": spec.max_angular_velocity,
    }
    for name in NOISE_CONSTANTS:  # rps 2.x's noise model, which scripts read
        constants[name] = copy.copy(getattr(sensors, name))
    return constants


class _ClassicRobotarium(_ClassicNames, Robotarium):
    """classic rps's ``Robotarium`` (``rps/robotarium.py``, ``rps/robotarium_abc.py``)."""

    def _rps_attributes(self) -> None:
        s = self.spec
        self.initial_conditions = self.initial_poses
        self.boundaries = list(s.boundaries)
        self.file_path = None
        self.current_file_size = 0
        self.time_step = s.time_step
        self.robot_diameter = s.robot_diameter
        self.wheel_radius = s.wheel_radius
        self.base_length = s.base_length
        self.max_linear_velocity = s.max_linear_velocity
        self.max_angular_velocity = s.max_angular_velocity
        self.max_wheel_velocity = s.max_wheel_velocity
        self.robot_radius = s.robot_diameter / 2
        self.left_led_commands: list = []
        self.right_led_commands: list = []
        self.figure: Any = []
        self.axes: Any = []
        self.left_led_patches: list = []
        self.right_led_patches: list = []
        self.chassis_patches: list = []
        self.right_wheel_patches: list = []
        self.left_wheel_patches: list = []

    def _figure_attributes(self, figure: Any, axes: Any) -> None:
        self.figure, self.axes = figure, axes

    @property
    def poses(self) -> Array:
        """classic's ``poses`` attribute: the array ``get_poses()`` returns."""
        return self._hc_poses

    @poses.setter
    def poses(self, value: Array) -> None:
        self._hc_poses = value

    @property
    def velocities(self) -> Array:
        """classic's ``velocities``: the commands for the next step."""
        return self._hc_commands

    @velocities.setter
    def velocities(self, value: Array) -> None:
        self._hc_commands = value

    @property
    def sim_in_real_time(self) -> bool:
        return self._hc_real_time

    @sim_in_real_time.setter
    def sim_in_real_time(self, value: bool) -> None:
        self._hc_real_time = bool(value) and not defaults.current().force_no_real_time

    @property
    def previous_render_time(self) -> float:
        return self._hc_render_time

    @property
    def _iterations(self) -> int:
        return self._hc_iterations

    def _uni_to_diff(self, dxu: Array) -> Array:
        return wheel_speeds(np.asarray(dxu, dtype=np.float64), self.spec)

    def _diff_to_uni(self, dxdd: Array) -> Array:
        return _diff_to_uni(dxdd, self.spec)


class _Gen2Robotarium(_Gen2Names, Robotarium):
    """rps 2.x's ``Robotarium`` (``rps/robotarium.py``, ``rps/robotarium_abc.py``)."""

    def _rps_attributes(self) -> None:
        if self.spec.bounds != GEN2.bounds:
            self.BOUNDARIES = np.array(self.spec.bounds, dtype=np.float64)
        sw = self._hc_switches
        self.show_obstacles = sw.get("show_obstacles", True)
        self.show_arena_boundaries = sw.get("show_arena_boundaries", True)
        self.show_robot_patches = sw.get("show_robot_patches", True)
        self.show_distance_endpoints = sw.get("show_distance_endpoints", True)
        self.show_distance_rays = sw.get("show_distance_rays", False)
        self.obstacles = self._hc_obstacles
        self._distance_sensors_enabled = self._hc_distance_sensors
        self._cm = self.robot_colormap()

    def _figure_attributes(self, figure: Any, axes: Any) -> None:
        self._fig, self._axes_handle = figure, axes

    @property
    def initializing(self) -> bool:
        return self._hc_initializing

    @property
    def _poses(self) -> Array:
        return self._hc_poses

    @property
    def _velocities(self) -> Array:
        return self._hc_commands

    @property
    def _sim_in_real_time(self) -> bool:
        return self._hc_real_time

    @_sim_in_real_time.setter
    def _sim_in_real_time(self, value: bool) -> None:
        self._hc_real_time = bool(value) and not defaults.current().force_no_real_time

    @property
    def _iteration(self) -> int:
        return self._hc_iterations

    def _uni_to_diff(self, dxu: Array) -> Array:
        return wheel_speeds(np.asarray(dxu, dtype=np.float64), self.spec)

    def _diff_to_uni(self, dxdd: Array) -> Array:
        return _diff_to_uni(dxdd, self.spec)


class _ImprovedClassic(_ClassicRobotarium, _Gen2Names):
    """--improved classic object: classic's names, also ``debug`` and the 2.x sensors."""


class _ImprovedGen2(_Gen2Robotarium, _ClassicNames):
    """--improved 2.x object: 2.x's names, also ``call_at_scripts_end``."""

    _hc_messages = _Gen2Names._hc_messages


_CONCRETE = (_ClassicRobotarium, _Gen2Robotarium, _ImprovedClassic, _ImprovedGen2)
for _cls in _CONCRETE:
    _cls.__name__ = _cls.__qualname__ = "Robotarium"  # rps's name, in error messages too
for _cls, _spec in ((_Gen2Robotarium, GEN2), (_ImprovedClassic, CLASSIC)):
    for _name, _value in _gen2_constants(_spec).items():
        setattr(_cls, _name, _value)


def _class_of(generation: str, improved: bool) -> type[Robotarium]:
    if generation == "2.x":
        return _ImprovedGen2 if improved else _Gen2Robotarium
    return _ImprovedClassic if improved else _ClassicRobotarium


def _diff_to_uni(dxdd: ArrayLike, spec: GenerationSpec) -> Array:
    d = np.asarray(dxdd, dtype=np.float64)
    r, L = spec.wheel_radius, spec.base_length
    return np.vstack((r / 2 * (d[0] + d[1]), r / L * (d[1] - d[0])))


# ------------------------------------------------------------------ argument checks


def _rps_keywords(args: tuple[Any, ...], kwargs: dict[str, Any]) -> dict[str, Any]:
    """The constructor's arguments as keywords for a real rps (shim-only ones removed)."""
    if len(args) > len(POSITIONAL):
        raise TypeError(
            f"Robotarium takes at most {len(POSITIONAL)} positional arguments, got {len(args)}"
        )
    out = dict(zip(POSITIONAL, args, strict=False))
    for k, v in kwargs.items():
        if k in out:
            raise TypeError(f"Robotarium got multiple values for argument {k!r}")
        if k not in SHIM_ONLY:
            out[k] = v
    run = defaults.current()
    if run.force_no_figure:
        out["show_figure"] = False
    if run.force_no_real_time:
        out["sim_in_real_time"] = False
    return out


def _check_bool(name: str, value: object) -> None:
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be a bool, got {value!r}")


def _check_optional_bool(name: str, value: object) -> None:
    if value is not None:
        _check_bool(name, value)


def _with_arena(spec: GenerationSpec, arena: object) -> GenerationSpec:
    """``spec`` with its bounds replaced by ``arena`` and no robot limit."""
    try:
        bounds = tuple(float(v) for v in arena)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise TypeError(f"arena must be (x_min, x_max, y_min, y_max), got {arena!r}") from None
    if len(bounds) != 4 or not (bounds[0] < bounds[1] and bounds[2] < bounds[3]):
        raise ValueError(
            f"arena must be (x_min, x_max, y_min, y_max) with min < max, got {arena!r}"
        )
    return dataclasses.replace(spec, bounds=bounds, max_robots=sys.maxsize)


def _check_count(value: object, spec: GenerationSpec) -> int:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TypeError(f"number_of_robots must be an integer, got {value!r}")
    if not 0 <= value <= spec.max_robots:
        raise ValueError(f"number_of_robots must be between 0 and {spec.max_robots}, got {value}")
    return int(value)


def _check_initial_conditions(value: object, n: int) -> Array | None:
    try:
        poses = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"initial_conditions must be a numeric 3xN array, got {value!r}") from None
    if poses.size == 0:
        return None
    if poses.shape != (3, n):
        raise ValueError(f"initial_conditions must be 3x{n}, got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ValueError("initial_conditions must be finite")
    return poses


def _check_ids(ids: object, n: int) -> NDArray[np.intp]:
    try:
        index = np.arange(n)[np.asarray(ids) if not isinstance(ids, slice) else ids]
    except (IndexError, TypeError, ValueError):
        raise ValueError(f"ids must index robots 0..{n - 1}, got {ids!r}") from None
    index = np.atleast_1d(index)
    if np.unique(index).size != index.size:
        raise ValueError(f"ids must not repeat a robot, got {ids!r}")
    return index
