"""Backends that fly robots through MAVLink: ``mavlink`` (every robot) and ``mixed``
(some robots simulated, the others on MAVLink, one Robotarium-style loop).

Frames: the arena frame is x east, y north, metres, origin at the arena's centre, heading
counter-clockwise from east.  Each vehicle reports LOCAL_POSITION_NED about its own local
origin (where its EKF started, usually its take-off point); :class:`VehicleSpec` says where
that origin lies in the arena.  So arena ``(x, y) = origin + (east, north)`` and heading
``theta = pi/2 - yaw``; an arena velocity ``(vx, vy)`` is flown as NED ``(vy, vx)``.

A ground rover (HEARTBEAT type MAV_TYPE_GROUND_ROVER) is a unicycle robot: it takes the
Robotarium's ``[v; w]`` and is driven by forward speed and turn rate, and its heading is
its own yaw.  A multirotor is holonomic: it takes ``[vx; vy]``.  One team may mix both.

A vehicle whose last HEARTBEAT is older than ``LinkOptions.lost_after`` is *lost*: it is
reported by :meth:`lost`, its pose stays at its last known position, and the front end
and controller treat it as a fixed obstacle while the others continue.
"""

from __future__ import annotations

import atexit
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from robotarium_shim.backends.base import Array, Backend
from robotarium_shim.backends.mavlink_link import LinkOptions, MavlinkError, VehicleLink

EMULATED_GUID_TIMEOUT = 0.3
"""GUID_TIMEOUT (s) of the ArduPilot emulators a backend starts itself."""

Report = Callable[[str], None]


def stderr_report(enabled: bool = True) -> Report:
    """A ``report`` that writes ``hetcov: mavlink: <line>`` to stderr (nothing when off)."""
    if not enabled:
        return lambda line: None

    def report(line: str) -> None:
        print(f"hetcov: mavlink: {line}", file=sys.stderr, flush=True)

    return report


