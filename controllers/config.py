"""Scenario configuration: frozen dataclasses validated from plain mappings.

A scenario is data (TOML files under ``robotarium_shim/app/scenarios``); this module
turns the parsed mapping into :class:`Scenario` and rejects anything missing,
unknown or out of range with an error naming the field and its value, e.g.
``robots[2].sensing_radius: must be > 0, got -0.5``.  Reading files is done in
``robotarium_shim.app.scenario_io``; this module does no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.coverage import DEFAULT_MASS_FLOOR
from controllers.tracking import DISTANCE_MODES
from controllers.unicycle import GRITSBOT, TIME_STEP, DifferentialDriveParams
from controllers.variants import CUSTOM, VARIANT_FLAGS, VARIANTS, variant_of

PLATFORM_FIELDS = tuple(f.name for f in fields(DifferentialDriveParams))


class ScenarioError(ValueError):
    """A scenario field is missing, unknown or invalid."""


_MISSING = object()


class _Fields:
    """Reads typed fields from one table, tracking the path for error messages."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{path or 'scenario'}: must be a table, got {data!r}")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise ScenarioError(f"{self._name(key)}: missing required field")
            return default
        return self.data[key]

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        strict_min: bool = False,
        maximum: float | None = None,
    ) -> float:
        v = self.raw(key, default)
        name = self._name(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError(f"{name}: must be a finite number, got {v!r}")
        if minimum is not None:
            if strict_min and not v > minimum:
                raise ScenarioError(f"{name}: must be > {minimum:g}, got {v!r}")
            if not strict_min and not v >= minimum:
                raise ScenarioError(f"{name}: must be >= {minimum:g}, got {v!r}")
        if maximum is not None and not v <= maximum:
            raise ScenarioError(f"{name}: must be <= {maximum:g}, got {v!r}")
        return float(v)

    def positive(self, key: str, default: Any = _MISSING) -> float:
        return self.number(key, default, minimum=0.0, strict_min=True)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        v = self.raw(key, default)
        name = self._name(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{name}: must be an integer, got {v!r}")
        if minimum is not None and v < minimum:
            raise ScenarioError(f"{name}: must be >= {minimum:g}, got {v!r}")
        return int(v)

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] = ()) -> str:
        v = self.raw(key, default)
        name = self._name(key)
        if not isinstance(v, str):
            raise ScenarioError(f"{name}: must be a string, got {v!r}")
        if choices and v not in choices:
            raise ScenarioError(f"{name}: must be one of {list(choices)}, got {v!r}")
        return v

    def vector(self, key: str, length: int, default: Any = _MISSING) -> tuple[float, ...]:
        v = self.raw(key, default)
        name = self._name(key)
        if v is None and default is None and key not in self.data:
            return None  # type: ignore[return-value]
        ok = isinstance(v, (list, tuple)) and len(v) == length
        ok = ok and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v
        )
        if not ok:
            raise ScenarioError(f"{name}: must be a list of {length} finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def matrix(self, key: str, shape: tuple[int, int], default: Any = _MISSING) -> tuple:
        v = self.raw(key, default)
        name = self._name(key)
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise ScenarioError(
                f"{name}: must be a {shape[0]}x{shape[1]} matrix, got {v!r}"
            ) from None
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise ScenarioError(f"{name}: must be a {shape[0]}x{shape[1]} matrix, got {v!r}")
        return tuple(tuple(float(x) for x in row) for row in a)

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise ScenarioError(f"{self._name(key)}: must be true or false, got {v!r}")
        return v

    def strings(self, key: str, default: Any = _MISSING) -> tuple[str, ...]:
        v = self.raw(key, default)
        if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
            raise ScenarioError(f"{self._name(key)}: must be a list of strings, got {v!r}")
        return tuple(v)

    def table(self, key: str, default: Any = _MISSING) -> _Fields:
        v = self.raw(key, {} if default is not _MISSING else _MISSING)
        return _Fields(v, self._name(key))

    def tables(self, key: str) -> list[_Fields]:
        v = self.raw(key)
        name = self._name(key)
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{name}: must be a non-empty array of tables, got {v!r}")
        return [_Fields(item, f"{name}[{k}]") for k, item in enumerate(v)]

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ScenarioError(
                f"{self._name(unknown[0])}: unknown field (value {self.data[unknown[0]]!r})"
            )


def _class_k(f: _Fields, prefix: str, default_kind: str) -> tuple[str, float]:
    kind = f.string(f"{prefix}class_k", default_kind, choices=("cubic", "linear"))
    gain = f.positive(f"{prefix}gain")
    return kind, gain


@dataclass(frozen=True)
class ArenaConfig:
    xmin: float
    xmax: float
    ymin: float
    ymax: float

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.xmin, self.xmax, self.ymin, self.ymax)


