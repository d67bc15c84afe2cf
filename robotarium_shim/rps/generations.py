"""The two generations of the Robotarium's ``rps`` simulator and how one is chosen.

``classic`` is the PyPI ``robotarium-python-simulator``; ``2.x`` is the rps in the
public repository ``robotarium/robotarium_python_simulator`` (commit ``b23069e``, v2.1.0).
They share the arena and the GRITSbot's wheels but differ in what they check and
how they treat commands (see ``ROBOTARIUM.md``); :class:`GenerationSpec` holds the
numbers, :func:`resolve_generation` the choice.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

from controllers.unicycle import GRITSBOT, TIME_STEP

GenerationName = Literal["classic", "2.x"]
GENERATIONS: tuple[str, ...] = ("classic", "2.x")

#: Constructor keywords that only rps 2.x has; giving any of them selects 2.x under "auto".
GEN2_KEYWORDS: tuple[str, ...] = (
    "use_distance_sensors",
    "obstacles",
    "skip_initialization",
    "show_arena_boundaries",
    "show_robot_patches",
    "show_distance_endpoints",
    "show_distance_rays",
    "show_obstacles",
)


@dataclass(frozen=True)
class GenerationSpec:
    """Arena, robot and checking constants of one rps generation.

    ``bounds`` is ``(x_min, x_max, y_min, y_max)``.  Two robots count as too close
    when their collision centres, ``collision_offset`` ahead of the axle, are at most
    ``collision_diameter`` apart.
    """

    name: GenerationName
    base_length: float
    collision_diameter: float
    collision_offset: float
    time_step: float = TIME_STEP
    bounds: tuple[float, float, float, float] = (-1.6, 1.6, -1.0, 1.0)
    robot_diameter: float = GRITSBOT.robot_diameter
    wheel_radius: float = GRITSBOT.wheel_radius
    max_linear_velocity: float = GRITSBOT.max_linear_velocity
    max_robots: int = 50

    @property
    def boundaries(self) -> tuple[float, float, float, float]:
        """Classic layout of the arena: ``(x, y, width, height)`` of the lower-left corner."""
        x0, x1, y0, y1 = self.bounds
        return (x0, y0, x1 - x0, y1 - y0)

    @property
    def max_wheel_velocity(self) -> float:
        """Wheel speed limit (rad/s): ``max_linear_velocity / wheel_radius`` = 12.5."""
        return self.max_linear_velocity / self.wheel_radius

    @property
    def max_angular_velocity(self) -> float:
        """Turn-rate limit (rad/s) as rps computes it: ``2 (r / d) (v_max / r)``."""
        return (
            2.0
            * (self.wheel_radius / self.robot_diameter)
            * (self.max_linear_velocity / self.wheel_radius)
        )


CLASSIC = GenerationSpec(
    name="classic", base_length=GRITSBOT.base_length, collision_diameter=0.11, collision_offset=0.0
)
GEN2 = GenerationSpec(
    name="2.x", base_length=0.11, collision_diameter=0.135, collision_offset=0.025
)

SPECS: dict[str, GenerationSpec] = {"classic": CLASSIC, "2.x": GEN2}


def resolve_generation(
    requested: str, given_keywords: Iterable[str], default: str = "classic"
) -> GenerationSpec:
    """Pick the generation of a new ``Robotarium``.

    ``requested`` ``"classic"`` or ``"2.x"`` wins.  ``"auto"`` gives 2.x when any
    keyword in ``given_keywords`` is a 2.x-only keyword (:data:`GEN2_KEYWORDS`),
    otherwise ``default`` (``"classic"`` unless ``hetcov robotarium run`` set another
    process default, see :mod:`robotarium_shim.rps.defaults`).

    Raises:
        ValueError: an unknown ``requested`` or ``default``.
    """
    if requested not in (*GENERATIONS, "auto"):
        raise ValueError(f"generation must be 'auto', 'classic' or '2.x', got {requested!r}")
    if default not in GENERATIONS:
        raise ValueError(f"default generation must be 'classic' or '2.x', got {default!r}")
    if requested != "auto":
        return SPECS[requested]
    if any(k in GEN2_KEYWORDS for k in given_keywords):
        return GEN2
    return SPECS[default]
