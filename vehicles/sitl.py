"""UDP runner and command line of the MAVLink vehicle emulator ("SITL").

Each emulated vehicle (:class:`SitlVehicle`) owns one UDP socket and one thread.
The thread integrates the vehicle at a fixed loop rate on the wall clock
(simulation time = wall time since start x ``speedup``), answers datagrams as
they arrive and sends its telemetry streams.

Port convention: the vehicle with MAVLink system id ``s`` binds
``host:base_port + s - 1`` and acts as the server side.  A ground station
connects with pymavlink ``udpout:HOST:PORT`` (MAVSDK ``udpout://HOST:PORT``) and
must send first (any message, usually a HEARTBEAT); the vehicle then sends its
streams to every address it has heard from (up to eight), each address at the
rates it asked for (REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL) or else at the
defaults.  With ``gcs_port``
set, vehicle ``s`` additionally pushes to ``gcs_host:gcs_port + s - 1`` from the
start, like PX4 SITL does, so a ground station may listen with ``udpin:``.
``base_port = 0`` lets every vehicle bind an ephemeral port (see
:attr:`SitlFleet.ports`).

Vehicle ``s`` starts landed ``spacing_m * (s - 1)`` metres east of the fleet
origin ``home``; its own home (and local NED origin) is that spawn point, as
with real autopilots, which put the local origin where they boot.

Command line (``hetcov sitl`` calls :func:`main`)::

    python -m vehicles.sitl --count 3 --autopilot px4 --base-port 14540

prints one JSON line ``{"event": "ready", ...}`` with the ports once all
sockets are bound, and runs until SIGINT/SIGTERM (or ``--duration``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import selectors
import signal
import socket
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

from vehicles.flight_modes import Autopilot
from vehicles.geo import HomeLocation
from vehicles.mavlink_config import VEHICLE_KINDS, StreamRates, VehicleConfig
from vehicles.mavlink_rover import make_vehicle
from vehicles.mavlink_signing import load_key
from vehicles.mavlink_vehicle import LinkCounters, LinkId, MavlinkVehicle, VehicleSnapshot
from vehicles.quadrotor import QuadrotorParams
from vehicles.rover import RoverParams

__all__ = [
    "DEFAULT_BASE_PORT",
    "SitlFleet",
    "SitlOptions",
    "SitlVehicle",
    "main",
    "port_for",
]

DEFAULT_BASE_PORT = 14540
"""Default UDP port of system id 1."""

_log = logging.getLogger(__name__)
_MAX_PEERS = 8
_RECV_SIZE = 65535
_T = TypeVar("_T")


def port_for(base_port: int, system_id: int) -> int:
    """UDP port of the vehicle with ``system_id`` under the port convention."""
    return base_port + system_id - 1


@dataclass(frozen=True)
class SitlOptions:
    """Configuration of a fleet of emulated vehicles (see the module docstring)."""

    count: int = 1
    autopilot: Autopilot = Autopilot.ARDUPILOT
    base_port: int = DEFAULT_BASE_PORT
    host: str = "127.0.0.1"
    first_system_id: int = 1
    speedup: float = 1.0
    loop_rate_hz: float = 100.0
    spacing_m: float = 3.0
    home: HomeLocation = field(default_factory=HomeLocation)
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    params: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    stream_rates: StreamRates | None = None
    manual_control: bool = False
    gcs_port: int | None = None
    gcs_host: str = "127.0.0.1"
    vehicle: str = "copter"
    rover: RoverParams = field(default_factory=RoverParams)
    initial_yaw: float = 0.0
    signing_key: bytes | None = field(default=None, repr=False)
    """The vehicles' MAVLink 2 signing key (32 bytes; never in a repr)."""

    def __post_init__(self) -> None:
        def integer(name: str, low: int, high: int) -> int:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
                raise ValueError(
                    f"SitlOptions.{name} must be an int in {low}..{high}, got {value!r}"
                )
            return value

        count = integer("count", 1, 255)
        first = integer("first_system_id", 1, 255)
        if first + count - 1 > 255:
            raise ValueError(
                f"SitlOptions.first_system_id + count - 1 must be <= 255, got {first + count - 1}"
            )
        base = integer("base_port", 0, 65535)
        if base and port_for(base, first + count - 1) > 65535:
            raise ValueError(
                f"SitlOptions.base_port {base} leaves no room for system id {first + count - 1}"
            )
        if self.gcs_port is not None:
            gcs = integer("gcs_port", 1, 65535)
            if port_for(gcs, first + count - 1) > 65535:
                raise ValueError(f"SitlOptions.gcs_port {gcs} leaves no room for {count} vehicles")
        if not isinstance(self.autopilot, Autopilot):
            raise ValueError(f"SitlOptions.autopilot must be an Autopilot, got {self.autopilot!r}")
        for name, low, high in (("speedup", 0.0, 100.0), ("loop_rate_hz", 1.0, 1000.0)):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not low < value <= high:
                raise ValueError(
                    f"SitlOptions.{name} must be in ({low:g}, {high:g}], got {value!r}"
                )
        spacing = self.spacing_m
        if not isinstance(spacing, int | float) or not math.isfinite(spacing) or spacing < 0:
            raise ValueError(f"SitlOptions.spacing_m must be a finite number >= 0, got {spacing!r}")
        for name in ("host", "gcs_host"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(
                    f"SitlOptions.{name} must be a host name, got {getattr(self, name)!r}"
                )
        pairs = self.params.items() if isinstance(self.params, Mapping) else self.params
        object.__setattr__(self, "params", tuple(sorted((str(k), v) for k, v in pairs)))
        # Validate per-vehicle settings (parameter names and values) up front.
        self.vehicle_configs()

    @property
    def system_ids(self) -> tuple[int, ...]:
        """System ids of the fleet, in order."""
        return tuple(range(self.first_system_id, self.first_system_id + self.count))

    def vehicle_configs(self) -> tuple[VehicleConfig, ...]:
        """One :class:`VehicleConfig` per vehicle, with its spawn point as home."""
        return tuple(
            VehicleConfig(
                system_id=system_id,
                autopilot=self.autopilot,
                home=self.home.offset(0.0, self.spacing_m * (system_id - 1)),
                quadrotor=self.quadrotor,
                stream_rates=self.stream_rates,
                params=self.params,
                manual_control=self.manual_control,
                vehicle=self.vehicle,
                rover=self.rover,
                initial_yaw=self.initial_yaw,
                signing_key=self.signing_key,
            )
            for system_id in self.system_ids
        )


class SitlVehicle:
    """One emulated vehicle served on one UDP socket by one thread."""

    def __init__(
        self,
        config: VehicleConfig,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        speedup: float = 1.0,
        loop_rate_hz: float = 100.0,
        push_to: tuple[str, int] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._bind = (host, port)
        self._speedup = float(speedup)
        self._period = 1.0 / float(loop_rate_hz)
        self._push_to = push_to
        self._clock = clock
        self._vehicle = make_vehicle(config)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._link_up = True
        self._thread: threading.Thread | None = None
        self._socket: socket.socket | None = None
        self._address: tuple[str, int] | None = None
        self._peers: OrderedDict[tuple[str, int], None] = OrderedDict()
        self._t0 = 0.0
        self.send_errors = 0
        self.step_errors = 0
        self.receive_errors = 0

    # ------------------------------------------------------------------ control

    def start(self) -> SitlVehicle:
        """Bind the socket and start the loop thread (OSError if the port is taken)."""
        if self._thread is not None:
            raise RuntimeError(f"vehicle {self.system_id} already started")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(self._bind)
        except OSError as error:
            sock.close()
            raise OSError(
                error.errno,
                f"vehicle {self.system_id}: cannot bind UDP {self._bind[0]}:{self._bind[1]}: "
                f"{error.strerror}",
            ) from error
        sock.setblocking(False)
        self._socket = sock
        self._address = sock.getsockname()[:2]
        self._t0 = self._clock()
        self._thread = threading.Thread(
            target=self._run, name=f"sitl-vehicle-{self.system_id}", daemon=True
        )
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the loop and close the socket (the vehicle vanishes from the network)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def set_link(self, up: bool) -> None:
        """Cut (``False``) or restore the radio link; the vehicle keeps flying either way."""
        self._link_up = bool(up)

    # ------------------------------------------------------------------ queries

    @property
    def system_id(self) -> int:
        """MAVLink system id."""
        return self.config.system_id

    @property
    def address(self) -> tuple[str, int]:
        """Bound ``(host, port)`` (after :meth:`start`)."""
        if self._address is None:
            raise RuntimeError(f"vehicle {self.system_id} is not started")
        return self._address

    @property
    def port(self) -> int:
        """Bound UDP port (after :meth:`start`)."""
        return self.address[1]

    @property
    def running(self) -> bool:
        """Whether the loop thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def link_up(self) -> bool:
        """Whether datagrams are currently exchanged."""
        return self._link_up

    def sim_time(self) -> float:
        """Current simulation time of this vehicle (s)."""
        return (self._clock() - self._t0) * self._speedup

    def snapshot(self) -> VehicleSnapshot:
        """Thread-safe copy of the vehicle's observable state."""
        with self._lock:
            return self._vehicle.snapshot()

    def counters(self) -> LinkCounters:
        """Copy of the receive statistics."""
        with self._lock:
            return replace(self._vehicle.counters)

    def inspect(self, function: Callable[[MavlinkVehicle], _T]) -> _T:
        """Run ``function`` on the emulated vehicle while holding its lock."""
        with self._lock:
            return function(self._vehicle)

    # ------------------------------------------------------------------ loop

    def _send(self, frames_by_link: Mapping[LinkId, Sequence[bytes]]) -> None:
        """Send each link's frames to its address (links are peer addresses)."""
        sock = self._socket
        if sock is None or not self._link_up:
            return
        for target, frames in frames_by_link.items():
            for frame in frames:
                try:
                    sock.sendto(frame, target)  # type: ignore[arg-type]
                except OSError:
                    self.send_errors += 1

    def _receive_all(self, sock: socket.socket) -> None:
        while True:
            try:
                data, peer = sock.recvfrom(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable reported on the socket
                return
            if not self._link_up:
                continue
            peer = peer[:2]
            self._peers[peer] = None
            self._peers.move_to_end(peer)
            with self._lock:
                while len(self._peers) > _MAX_PEERS:
                    dropped, _ = self._peers.popitem(last=False)
                    if dropped != self._push_to:
                        self._vehicle.close_link(dropped)
                # A new peer is a new link: its streams, the HEARTBEAT first, are due at once.
                try:
                    replies = self._vehicle.receive_links(data, self.sim_time(), peer)
                except Exception:  # as for steps: a bug must not silently kill the vehicle
                    self.receive_errors += 1
                    _log.exception("vehicle %d: handling a datagram failed", self.system_id)
                    continue
            self._send(replies)

    def _run(self) -> None:
        sock = self._socket
        assert sock is not None
        selector = selectors.DefaultSelector()
        selector.register(sock, selectors.EVENT_READ)
        with self._lock:
            self._vehicle.set_unix_time(time.time())
            if self._push_to is not None:  # pushed to from the start, at the default rates
                self._vehicle.open_link(self._push_to)
        next_tick = self._clock()
        try:
            while not self._stop.is_set():
                timeout = max(0.0, next_tick - self._clock())
                if selector.select(timeout):
                    self._receive_all(sock)
                now = self._clock()
                if now >= next_tick:
                    frames: dict[LinkId, list[bytes]] = {}
                    with self._lock:
                        self._vehicle.set_unix_time(time.time())  # the signing timestamp
                        try:
                            frames = self._vehicle.step_links((now - self._t0) * self._speedup)
                        except Exception:  # a bug must not silently kill the vehicle
                            self.step_errors += 1
                            _log.exception("vehicle %d: simulation step failed", self.system_id)
                    self._send(frames)
                    next_tick += self._period
                    if next_tick < now:
                        next_tick = now + self._period
        except (OSError, ValueError):
            if not self._stop.is_set():
                raise
        finally:
            selector.close()


class SitlFleet:
    """K emulated vehicles; a context manager that starts and stops them all."""

    def __init__(self, options: SitlOptions | None = None, **overrides: Any) -> None:
        base = options if options is not None else SitlOptions()
        self.options = replace(base, **overrides) if overrides else base
        o = self.options
        self._vehicles: dict[int, SitlVehicle] = {}
        for config in o.vehicle_configs():
            port = port_for(o.base_port, config.system_id) if o.base_port else 0
            push = (o.gcs_host, port_for(o.gcs_port, config.system_id)) if o.gcs_port else None
            self._vehicles[config.system_id] = SitlVehicle(
                config,
                o.host,
                port,
                speedup=o.speedup,
                loop_rate_hz=o.loop_rate_hz,
                push_to=push,
            )

    def start(self) -> SitlFleet:
        """Start every vehicle; on failure the started ones are stopped again."""
        try:
            for vehicle in self._vehicles.values():
                vehicle.start()
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop every vehicle (idempotent)."""
        for vehicle in self._vehicles.values():
            vehicle.stop()

    def __enter__(self) -> SitlFleet:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    @property
    def vehicles(self) -> tuple[SitlVehicle, ...]:
        """All vehicles in system-id order."""
        return tuple(self._vehicles.values())

    def vehicle(self, system_id: int) -> SitlVehicle:
        """The vehicle with ``system_id`` (KeyError naming the id if absent)."""
        try:
            return self._vehicles[system_id]
        except KeyError:
            raise KeyError(
                f"no vehicle with system id {system_id} (have {sorted(self._vehicles)})"
            ) from None

    @property
    def ports(self) -> dict[int, int]:
        """System id -> bound UDP port."""
        return {sid: vehicle.port for sid, vehicle in self._vehicles.items()}

    def endpoint(self, system_id: int) -> str:
        """pymavlink connection string of a vehicle, e.g. ``udpout:127.0.0.1:14540``."""
        host, port = self.vehicle(system_id).address
        return f"udpout:{host}:{port}"

    def kill(self, system_id: int) -> None:
        """Stop one vehicle for good (socket closed), as if its process died."""
        self.vehicle(system_id).stop()

    def set_link(self, system_id: int, up: bool) -> None:
        """Cut or restore one vehicle's link while it keeps flying."""
        self.vehicle(system_id).set_link(up)

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (the CLI's ready line)."""
        return {
            "event": "ready",
            "autopilot": self.options.autopilot.value,
            "vehicle": self.options.vehicle,
            "speedup": self.options.speedup,
            "signing": self.options.signing_key is not None,
            "vehicles": [
                {
                    "system_id": vehicle.system_id,
                    "host": vehicle.address[0],
                    "port": vehicle.port,
                    "home": [
                        vehicle.config.home.latitude_deg,
                        vehicle.config.home.longitude_deg,
                        vehicle.config.home.altitude_m,
                    ],
                    "spawn_ne": [0.0, self.options.spacing_m * (vehicle.system_id - 1)],
                }
                for vehicle in self.vehicles
            ],
        }


# ---------------------------------------------------------------------- CLI


def _parse_param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param expects NAME=VALUE, got {text!r}")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--param {name}: value {value!r} is not a number"
        ) from None


def _parse_home(text: str) -> HomeLocation:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"--home expects LAT,LON,ALT, got {text!r}")
    try:
        return HomeLocation(*(float(part) for part in parts))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"--home {text!r}: {error}") from None


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hetcov sitl``."""
    parser = argparse.ArgumentParser(
        prog="hetcov sitl",
        description="Emulate K MAVLink vehicles, quadrotors (ArduPilot Copter or PX4) or "
        "skid-steer rovers (ArduPilot Rover), on UDP ports BASE_PORT + system_id - 1; "
        "connect with udpout:HOST:PORT.",
    )
    parser.add_argument(
        "--vehicle",
        choices=VEHICLE_KINDS,
        default="copter",
        help="what to emulate (default copter)",
    )
    parser.add_argument(
        "--initial-yaw", type=float, default=0.0, help="yaw at boot (rad, NED: 0 north, default 0)"
    )
    rover = RoverParams()
    for name, unit in (
        ("wheel_radius", "m"),
        ("base_length", "m, between the wheels"),
        ("max_wheel_speed", "rad/s"),
        ("max_wheel_accel", "rad/s^2"),
    ):
        parser.add_argument(
            "--" + name.replace("_", "-"),
            type=float,
            default=getattr(rover, name),
            help=f"rover {name.replace('_', ' ')} ({unit}; default {getattr(rover, name):g})",
        )
    parser.add_argument("--count", type=int, default=1, help="number of vehicles (default 1)")
    parser.add_argument(
        "--autopilot",
        choices=[a.value for a in Autopilot],
        default=Autopilot.ARDUPILOT.value,
        help="the copters' firmware flavour (default ardupilot; rovers are always ArduPilot)",
    )
    parser.add_argument(
        "--base-port",
        type=int,
        default=DEFAULT_BASE_PORT,
        help=f"UDP port of system id 1 (default {DEFAULT_BASE_PORT}; 0 = ephemeral ports)",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument(
        "--first-id", type=int, default=1, help="system id of the first vehicle (default 1)"
    )
    parser.add_argument(
        "--speedup", type=float, default=1.0, help="simulation time factor (default 1)"
    )
    parser.add_argument(
        "--rate", type=float, default=100.0, help="loop rate in Hz, wall clock (default 100)"
    )
    parser.add_argument(
        "--spacing", type=float, default=3.0, help="east spacing of spawn points (m, default 3)"
    )
    parser.add_argument(
        "--home",
        type=_parse_home,
        metavar="LAT,LON,ALT",
        help="fleet origin (deg, deg, m AMSL; default 47.397742,8.545594,488)",
    )
    parser.add_argument(
        "--param",
        type=_parse_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override an emulator parameter (repeatable)",
    )
    parser.add_argument(
        "--gcs-port", type=int, help="also push telemetry to GCS_HOST:GCS_PORT + system_id - 1"
    )
    parser.add_argument(
        "--gcs-host", default="127.0.0.1", help="host of --gcs-port (default 127.0.0.1)"
    )
    parser.add_argument(
        "--manual-control", action="store_true", help="pretend an RC is present (PX4 POSCTL)"
    )
    parser.add_argument(
        "--duration", type=float, default=0.0, help="exit after this many seconds (0 = never)"
    )
    parser.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing key the vehicles boot with: a file of 64 hex digits or a "
        "passphrase (its SHA-256, as MAVProxy's 'signing setup'); unsigned and wrongly "
        "signed messages are then dropped",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``hetcov sitl``; returns the process exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_request:
        return int(exit_request.code or 0)
    try:
        key = load_key(args.signing_key) if args.signing_key is not None else None
        options = SitlOptions(
            count=args.count,
            autopilot=Autopilot(args.autopilot),
            base_port=args.base_port,
            host=args.host,
            first_system_id=args.first_id,
            speedup=args.speedup,
            loop_rate_hz=args.rate,
            spacing_m=args.spacing,
            home=args.home or HomeLocation(),
            params=tuple(args.param),
            manual_control=args.manual_control,
            gcs_port=args.gcs_port,
            gcs_host=args.gcs_host,
            vehicle=args.vehicle,
            initial_yaw=args.initial_yaw,
            rover=RoverParams(
                wheel_radius=args.wheel_radius,
                base_length=args.base_length,
                max_wheel_speed=args.max_wheel_speed,
                max_wheel_accel=args.max_wheel_accel,
            ),
            signing_key=key,
        )
    except ValueError as error:
        print(f"hetcov sitl: error: {error}", file=sys.stderr)
        return 2
    if not math.isfinite(args.duration) or args.duration < 0:
        print(f"hetcov sitl: error: --duration must be >= 0, got {args.duration}", file=sys.stderr)
        return 2

    done = threading.Event()
    previous_handlers = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous_handlers[signum] = signal.signal(signum, lambda *_: done.set())
    fleet = SitlFleet(options)
    try:
        try:
            fleet.start()
        except OSError as error:
            print(f"hetcov sitl: error: {error}", file=sys.stderr)
            return 1
        try:
            print(json.dumps(fleet.describe()), flush=True)
            deadline = time.monotonic() + args.duration if args.duration > 0 else math.inf
            while not done.wait(min(0.5, max(0.0, deadline - time.monotonic()))):
                if time.monotonic() >= deadline:
                    break
        finally:
            fleet.stop()
        print(json.dumps({"event": "stopped"}), flush=True)
        return 0
    finally:
        for signum, handler in previous_handlers.items():
            signal.signal(signum, handler)


if __name__ == "__main__":
    sys.exit(main())
