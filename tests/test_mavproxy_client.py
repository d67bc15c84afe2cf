"""MAVProxy, the ground station ArduPilot's own documentation uses, against `hetcov sitl`
over real UDP: its `wp list` on a vehicle with no mission shows ArduPilot's home as item 0
(`AP_Mission` reads command 0 from the AHRS home), and on PX4 an empty list.

MAVProxy is not in the test extra: its declared dependencies pull in GUI stacks (wxPython,
opencv, vtk) that `wp list` never imports. `.ci/run` installs it with `--no-deps` beside
its three small runtime imports and sets HETCOV_REQUIRE_MAVPROXY=1, so that there a missing
MAVProxy fails the run; elsewhere these tests are skipped, never passed.  The waits
are bounds on completion, not timings (slow tier)."""

from __future__ import annotations

import importlib.util
import os
import queue
import re
import subprocess
import sys
import threading
import time

import pytest

from vehicles.flight_modes import Autopilot
from vehicles.sitl import SitlFleet

INSTALLED = importlib.util.find_spec("MAVProxy") is not None
if not INSTALLED and os.environ.get("HETCOV_REQUIRE_MAVPROXY") == "1":
    raise RuntimeError("HETCOV_REQUIRE_MAVPROXY=1 but MAVProxy is not importable")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not INSTALLED,
        reason="MAVProxy not installed: pip install --no-deps MAVProxy==1.8.75 pyserial "
        "pynmeagps defusedxml (what .ci/run does)",
    ),
]

#: MAVProxy's line for a downloaded item: "<command> <frame> <lat> <lon> <alt> p1=..."
ITEM = re.compile(r"^(?:\S+> )?(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) (-?\d+\.\d+) p1=")


class MavProxy:
    """A MAVProxy process whose command line is fed through its stdin (it reads commands
    from a pipe as from a terminal) and whose output is read line by line."""

    def __init__(self, port: int, state_dir) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpout:127.0.0.1:{port}",
             f"--state-basedir={state_dir}", "--nowait"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1,
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:  # type: ignore[union-attr]
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float) -> list[str]:
        """The lines up to the first that matches ``pattern``; fails with what was seen."""
        end = time.monotonic() + timeout
        got = []
        while True:
            remaining = end - time.monotonic()
            if remaining <= 0:
                tail = "\n".join(self.seen[-30:])
                pytest.fail(
                    f"MAVProxy never printed {pattern!r} in {timeout} s; last lines:\n{tail}"
                )
            try:
                line = self.lines.get(timeout=min(0.5, remaining))
            except queue.Empty:
                continue
            self.seen.append(line)
            got.append(line)
            if re.search(pattern, line):
                return got

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")  # type: ignore[union-attr]
        self.proc.stdin.flush()  # type: ignore[union-attr]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.fixture
def mavproxy(tmp_path):
    started: list[MavProxy] = []

    def start(port: int) -> MavProxy:
        client = MavProxy(port, tmp_path)
        started.append(client)
        return client

    yield start
    for client in started:
        client.close()


def test_mavproxy_wp_list_shows_ardupilots_home_item(mavproxy) -> None:
    with SitlFleet(count=1, autopilot=Autopilot.ARDUPILOT, base_port=0) as fleet:
        home = fleet.vehicle(1).config.home
        client = mavproxy(fleet.ports[1])
        client.wait_for(r"online system 1", 60.0)
        client.send("wp list")
        lines = client.wait_for(r"Saved \d+ waypoints", 30.0)
        assert any("Requesting 1 waypoints" in line for line in lines), lines
        items = [m for m in map(ITEM.match, lines) if m]
        assert len(items) == 1, lines
        command, frame, lat, lon, alt = items[0].groups()
        assert (int(command), int(frame)) == (16, 0)  # MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL
        assert float(lat) == pytest.approx(home.latitude_deg, abs=1e-7)
        assert float(lon) == pytest.approx(home.longitude_deg, abs=1e-7)
        assert float(alt) == pytest.approx(home.altitude_m, abs=1e-3)


def test_mavproxy_wp_list_on_px4_has_no_home_item(mavproxy) -> None:
    with SitlFleet(count=1, autopilot=Autopilot.PX4, base_port=0) as fleet:
        client = mavproxy(fleet.ports[1])
        client.wait_for(r"online system 1", 60.0)
        client.send("wp list")
        lines = client.wait_for(r"Requesting 0 waypoints|No waypoints|Saved 0 waypoints", 30.0)
        assert not [m for m in map(ITEM.match, lines) if m], lines
