"""Geofences from uploaded fence items, and the breach test of each flavour.

Fence items (mission type FENCE) are MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION /
_EXCLUSION (``param1`` = the polygon's vertex count, consecutive items being its
vertices), MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION (``param1`` = radius, m) and
MAV_CMD_NAV_FENCE_RETURN_POINT.  :func:`build_fence` checks them as the fence loaders
do (ArduPilot ``AC_PolyFence_loader::validate_fence``, PX4 ``Geofence``): a polygon has
at least 3 vertices and the same count on each, a circle a positive radius.

Breach rules differ: ArduPilot (``AC_PolyFence_loader::breached``) breaches when the
vehicle is outside *any* inclusion zone or inside any exclusion zone; PX4
(``Geofence::isInsidePolygonOrCircle``) is inside when it is in *at least one*
inclusion zone (or there is none) and in no exclusion zone.  ArduPilot adds its own
cylinder (FENCE_TYPE bit 2: FENCE_RADIUS about home; bit 1: FENCE_ALT_MAX) and uses the
uploaded zones with bit 4.  Geometry is flat-earth about home (the vehicles fly within a
few hundred metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.geo import HomeLocation
from vehicles.mavlink_mission import MissionItem

__all__ = ["Fence", "FenceError", "build_fence", "inside_polygon"]

_INCLUDE_POLY = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_EXCLUDE_POLY = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_INCLUDE_CIRCLE = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
_EXCLUDE_CIRCLE = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION


class FenceError(ValueError):
    """The uploaded fence items do not make a fence."""


def inside_polygon(point: tuple[float, float], vertices: tuple[tuple[float, float], ...]) -> bool:
    """Even-odd ray casting in (north, east)."""
    n, e = point
    inside = False
    for k in range(len(vertices)):
        n1, e1 = vertices[k]
        n2, e2 = vertices[k - 1]
        if (e1 > e) != (e2 > e) and n < (n2 - n1) * (e - e1) / (e2 - e1) + n1:
            inside = not inside
    return inside


@dataclass(frozen=True)
class Zone:
    inclusion: bool
    vertices: tuple[tuple[float, float], ...] = ()
    center: tuple[float, float] | None = None
    radius: float = 0.0

    def contains(self, point: tuple[float, float]) -> bool:
        if self.center is not None:
            return math.dist(point, self.center) <= self.radius
        return inside_polygon(point, self.vertices)


@dataclass(frozen=True)
class Fence:
    """Zones in local (north, east) metres about home, and the return point if any."""

    zones: tuple[Zone, ...] = ()
    return_point: tuple[float, float] | None = None

    def breached_ardupilot(self, point: tuple[float, float]) -> bool:
        return any(zone.contains(point) != zone.inclusion for zone in self.zones)

    def breached_px4(self, point: tuple[float, float]) -> bool:
        inclusions = [zone for zone in self.zones if zone.inclusion]
        if inclusions and not any(zone.contains(point) for zone in inclusions):
            return True
        return any(zone.contains(point) for zone in self.zones if not zone.inclusion)


def build_fence(items: list[MissionItem], home: HomeLocation) -> Fence:
    """The fence of ``items`` (FenceError naming the item if they are inconsistent)."""

    def local(item: MissionItem) -> tuple[float, float]:
        north, east, _ = home.to_ned(item.latitude_deg, item.longitude_deg, home.altitude_m)
        return north, east

    zones: list[Zone] = []
    return_point = None
    k = 0
    while k < len(items):
        item = items[k]
        if item.command in (_INCLUDE_POLY, _EXCLUDE_POLY):
            count = item.params[0]
            if not (math.isfinite(count) and count == int(count) and count >= 3):
                raise FenceError(f"Fence item {k}: polygon needs >= 3 vertices, got {count:g}")
            count = int(count)
            group = items[k : k + count]
            if len(group) < count or any(
                other.command != item.command or other.params[0] != item.params[0]
                for other in group
            ):
                raise FenceError(f"Fence item {k}: polygon of {count} vertices is incomplete")
            zones.append(Zone(item.command == _INCLUDE_POLY, tuple(local(v) for v in group)))
            k += count
            continue
        if item.command in (_INCLUDE_CIRCLE, _EXCLUDE_CIRCLE):
            radius = item.params[0]
            if not (math.isfinite(radius) and radius > 0):
                raise FenceError(f"Fence item {k}: circle radius must be > 0, got {radius:g}")
            zones.append(Zone(item.command == _INCLUDE_CIRCLE, center=local(item), radius=radius))
        elif item.command == mavlink2.MAV_CMD_NAV_FENCE_RETURN_POINT:
            return_point = local(item)
        k += 1
    return Fence(tuple(zones), return_point)
