"""Start hetcov's MAVLink vehicle emulators as separate processes, one per vehicle.

Separate processes behave like real SITL instances (and like real vehicles): killing one
takes exactly that vehicle away.  Each process binds an ephemeral UDP port and prints one
JSON "ready" line naming it.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence

from robotarium_shim.backends.base import BackendError


class EmulatorError(BackendError):
    """An emulator process did not start."""


class EmulatorProcesses:
    """``count`` emulated vehicles with system ids 1..count (a context manager).

    ``kinds``: ``"copter"`` (the default; ``autopilot``'s flavour) or ``"rover"`` (always
    ArduPilot Rover) per vehicle; ``headings``: each vehicle's initial heading in the arena
    frame (rad, counter-clockwise from east; default: north); ``rover``: the rovers' wheel
    options (``wheel_radius``, ``base_length``, ``max_wheel_speed``, ``max_wheel_accel``);
    ``guided_timeout``: GUID_TIMEOUT (s) of the ArduPilot-flavoured vehicles (default: the
    emulator's 3 s); ``signing_key_file``: the vehicles boot with this MAVLink 2 signing key
    (``hetcov sitl --signing-key``; the file's name is passed, not the key); ``report``:
    told a short line as the emulators start and are ready.
    """

    def __init__(
        self,
        count: int,
        autopilot: str = "ardupilot",
        speedup: float = 1.0,
        params: Sequence[str] = (),
        start_timeout: float = 120.0,  # 5 processes importing scipy on a loaded 2-core machine: 30 s
        kinds: Sequence[str] | None = None,
        headings: Sequence[float] | None = None,
        rover: Mapping[str, float] | None = None,
        guided_timeout: float | None = None,
        signing_key_file: str | os.PathLike[str] | None = None,
        report: Callable[[str], None] | None = None,
    ) -> None:
        if autopilot not in ("ardupilot", "px4"):
            raise ValueError(f"autopilot must be 'ardupilot' or 'px4', got {autopilot!r}")
        self.count = int(count)
        self.autopilot = autopilot
        self.kinds = tuple(kinds) if kinds is not None else ("copter",) * self.count
        headings = tuple(headings) if headings is not None else (math.pi / 2,) * self.count
        if len(self.kinds) != self.count or len(headings) != self.count:
            raise ValueError(f"give one kind and one heading for each of {self.count} vehicles")
        wheels = []
        for name, value in (rover or {}).items():
            wheels += ["--" + name.replace("_", "-"), repr(float(value))]
        self.procs: dict[int, subprocess.Popen] = {}
        self.ports: dict[int, int] = {}
        report = report or (lambda line: None)
        report(f"starting {self.count} MAVLink emulator{'s' if self.count != 1 else ''}")
        try:
            for sid, kind, heading in zip(
                range(1, self.count + 1), self.kinds, headings, strict=True
            ):
                flavour = "ardupilot" if kind == "rover" else autopilot
                yaw = math.remainder(math.pi / 2 - heading, 2 * math.pi)  # NED yaw from north
                cmd = [sys.executable, "-m", "vehicles.sitl", "--count", "1", "--first-id", str(sid),
                       "--base-port", "0", "--autopilot", flavour, "--speedup", str(speedup),
                       "--vehicle", kind, "--initial-yaw", repr(yaw)]  # fmt: skip
                if kind == "rover":
                    cmd += wheels
                if flavour == "ardupilot" and guided_timeout is not None:
                    cmd += ["--param", f"GUID_TIMEOUT={guided_timeout!r}"]
                if signing_key_file is not None:
                    cmd += ["--signing-key", os.fspath(signing_key_file)]
                for p in params:
                    cmd += ["--param", p]
                self.procs[sid] = subprocess.Popen(
                    cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
                )
            for sid, proc in self.procs.items():
                self.ports[sid] = self._ready_port(sid, proc, start_timeout)
            report(f"{self.count} emulator{'s' if self.count != 1 else ''} ready")
        except BaseException:
            self.stop()
            raise

    @staticmethod
    def _ready_port(sid: int, proc: subprocess.Popen, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], 0.2)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    break
                event = json.loads(line)
                if event.get("event") == "ready":
                    return int(event["vehicles"][0]["port"])
            if proc.poll() is not None:
                break
        err = proc.stderr.read() if proc.poll() is not None else ""
        raise EmulatorError(f"emulator for system id {sid} did not start: {err.strip()[-500:]}")

    def url(self, system_id: int) -> str:
        return f"udpout:127.0.0.1:{self.ports[system_id]}"

    def kill(self, system_id: int) -> None:
        """Kill one vehicle's process outright (SIGKILL), as a crash or a dead radio."""
        proc = self.procs[system_id]
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=5)

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs.values():
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
            for stream in (proc.stdout, proc.stderr):
                if stream:
                    stream.close()

    def __enter__(self) -> EmulatorProcesses:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