@dataclass(frozen=True)
class ZoneConfig:
    """A named zone; ``kind`` is ``ellipse`` (keep out; a, b, center), ``disk`` (keep out;
    center, radius) or ``polygon`` (keep out; convex vertices)."""

    name: str
    kind: str
    class_k: str
    gain: float
    center: tuple[float, float] = (0.0, 0.0)
    a: float = 0.0
    b: float = 0.0
    radius: float = 0.0
    vertices: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class RobotConfig:
    kind: str  # "ground" or "aerial"
    sensing_radius: float
    noise_eta: float
    zones: tuple[str, ...]
    initial_pose: tuple[float, float, float]


@dataclass(frozen=True)
class TargetConfig:
    """A target's true model (40)-(41) and the robots' Kalman prior of it.

    ``prior_mean`` ``None`` means "draw it from the prior": ``initial_state +
    diag(prior_std) xi`` with a seeded standard normal ``xi`` (:func:`draw_priors`), so
    every seed starts the filter with its own, honestly distributed, error.
    """

    turn_rate: float
    noise_psd: float
    initial_state: tuple[float, float, float, float]
    prior_mean: tuple[float, float, float, float] | None
    prior_std: tuple[float, float, float, float]


@dataclass(frozen=True)
class TrackingConfig:
    time_step: float
    measurement_matrix: tuple[tuple[float, ...], ...]
    noise_shape: tuple[tuple[float, ...], ...]
    min_noise_distance: float
    noise_distance: str = "reported"


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's settings; ``variant`` names the flags ``neumann_terms``,
    ``centroid_rate``, ``equal_weights`` and ``zones_for_all`` (:mod:`controllers.variants`;
    ``"custom"`` when they match no variant)."""

    kappa: float
    neumann_terms: int
    weight_gain: float
    coverage_method: str
    grid_resolution: float
    mass_floor: float
    centroid_rate: bool
    equal_weights: bool = False
    zones_for_all: bool = False
    variant: str = "paper"


@dataclass(frozen=True)
class SafetyConfig:
    pair_distance: float
    pair_class_k: str
    pair_gain: float
    pair_cutoff: float | str | None
    arena_margin: float
    arena_class_k: str
    arena_gain: float
    wheel_limit_fraction: float
    aerial_max_speed: float


@dataclass(frozen=True)
class RobotPlatformConfig(DifferentialDriveParams):
    """The differential-drive platform and its control period (defaults: the Robotarium's
    GRITSbot and TIME_STEP); usable wherever :class:`DifferentialDriveParams` is."""

    time_step: float = TIME_STEP


@dataclass(frozen=True)
class RunConfig:
    steps: int
    seed: int


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    arena: ArenaConfig
    platform: RobotPlatformConfig
    zones: tuple[ZoneConfig, ...]
    robots: tuple[RobotConfig, ...]
    targets: tuple[TargetConfig, ...]
    tracking: TrackingConfig
    controller: ControllerConfig
    safety: SafetyConfig
    run: RunConfig

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    @property
    def n_targets(self) -> int:
        return len(self.targets)

    def sensing_weights(self) -> NDArray[np.float64]:
        """``f_pc(r_i) = weight_gain r_i``, the weights of (16) and (17)."""
        radii = np.array([r.sensing_radius for r in self.robots], dtype=np.float64)
        return self.controller.weight_gain * radii

    def partition_weights(self) -> NDArray[np.float64]:
        """The weights the controller partitions with: :meth:`sensing_weights`, or with
        ``equal_weights`` their mean for every robot (ordinary Voronoi cells)."""
        w = self.sensing_weights()
        return np.full_like(w, w.mean()) if self.controller.equal_weights else w

    def zone(self, name: str) -> ZoneConfig:
        for z in self.zones:
            if z.name == name:
                return z
        raise ScenarioError(f"unknown zone {name!r}")


def _zone(f: _Fields) -> ZoneConfig:
    name = f.string("name")
    kind = f.string("type", choices=("ellipse", "disk", "polygon"))
    class_k, gain = _class_k(f, "", "cubic")
    center = f.vector("center", 2, (0.0, 0.0))
    if kind == "ellipse":
        z = ZoneConfig(
            name, kind, class_k, gain, center=center, a=f.positive("a"), b=f.positive("b")
        )
    elif kind == "disk":
        z = ZoneConfig(name, kind, class_k, gain, center=center, radius=f.positive("radius"))
    else:
        verts = f.raw("vertices")
        if not isinstance(verts, list) or len(verts) < 3:
            raise ScenarioError(
                f"{f._name('vertices')}: must list at least 3 [x, y] points, got {verts!r}"
            )
        sub = _Fields({"v": verts}, f.path)
        pts = sub.matrix("v", (len(verts), 2))
        z = ZoneConfig(name, kind, class_k, gain, vertices=pts)
    f.finish()
    return z


def scenario_from_mapping(data: Mapping[str, Any]) -> Scenario:
    """Validate a parsed scenario mapping into a :class:`Scenario`."""
    top = _Fields(data, "")
    meta = top.table("meta")
    name = meta.string("name")
    description = meta.string("description", "")
    meta.finish()

    a = top.table("arena")
    arena = ArenaConfig(a.number("xmin"), a.number("xmax"), a.number("ymin"), a.number("ymax"))
    if not (arena.xmin < arena.xmax and arena.ymin < arena.ymax):
        raise ScenarioError(f"arena: need xmin < xmax and ymin < ymax, got {arena.bounds}")
    a.finish()

    pf = top.table("platform", {})
    platform = RobotPlatformConfig(
        time_step=pf.positive("time_step", TIME_STEP),
        **{name: pf.positive(name, getattr(GRITSBOT, name)) for name in PLATFORM_FIELDS},
    )
    pf.finish()

    zones = tuple(_zone(z) for z in top.tables("zones")) if "zones" in data else ()
    top.used.add("zones")
    names = [z.name for z in zones]
    if len(set(names)) != len(names):
        raise ScenarioError(f"zones: names must be unique, got {names}")

    robots = []
    for r in top.tables("robots"):
        kind = r.string("kind", choices=("ground", "aerial"))
        rz = r.strings("zones", ())
        for zname in rz:
            if zname not in names:
                raise ScenarioError(
                    f"{r._name('zones')}: unknown zone {zname!r} (defined: {names})"
                )
        pose = r.vector("initial_pose", 3)
        robots.append(
            RobotConfig(
                kind=kind,
                sensing_radius=r.positive("sensing_radius"),
                noise_eta=r.positive("noise_eta"),
                zones=rz,
                initial_pose=pose,  # type: ignore[arg-type]
            )
        )
        r.finish()

    targets = []
    for t in top.tables("targets"):
        targets.append(
            TargetConfig(
                turn_rate=t.number("turn_rate"),
                noise_psd=t.number("noise_psd", minimum=0.0),
                initial_state=t.vector("initial_state", 4),  # type: ignore[arg-type]
                prior_mean=t.vector("prior_mean", 4, None),  # type: ignore[arg-type]
                prior_std=t.vector("prior_std", 4),  # type: ignore[arg-type]
            )
        )
        if min(targets[-1].prior_std) <= 0:
            raise ScenarioError(
                f"{t._name('prior_std')}: must be positive, got {targets[-1].prior_std}"
            )
        t.finish()

    tr = top.table("tracking")
    tracking = TrackingConfig(
        time_step=tr.positive("time_step"),
        measurement_matrix=tr.matrix("measurement_matrix", (4, 4)),
        noise_shape=tr.matrix("noise_shape", (4, 4)),
        min_noise_distance=tr.positive("min_noise_distance"),
        noise_distance=tr.string("noise_distance", "reported", choices=DISTANCE_MODES),
    )
    ns = np.asarray(tracking.noise_shape)
    if not np.allclose(ns, ns.T) or np.linalg.eigvalsh(ns).min() <= 0:
        raise ScenarioError(
            f"tracking.noise_shape: must be symmetric positive definite, got {ns.tolist()}"
        )
    tr.finish()

    c = top.table("controller")
    controller = ControllerConfig(
        kappa=c.positive("kappa"),
        weight_gain=c.positive("weight_gain"),
        coverage_method=c.string("coverage_method", "exact", choices=("grid", "exact")),
        grid_resolution=c.positive("grid_resolution", 0.01),
        mass_floor=c.positive("mass_floor", DEFAULT_MASS_FLOOR),
        **_variant_flags(c),
    )
    c.finish()

    s = top.table("safety")
    pk, pg = _class_k(s, "pair_", "cubic")
    ak, ag = _class_k(s, "arena_", "linear")
    cutoff = s.raw("pair_cutoff", "auto")
    if isinstance(cutoff, str):
        if cutoff not in ("auto", "none"):
            raise ScenarioError(
                f"safety.pair_cutoff: must be a distance, 'auto' or 'none', got {cutoff!r}"
            )
        cutoff = None if cutoff == "none" else cutoff
    else:
        cutoff = s.positive("pair_cutoff")
    safety = SafetyConfig(
        pair_distance=s.number("pair_distance", minimum=0.0),
        pair_class_k=pk,
        pair_gain=pg,
        pair_cutoff=cutoff,
        arena_margin=s.number("arena_margin", minimum=0.0),
        arena_class_k=ak,
        arena_gain=ag,
        wheel_limit_fraction=s.number(
            "wheel_limit_fraction", 0.99, minimum=0.0, strict_min=True, maximum=1.0
        ),
        aerial_max_speed=s.positive("aerial_max_speed", 0.2),
    )
    s.finish()

    if controller.zones_for_all:
        robots = _zones_for_all(robots)
    seen: dict[tuple[float, float], int] = {}
    for k, r in enumerate(robots):
        where = r.initial_pose[:2]
        if where in seen:
            j = seen[where]
            raise ScenarioError(
                f"robots[{j}] and robots[{k}] (robots {j + 1} and {k + 1}): same initial position "
                f"{list(where)}; every robot needs its own"
            )
        seen[where] = k

    ru = top.table("run")
    run = RunConfig(steps=ru.integer("steps", minimum=1), seed=ru.integer("seed", 0, minimum=0))
    ru.finish()
    top.finish()

    return Scenario(
        name=name,
        description=description,
        arena=arena,
        platform=platform,
        zones=zones,
        robots=tuple(robots),
        targets=tuple(targets),
        tracking=tracking,
        controller=controller,
        safety=safety,
        run=run,
    )


def _variant_flags(c: _Fields) -> dict[str, Any]:
    """``variant`` and the flags it names from a ``[controller]`` table: without
    ``variant``, each flag as given (default: the paper's) and the variant they match; with
    it, the variant's flags, and a flag given with another value is an error."""
    named = "variant" in c.data
    name = c.string("variant", "paper", choices=tuple(VARIANTS))
    preset = VARIANTS[name].flags()
    flags = {
        key: c.integer(key, preset[key], minimum=0)
        if key == "neumann_terms"
        else c.boolean(key, preset[key])
        for key in VARIANT_FLAGS
    }
    if named:
        for key in VARIANT_FLAGS:
            if flags[key] != preset[key]:
                raise ScenarioError(
                    f"{c._name(key)}: variant {name!r} sets {preset[key]!r}, got "
                    f"{flags[key]!r} (give the variant or the field, not both)"
                )
    return flags | {"variant": name if named else variant_of(flags)}


def _zones_for_all(robots: Sequence[RobotConfig]) -> list[RobotConfig]:
    """Every robot keeping out of every zone that any robot keeps out of."""
    every: list[str] = []
    for r in robots:
        every += [z for z in r.zones if z not in every]
    return [replace(r, zones=tuple(every)) for r in robots]


def with_variant(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` run by the controller variant ``name`` (:data:`controllers.variants.VARIANTS`):
    its ``[controller]`` flags replaced by the variant's, and with ``zones_for_all`` every
    robot keeping out of every robot's zones.

    Raises:
        ScenarioError: ``name`` is no variant, or the variant needs each robot's own zones
            and ``scenario`` was built with ``zones_for_all`` (its robots' own zones are
            gone).
    """
    if name not in VARIANTS:
        raise ScenarioError(f"variant: must be one of {list(VARIANTS)}, got {name!r}")
    if scenario.controller.zones_for_all and not VARIANTS[name].zones_for_all:
        raise ScenarioError(
            f"variant {name!r}: needs each robot's own zones, but scenario {scenario.name!r} "
            "was read with zones_for_all (every robot keeps out of every zone); read it "
            "without zones_for_all"
        )
    controller = replace(scenario.controller, variant=name, **VARIANTS[name].flags())
    robots = scenario.robots
    if controller.zones_for_all:
        robots = tuple(_zones_for_all(robots))
    return replace(scenario, controller=controller, robots=robots)


def draw_priors(scenario: Scenario, rng: np.random.Generator) -> Scenario:
    """The scenario with every prior mean left open drawn from its prior.

    For each target without ``prior_mean``: ``prior_mean = initial_state + diag(prior_std)
    xi``, ``xi ~ N(0, I)`` from ``rng`` (P0 = diag(prior_std^2), so chol(P0) =
    diag(prior_std)).  Targets with an explicit ``prior_mean`` keep it (and draw nothing,
    so a scenario written back with its drawn priors repeats the run exactly).
    """
    targets = []
    for t in scenario.targets:
        if t.prior_mean is None:
            xi = rng.standard_normal(4)
            mean = np.asarray(t.initial_state) + np.asarray(t.prior_std) * xi
            t = replace(t, prior_mean=tuple(float(v) for v in mean))
        targets.append(t)
    return replace(scenario, targets=tuple(targets))


def scenario_to_mapping(scenario: Scenario) -> dict[str, Any]:
    """The plain mapping :func:`scenario_from_mapping` reads back into ``scenario``."""
    zones = []
    for z in scenario.zones:
        entry: dict[str, Any] = {"name": z.name, "type": z.kind, "class_k": z.class_k}
        entry["gain"] = z.gain
        if z.kind == "ellipse":
            entry |= {"a": z.a, "b": z.b, "center": list(z.center)}
        elif z.kind == "disk":
            entry |= {"radius": z.radius, "center": list(z.center)}
        else:
            entry["vertices"] = [list(v) for v in z.vertices]
        zones.append(entry)
    robots = [
        {
            "kind": r.kind,
            "sensing_radius": r.sensing_radius,
            "noise_eta": r.noise_eta,
            "zones": list(r.zones),
            "initial_pose": list(r.initial_pose),
        }
        for r in scenario.robots
    ]
    targets = []
    for t in scenario.targets:
        entry = {"turn_rate": t.turn_rate, "noise_psd": t.noise_psd}
        entry["initial_state"] = list(t.initial_state)
        if t.prior_mean is not None:
            entry["prior_mean"] = list(t.prior_mean)
        entry["prior_std"] = list(t.prior_std)
        targets.append(entry)
    tr, sf = scenario.tracking, scenario.safety
    cutoff = sf.pair_cutoff
    table = lambda obj: dict(vars(obj))  # noqa: E731 - a frozen dataclass's fields
    out: dict[str, Any] = {
        "meta": {"name": scenario.name, "description": scenario.description},
        "arena": table(scenario.arena),
        "platform": table(scenario.platform),
        "zones": zones,
        "robots": robots,
        "targets": targets,
        "tracking": {
            "time_step": tr.time_step,
            "measurement_matrix": [list(row) for row in tr.measurement_matrix],
            "noise_shape": [list(row) for row in tr.noise_shape],
            "min_noise_distance": tr.min_noise_distance,
            "noise_distance": tr.noise_distance,
        },
        "controller": {
            k: v
            for k, v in table(scenario.controller).items()
            if not (k == "variant" and v == CUSTOM)  # flags matching no variant: as they are
        },
        "safety": table(sf) | {"pair_cutoff": "none" if cutoff is None else cutoff},
        "run": table(scenario.run),
    }
    if not zones:
        del out["zones"]
    return out


# Densest packing of equal disks in the plane (hexagonal): pi / (2 sqrt 3).
_PACKING = math.pi / (2.0 * math.sqrt(3.0))


def team_fit_warnings(scenario: Scenario) -> list[str]:
    """Why the team cannot physically keep its constraints, if it cannot (empty: it can).

    The pair barrier (8) keeps the controlled points ``D`` apart and the arena rows keep them
    ``arena_margin`` inside the arena, so disks of radius ``D/2`` around the points must
    pack into the arena shrunk by the margin and grown by ``D/2``; no packing of equal disks
    is denser than the hexagonal one.
    """
    a, sf = scenario.arena, scenario.safety
    d, m = sf.pair_distance, sf.arena_margin
    width = a.xmax - a.xmin - 2 * m + d
    height = a.ymax - a.ymin - 2 * m + d
    capacity = _PACKING * width * height / (math.pi * (d / 2) ** 2) if d > 0 else math.inf
    n = scenario.n_robots
    if n > capacity:
        return [
            f"{n} robots cannot keep {d:g} m apart inside the arena (margin {m:g} m): at most "
            f"about {int(capacity)} fit; expect the safety filter to run relaxed"
        ]
    return []
