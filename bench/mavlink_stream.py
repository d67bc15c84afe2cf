"""Bench: the MAVLink backend's setpoint stream as the emulated vehicle receives it, real time.

    python bench/mavlink_stream.py [--seconds 5] [--rate 20]

One emulated copter (in process, real UDP), one MavlinkBackend flying it; the wall-clock
times at which the vehicle receives SET_POSITION_TARGET_LOCAL_NED are recorded for
``--seconds``, first with nothing else running (the anchor), then next to a busy
pure-Python thread that holds the interpreter as the controller does during a run.
Prints one JSON object: per case the measured rate (Hz), the largest gap between two
setpoints (s) and the count; and the ratio of the loaded rate to the anchor's.  The
behaviour (on the rate's grid, no drift, no burst) is tested with a fake clock in
tests/test_mavlink_backend.py; this measures what a given machine does.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robotarium_shim.backends.mavlink import MavlinkBackend, VehicleSpec  # noqa: E402
from robotarium_shim.backends.mavlink_link import LinkOptions  # noqa: E402
from vehicles.sitl import SitlFleet, SitlOptions  # noqa: E402

SETPOINT = 84  # SET_POSITION_TARGET_LOCAL_NED


def message_id(datagram: bytes) -> int | None:
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return int.from_bytes(datagram[7:10], "little")
    return None


def record_arrivals(vehicle) -> list[float]:
    arrivals: list[float] = []

    def tap(mav) -> None:
        receive_links = mav.receive_links

        def recording(datagram, now, link):
            if message_id(datagram) == SETPOINT:
                arrivals.append(time.monotonic())
            return receive_links(datagram, now, link)

        mav.receive_links = recording

    vehicle.inspect(tap)
    return arrivals


def measure(seconds: float, rate: float, busy: bool) -> dict:
    stop = threading.Event()

    def control_loop() -> None:  # pure Python: holds the GIL between switch intervals
        x = 0
        while not stop.is_set():
            for i in range(1000):
                x += i * i

    options = LinkOptions(heartbeat_timeout=5.0, lost_after=1.5, takeoff_altitude=1.0,
                          setpoint_rate=rate)  # fmt: skip
    with (
        tempfile.TemporaryDirectory() as logs,
        SitlFleet(SitlOptions(count=1, base_port=0, speedup=4.0)) as fleet,
    ):
        arrivals = record_arrivals(fleet.vehicle(1))
        backend = MavlinkBackend(
            [VehicleSpec(fleet.endpoint(1), (0.0, 0.0), 1)], log_dir=logs, options=options
        )
        worker = threading.Thread(target=control_loop, daemon=True)
        try:
            if busy:
                worker.start()
            time.sleep(0.3)
            first = len(arrivals)
            time.sleep(seconds)
            window = np.array(arrivals[first:])
        finally:
            stop.set()
            if busy:
                worker.join()
            backend.close()
    return {
        "rate_hz": float((len(window) - 1) / (window[-1] - window[0])),
        "max_gap_s": float(np.diff(window).max()),
        "count": int(len(window)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="window per case (s)")
    parser.add_argument("--rate", type=float, default=20.0, help="LinkOptions.setpoint_rate (Hz)")
    args = parser.parse_args()
    anchor = measure(args.seconds, args.rate, busy=False)
    loaded = measure(args.seconds, args.rate, busy=True)
    print(json.dumps({
        "setpoint_rate_hz": args.rate,
        "anchor_idle": anchor,
        "busy_control_loop": loaded,
        "busy_over_anchor_rate": loaded["rate_hz"] / anchor["rate_hz"],
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