@dataclass(frozen=True)
class VehicleURL:
    """``URL`` or ``URL@X,Y``: a vehicle and, optionally, where its local NED origin is in
    the arena (default: its robot's initial position)."""

    url: str
    origin: tuple[float, float] | None = None

    @classmethod
    def parse(cls, text: str | VehicleURL) -> VehicleURL:
        if isinstance(text, VehicleURL):
            return text
        url, sep, where = text.rpartition("@") if "@" in text else (text, "", "")
        if not sep:
            return cls(text)
        try:
            x, y = (float(v) for v in where.split(","))
        except ValueError:
            raise ValueError(f"vehicle {text!r}: expected URL@X,Y with X, Y in metres") from None
        return cls(url, (x, y))


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle: its pymavlink URL, where its local NED origin is in the arena (m),
    and its MAVLink system id (None: the first one heard on the URL)."""

    url: str
    origin: tuple[float, float]
    system_id: int | None = None
    name: str | None = None  # used for the tlog's file name (default: its index in the backend)


def _parallel(fn, items) -> None:
    """Run ``fn(item)`` for every item in its own thread; re-raise the first error."""
    errors: list[BaseException] = []

    def run(item) -> None:
        try:
            fn(item)
        except BaseException as exc:  # noqa: BLE001 - collected and re-raised below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(item,), daemon=True) for item in items]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]


class MavlinkBackend(Backend):
    """Robots that are MAVLink vehicles, multirotors (holonomic) and rovers (unicycles);
    :meth:`advance` keeps real time.

    Construction connects to every vehicle, detects its autopilot and kind, takes the
    multirotors off and arms the rovers in GUIDED (in parallel); a vehicle that does not
    come up raises :class:`MavlinkError` after the others have been landed or parked.
    """

    def __init__(
        self,
        vehicles: Sequence[VehicleSpec],
        time_step: float = 0.033,
        log_dir: str | Path = ".",
        options: LinkOptions | None = None,
        owned: Sequence[Any] = (),
        report: Report | None = None,
    ) -> None:
        """``owned``: resources with a ``stop()`` the backend stops after landing (the
        emulator processes it was started with); ``report``: told a short line as the
        vehicles connect, arm, take off and land (:func:`stderr_report`)."""
        self._owned = tuple(owned)
        self._report = report or (lambda line: None)
        if not vehicles:
            raise ValueError("MavlinkBackend needs at least one vehicle")
        self.specs = tuple(vehicles)
        self.number_of_robots = len(self.specs)
        self.time_step = float(time_step)
        self.options = options or LinkOptions()
        log_dir = Path(log_dir)
        self.links: list[VehicleLink] = []
        self._lost: dict[int, float] = {}
        self._suspect: dict[int, float] = {}  # robot -> when its heartbeat was first found old
        self._closed = False
        try:
            for k, spec in enumerate(self.specs):
                label = spec.name or f"vehicle{k + 1}"
                self.links.append(
                    VehicleLink(spec.url, spec.system_id, log_dir / f"mavlink-{label}.tlog",
                                self.options, self._report, label)
                )  # fmt: skip
            count = len(self.links)
            self._report(f"connecting to {count} vehicle{'s' if count != 1 else ''}")
            _parallel(lambda link: link.connect(), self.links)
            self._kinds = tuple(
                "unicycle" if link.snapshot().rover else "holonomic" for link in self.links
            )
            _parallel(lambda link: link.start(), self.links)
            self._report(f"{count} vehicle{'s' if count != 1 else ''} ready")
        except BaseException:
            self.close()
            raise
        self._last = np.zeros((3, self.number_of_robots))
        self._last[:] = self._read()
        self._poses_at = time.monotonic()
        self._next_tick = time.monotonic() + self.time_step
        atexit.register(self.close)

    def kinds(self) -> tuple[str, ...]:
        """``"unicycle"`` for each rover, ``"holonomic"`` for each multirotor."""
        return self._kinds

    def autopilots(self) -> tuple[str | None, ...]:
        return tuple(link.snapshot().autopilot for link in self.links)

    def _read(self) -> Array:
        out = np.zeros((3, self.number_of_robots))
        for k, (link, spec) in enumerate(zip(self.links, self.specs, strict=True)):
            s = link.snapshot()
            out[:, k] = (spec.origin[0] + s.east, spec.origin[1] + s.north, math.pi / 2 - s.yaw)
        out[2] = np.arctan2(np.sin(out[2]), np.cos(out[2]))
        return out

    def poses(self) -> Array:
        self._poses_at = time.monotonic()
        now = self._read()
        active = [k for k in range(self.number_of_robots) if k not in self._lost]
        self._last[:, active] = now[:, active]
        return self._last.copy()

    def command(self, velocities: Array) -> None:
        """Column ``k``: ``[v; w]`` for a rover, ``[vx; vy]`` (arena frame) for a multirotor;
        a non-finite column stops the robot.  Commands that come more than
        ``command_stale_after`` after the last :meth:`poses` were computed for where the
        robots were, not where they are: every robot holds instead."""
        v = np.asarray(velocities, dtype=np.float64)
        if time.monotonic() - self._poses_at > self.options.command_stale_after:
            v = np.zeros_like(v)
        for k, (link, kind) in enumerate(zip(self.links, self._kinds, strict=True)):
            if k in self._lost:
                continue
            a, b = (float(v[0, k]), float(v[1, k])) if np.all(np.isfinite(v[:, k])) else (0.0, 0.0)
            if kind == "unicycle":
                link.set_drive(a, b)
            else:
                link.set_velocity(north=b, east=a)

    def advance(self) -> None:
        """Wait out the rest of the control period, then check every vehicle's heartbeat: one
        older than ``lost_after`` at checks ``lost_confirm`` apart is lost, and is told to
        hold in case it still listens."""
        now = time.monotonic()
        if now < self._next_tick:
            time.sleep(self._next_tick - now)
        now = time.monotonic()
        self._next_tick = max(self._next_tick + self.time_step, now)
        for k, link in enumerate(self.links):
            if k in self._lost:
                continue
            if link.heartbeat_age() <= self.options.lost_after:
                self._suspect.pop(k, None)
            elif now - self._suspect.setdefault(k, now) >= self.options.lost_confirm:
                self._lost[k] = now
                link.hold()

    def lost(self) -> tuple[int, ...]:
        return tuple(sorted(self._lost))

    def close(self) -> None:
        """Land every multirotor and park every rover still with us, wait for each to report
        disarmed (bounded, see :meth:`VehicleLink.land`), then close the links and logs
        (idempotent)."""
        if self._closed:
            return
        self._closed = True
        active = [link for k, link in enumerate(self.links) if k not in self._lost]
        if active:
            self._report(
                f"landing and parking {len(active)} vehicle{'s' if len(active) != 1 else ''}"
            )
        try:
            _parallel(lambda link: link.finish(), active)
        except MavlinkError:
            pass
        finally:
            for link in self.links:
                link.close()
            for resource in self._owned:
                resource.stop()


class MixedBackend(Backend):
    """Several backends behind one loop: ``parts`` pairs each backend with the team indices
    of its robots.  The slowest part sets the pace (MAVLink keeps real time)."""

    def __init__(self, parts: Sequence[tuple[Backend, Sequence[int]]]) -> None:
        self.parts = [(b, np.asarray(idx, dtype=int)) for b, idx in parts]
        all_idx = np.concatenate([idx for _, idx in self.parts])
        self.number_of_robots = int(all_idx.size)
        if sorted(all_idx.tolist()) != list(range(self.number_of_robots)):
            raise ValueError(
                f"the parts must cover robots 0..N-1 once each, got {sorted(all_idx.tolist())}"
            )
        for b, idx in self.parts:
            if b.number_of_robots != idx.size:
                raise ValueError(
                    f"a part drives {b.number_of_robots} robots but was given {idx.size} indices"
                )
        self.time_step = self.parts[0][0].time_step

    def kinds(self) -> tuple[str, ...]:
        kinds = [""] * self.number_of_robots
        for b, idx in self.parts:
            for k, kind in zip(idx, b.kinds(), strict=True):
                kinds[k] = kind
        return tuple(kinds)

    def poses(self) -> Array:
        out = np.zeros((3, self.number_of_robots))
        for b, idx in self.parts:
            out[:, idx] = b.poses()
        return out

    def command(self, velocities: Array) -> None:
        v = np.asarray(velocities, dtype=np.float64)
        for b, idx in self.parts:
            b.command(v[:, idx])

    def advance(self) -> None:
        for b, _ in self.parts:
            b.advance()

    def lost(self) -> tuple[int, ...]:
        return tuple(sorted(int(idx[k]) for b, idx in self.parts for k in b.lost()))

    def close(self) -> None:
        for b, _ in self.parts:
            b.close()


class UnicycleOnHolonomic(Backend):
    """Lets a Robotarium script that sends unicycle commands ``[v; w]`` drive holonomic
    vehicles: each keeps a virtual heading, integrated from ``w``, and flies ``v`` along it.
    The inner backend's unicycle robots (rovers) take ``[v; w]`` as they are and report
    their own heading."""

    def __init__(self, inner: Backend, initial_headings: Array) -> None:
        self.inner = inner
        self.number_of_robots = inner.number_of_robots
        self.time_step = inner.time_step
        self.headings = np.array(initial_headings, dtype=np.float64)
        self._w = np.zeros(self.number_of_robots)
        self._virtual = np.array([kind == "holonomic" for kind in inner.kinds()])

    def poses(self) -> Array:
        p = self.inner.poses()
        p[2, self._virtual] = self.headings[self._virtual]
        return p

    def command(self, velocities: Array) -> None:
        v = np.array(velocities, dtype=np.float64)
        self._w = v[1].copy()
        flown = np.vstack((v[0] * np.cos(self.headings), v[0] * np.sin(self.headings)))
        v[:, self._virtual] = flown[:, self._virtual]
        self.inner.command(v)

    def advance(self) -> None:
        self.inner.advance()
        h = self.headings + self.time_step * self._w
        self.headings = np.arctan2(np.sin(h), np.cos(h))

    def lost(self) -> tuple[int, ...]:
        return self.inner.lost()

    def close(self) -> None:
        self.inner.close()


def flown_backend(
    initial_poses: Array,
    time_step: float,
    flown: Sequence[int],
    vehicles: Sequence[str | VehicleURL] = (),
    autopilot: str = "ardupilot",
    log_dir: str | Path = ".",
    link_options: LinkOptions | None = None,
    unicycle_commands: bool = True,
    vehicle_kinds: Sequence[str] | None = None,
    rover: Mapping[str, float] | None = None,
    signing_key: str | os.PathLike[str] | None = None,
    progress: bool = False,
) -> Backend:
    """The robots ``flown`` (team indices) as MAVLink vehicles.

    ``vehicles``: one URL (``URL`` or ``URL@X,Y``) per flown robot, in robot order; none:
    hetcov's emulators are started, one process per vehicle, and stopped with the backend:
    ``vehicle_kinds`` says which are ``"rover"`` (ArduPilot Rover, starting at its robot's
    heading, with the wheels of ``rover``: ``wheel_radius``, ``base_length``,
    ``max_wheel_speed``, ``max_wheel_accel``) and which ``"copter"`` (``autopilot``'s
    flavour; the default for all).  With URLs, each vehicle's HEARTBEAT says what it is.
    ``unicycle_commands``: the robots take Robotarium ``[v; w]`` commands; the multirotors
    fly them along a virtual heading (what a Robotarium script sends); otherwise the
    multirotors are holonomic and take ``[vx; vy]`` (what hetcov's controller sends).
    Rovers always take ``[v; w]``.  ``signing_key``: a key file (64 hex digits or a
    passphrase, :func:`vehicles.mavlink_signing.load_key`): every frame is signed with it,
    and the emulators started boot with it.  ``progress``: short lines on stderr while the
    emulators start, the vehicles take off, and while they land.
    """
    from robotarium_shim.backends.sitl_launcher import EmulatorProcesses
    from vehicles.mavlink_signing import load_key

    urls = [VehicleURL.parse(v) for v in vehicles]
    if urls and len(urls) != len(flown):
        raise ValueError(
            f"give {len(flown)} vehicle URLs for robots {[i + 1 for i in flown]}, got {len(urls)}"
        )
    kinds = list(vehicle_kinds) if vehicle_kinds is not None else ["copter"] * len(flown)
    if len(kinds) != len(flown) or any(kind not in ("rover", "copter") for kind in kinds):
        raise ValueError(
            f"vehicle kinds: give 'rover' or 'copter' for each of robots "
            f"{[i + 1 for i in flown]}, got {list(kinds)!r}"
        )
    report = stderr_report(progress)
    options = link_options or LinkOptions()
    if signing_key is not None:
        options = replace(options, signing_key=load_key(signing_key))
    emulators = None
    if not urls:
        headings = [float(initial_poses[2, i]) for i in flown]
        # A short setpoint timeout: an emulated vehicle stops 0.3 s after the last setpoint
        # (the stream sends 20 or more a second), even when the controller's process stalls.
        emulators = EmulatorProcesses(len(flown), autopilot, kinds=kinds, headings=headings,
                                      rover=rover, guided_timeout=EMULATED_GUID_TIMEOUT,
                                      signing_key_file=signing_key, report=report)  # fmt: skip
    if emulators is not None:
        urls = [VehicleURL(emulators.url(k + 1)) for k in range(len(flown))]
    specs = [
        VehicleSpec(
            u.url,
            u.origin or (float(initial_poses[0, i]), float(initial_poses[1, i])),
            (k + 1) if emulators is not None else None,
            f"robot{i + 1}",
        )
        for k, (u, i) in enumerate(zip(urls, flown, strict=True))
    ]
    owned = (emulators,) if emulators is not None else ()
    try:
        mav = MavlinkBackend(specs, time_step, log_dir, options, owned=owned, report=report)
    except BaseException:
        for resource in owned:
            resource.stop()
        raise
    return UnicycleOnHolonomic(mav, initial_poses[2, list(flown)]) if unicycle_commands else mav


def _link_options(link_options: LinkOptions | None, takeoff_altitude: float | None) -> LinkOptions:
    options = link_options or LinkOptions()
    if takeoff_altitude is not None:
        options = replace(options, takeoff_altitude=float(takeoff_altitude))
    return options


def mavlink_backend(initial_poses: Array, time_step: float, **options: Any) -> Backend:
    """``backend="mavlink"``: every robot flown; the options are :func:`mixed_backend`'s
    (without ``aerial``)."""
    if "aerial" in options:
        raise ValueError("backend 'mavlink' flies every robot; 'aerial' is an option of 'mixed'")
    return mixed_backend(initial_poses, time_step, range(initial_poses.shape[1]), **options)


def mixed_backend(
    initial_poses: Array,
    time_step: float,
    aerial: Sequence[int] = (),
    vehicles: Sequence[str | VehicleURL] = (),
    autopilot: str = "ardupilot",
    log_dir: str | Path = ".",
    link_options: LinkOptions | None = None,
    takeoff_altitude: float | None = None,
    unicycle_commands: bool = True,
    vehicle_kinds: Sequence[str] | None = None,
    rover: Mapping[str, float] | None = None,
    signing_key: str | os.PathLike[str] | None = None,
    progress: bool = False,
) -> Backend:
    """``backend="mixed"``: the robots listed in ``aerial`` (0-based) flown, the others on
    the local simulator, in one loop (all of them flown: the ``mavlink`` backend).
    ``vehicle_kinds``, ``rover``, ``signing_key``, ``progress``: see :func:`flown_backend`
    (one kind per flown robot)."""
    from robotarium_shim.backends.sim import SimBackend

    n = initial_poses.shape[1]
    flown = sorted(int(i) for i in aerial)
    if not flown or any(not 0 <= i < n for i in flown):
        raise ValueError(
            f"backend 'mixed' needs aerial=[robot indices in 0..{n - 1}], got {list(aerial)!r}"
        )
    ground = [i for i in range(n) if i not in flown]
    options = _link_options(link_options, takeoff_altitude)
    mav = flown_backend(initial_poses, time_step, flown, vehicles, autopilot, log_dir, options,
                        unicycle_commands, vehicle_kinds, rover, signing_key, progress)  # fmt: skip
    if not ground:
        return mav
    return MixedBackend([(SimBackend(initial_poses[:, ground], time_step), ground), (mav, flown)])


def _register() -> None:
    from robotarium_shim.backends.registry import BACKENDS, register_backend

    for name, factory in (("mavlink", mavlink_backend), ("mixed", mixed_backend)):
        if name not in BACKENDS:
            register_backend(name, factory)


_register()
