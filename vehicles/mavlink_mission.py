"""The MAVLink mission protocol: upload, download, clear, for missions, fences and rally points.

Written once, as ArduPilot writes it (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``):
:class:`MissionItemProtocol` runs the transfer state machine of one mission type, and
what the items mean is left to the vehicle (the mission executor, the fence).  The two
flavours differ where their firmware differ:

* **Upload.** MISSION_COUNT starts it; the vehicle requests each item in turn,
  ArduPilot with MISSION_REQUEST (``MissionItemProtocol::queued_request_send``), PX4
  with MISSION_REQUEST_INT (``MavlinkMissionManager::send_mission_request``), and takes
  MISSION_ITEM or MISSION_ITEM_INT.  An item out of sequence is answered
  MAV_MISSION_INVALID_SEQUENCE and the upload goes on; one from another sender is
  DENIED; a second MISSION_COUNT from the uploader restarts it, from anyone else is
  DENIED.  A request unanswered is repeated (ArduPilot after 1 s, PX4 after 0.25 s); an
  upload silent for longer than the timeout (ArduPilot 8 s: ``upload_timeout_ms``; PX4
  5 s: MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT) is cancelled with
  MAV_MISSION_OPERATION_CANCELLED.  The end is MISSION_ACK ACCEPTED (and, ArduPilot,
  the STATUSTEXT "Flight plan received").  ArduPilot writes the items as they come
  (``truncate`` then ``replace_item`` / ``append_item``), so a broken upload leaves a
  partial list; PX4 keeps the old list until the new one is complete.
* **Download.** MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST(_INT) ->
  MISSION_ITEM(_INT); a sequence beyond the list is MAV_MISSION_ERROR (ArduPilot also
  repeats MISSION_COUNT: ``MissionItemProtocol_Waypoints::get_item``).  Requests during
  an upload are DENIED.
* **ArduPilot's home.** The mission's item 0 is home (``AP_Mission``: command 0 is
  read from the AHRS home): MISSION_COUNT counts it, a download's item 0 is the current
  home, and an uploaded item 0 is stored but never flown.  PX4 numbers the first real
  item 0.
* **MAVLink 1.** ArduPilot refuses fence and rally transfers on a link that speaks
  MAVLink 1 (``mavlink2_requirement_met``); the emulator's links always speak MAVLink 2,
  and a MAVLink 1 frame cannot carry ``mission_type`` (it reads 0: the mission).
* **Clear.** MISSION_CLEAR_ALL empties the list and is acked ACCEPTED (ERROR during an
  upload).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot
from vehicles.geo import HomeLocation

__all__ = [
    "FENCE_COMMANDS",
    "MAX_ITEMS",
    "MissionItem",
    "MissionItemProtocol",
    "RALLY_COMMANDS",
    "home_item",
]

MAX_ITEMS = 700
"""Most items of one type a vehicle stores (ArduPilot's 724 on a 15 kB mission store)."""

FENCE_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_NAV_FENCE_RETURN_POINT,
        mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS = frozenset({mavlink2.MAV_CMD_NAV_RALLY_POINT})

_GLOBAL_FRAMES = frozenset(
    {
        mavlink2.MAV_FRAME_GLOBAL,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
_ACCEPTED_FRAMES = _GLOBAL_FRAMES | {mavlink2.MAV_FRAME_MISSION}


@dataclass(frozen=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT carries it (``x``/``y`` degE7 in global
    frames)."""

    command: int
    frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    @classmethod
    def from_message(cls, message: mavlink2.MAVLink_message) -> MissionItem:
        """From MISSION_ITEM_INT, or MISSION_ITEM (degrees scaled to degE7 in global frames)."""
        x, y = message.x, message.y
        if message.get_type() == "MISSION_ITEM":
            scale = 1e7 if message.frame in _GLOBAL_FRAMES else 1.0
            x = int(round(x * scale)) if math.isfinite(x) else 0
            y = int(round(y * scale)) if math.isfinite(y) else 0
        return cls(
            int(message.command),
            int(message.frame),
            (
                float(message.param1),
                float(message.param2),
                float(message.param3),
                float(message.param4),
            ),
            int(x),
            int(y),
            float(message.z),
            int(message.autocontinue),
        )

    @property
    def latitude_deg(self) -> float:
        return self.x / 1e7

    @property
    def longitude_deg(self) -> float:
        return self.y / 1e7

    def message(
        self, seq: int, target: tuple[int, int], mission_type: int, current: bool, as_int: bool
    ) -> mavlink2.MAVLink_message:
        """MISSION_ITEM_INT (``as_int``) or MISSION_ITEM of this item at ``seq``."""
        if as_int:
            return mavlink2.MAVLink_mission_item_int_message(
                *target, seq, self.frame, self.command, int(current), self.autocontinue,
                *self.params, self.x, self.y, self.z, mission_type,
            )  # fmt: skip
        scale = 1e-7 if self.frame in _GLOBAL_FRAMES else 1.0
        return mavlink2.MAVLink_mission_item_message(
            *target, seq, self.frame, self.command, int(current), self.autocontinue,
            *self.params, self.x * scale, self.y * scale, self.z, mission_type,
        )  # fmt: skip


def home_item(home: HomeLocation) -> MissionItem:
    """ArduPilot's item 0: a waypoint at home, altitude AMSL."""
    return MissionItem(
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        mavlink2.MAV_FRAME_GLOBAL,
        x=int(round(home.latitude_deg * 1e7)),
        y=int(round(home.longitude_deg * 1e7)),
        z=home.altitude_m,
    )


@dataclass
class _Upload:
    source: tuple[int, int]
    count: int
    next_seq: int
    received: list[MissionItem]
    last_receive: float
    last_request: float


Send = Callable[[mavlink2.MAVLink_message], None]
Text = Callable[[int, str], None]


class MissionItemProtocol:
    """The transfer state machine of one mission type (see the module docstring).

    ``send`` and ``text`` queue a message and a STATUSTEXT; ``home`` gives ArduPilot's
    item 0; ``validate(items)`` (optional) says why a complete upload is refused, as the
    fence loader does (MAV_MISSION_ERROR and the text); ``on_change`` is told when the
    stored list changed.
    """

    def __init__(
        self,
        mission_type: int,
        autopilot: Autopilot,
        send: Send,
        text: Text,
        home: Callable[[], HomeLocation],
        validate: Callable[[list[MissionItem]], str | None] | None = None,
        on_change: Callable[[], None] | None = None,
    ) -> None:
        self.mission_type = mission_type
        self._ap = autopilot
        self._send = send
        self._text = text
        self._home = home
        self._validate = validate
        self._on_change = on_change or (lambda: None)
        self.items: list[MissionItem] = []
        self._upload: _Upload | None = None
        self.current_seq = 0
        """Index of the item being executed (``MissionItemProtocol`` numbering)."""

    # ------------------------------------------------------------------ numbering

    @property
    def _home_slot(self) -> bool:
        return (
            self._ap is Autopilot.ARDUPILOT
            and self.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
        )

    @property
    def count(self) -> int:
        """MISSION_COUNT's ``count``: ArduPilot's waypoints include home at 0."""
        return len(self.items) + (1 if self._home_slot else 0)

    @property
    def first_seq(self) -> int:
        """Sequence number of the first item flown (1 with ArduPilot's home, else 0)."""
        return 1 if self._home_slot else 0

    def item_at(self, seq: int) -> MissionItem | None:
        """The item with sequence number ``seq`` (ArduPilot's 0: home), or ``None``."""
        if self._home_slot:
            if seq == 0:
                return home_item(self._home())
            seq -= 1
        return self.items[seq] if 0 <= seq < len(self.items) else None

    @property
    def receiving(self) -> bool:
        return self._upload is not None

    # ------------------------------------------------------------------ messages

    def _ack(self, target: tuple[int, int], result: int) -> None:
        self._send(mavlink2.MAVLink_mission_ack_message(*target, result, self.mission_type))

    def _request(self, now: float) -> None:
        upload = self._upload
        assert upload is not None
        upload.last_request = now
        target = upload.source
        if self._ap is Autopilot.PX4:
            message = mavlink2.MAVLink_mission_request_int_message(
                *target, upload.next_seq, self.mission_type
            )
        else:
            message = mavlink2.MAVLink_mission_request_message(
                *target, upload.next_seq, self.mission_type
            )
        self._send(message)

    def handle_count(self, message: mavlink2.MAVLink_message, now: float) -> None:
        source = (message.get_srcSystem(), message.get_srcComponent())
        if self._upload is not None and self._upload.source != source:
            self._ack(source, mavlink2.MAV_MISSION_DENIED)
            return
        count = int(message.count)
        if count - (1 if self._home_slot and count > 0 else 0) > MAX_ITEMS:
            self._ack(source, mavlink2.MAV_MISSION_NO_SPACE)
            self._text(mavlink2.MAV_SEVERITY_WARNING, f"Only {MAX_ITEMS} items are supported")
            self._upload = None
            return
        self._upload = _Upload(source, count, 0, [], now, now)
        if self._home_slot:  # ArduPilot mission.truncate(count): the list shrinks now
            keep = max(0, count - (1 if self._home_slot else 0))
            if len(self.items) > keep:
                self.items = self.items[:keep]
                self._on_change()
        if count == 0:
            self._complete(now)
            return
        self._request(now)

    def handle_item(self, message: mavlink2.MAVLink_message, now: float) -> None:
        source = (message.get_srcSystem(), message.get_srcComponent())
        upload = self._upload
        if upload is None:
            return  # no upload in progress: an item out of the blue is dropped
        if message.seq != upload.next_seq:
            self._ack(source, mavlink2.MAV_MISSION_INVALID_SEQUENCE)
            return
        if source != upload.source:
            self._ack(source, mavlink2.MAV_MISSION_DENIED)
            return
        item = MissionItem.from_message(message)
        problem = self._check_item(item)
        if problem is not None:
            self._ack(source, problem)
            self._upload = None
            return
        upload.received.append(item)
        upload.last_receive = now
        upload.next_seq += 1
        if (
            self._ap is Autopilot.ARDUPILOT
            and self.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
        ):
            self._store_partial(upload)  # the fence and rally loaders write at the end
        if upload.next_seq >= upload.count:
            self._complete(now)
        else:
            self._request(now)

    def _store_partial(self, upload: _Upload) -> None:
        """ArduPilot: each item goes to storage at once (home's slot 0 is not stored)."""
        seq = upload.next_seq - 1
        if self._home_slot:
            if seq == 0:
                return
            seq -= 1
        item = upload.received[-1]
        if seq < len(self.items):
            self.items[seq] = item
        else:
            self.items.append(item)
        self._on_change()

    def _check_item(self, item: MissionItem) -> int | None:
        """A MAV_MISSION_RESULT refusing ``item``, or ``None``."""
        if self.mission_type == mavlink2.MAV_MISSION_TYPE_FENCE:
            if item.command not in FENCE_COMMANDS:
                return mavlink2.MAV_MISSION_UNSUPPORTED
        elif self.mission_type == mavlink2.MAV_MISSION_TYPE_RALLY:
            if item.command not in RALLY_COMMANDS:
                return mavlink2.MAV_MISSION_UNSUPPORTED
        elif item.command in FENCE_COMMANDS or item.command in RALLY_COMMANDS:
            return mavlink2.MAV_MISSION_UNSUPPORTED
        if item.frame not in _ACCEPTED_FRAMES:
            return mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
        if item.frame in _GLOBAL_FRAMES and (
            abs(item.x) > 900_000_000 or abs(item.y) > 1_800_000_000
        ):
            return mavlink2.MAV_MISSION_INVALID_PARAM5_X
        if not all(math.isfinite(p) or math.isnan(p) for p in item.params) or math.isinf(item.z):
            return mavlink2.MAV_MISSION_INVALID_PARAM7
        return None

    def _complete(self, now: float) -> None:
        upload = self._upload
        assert upload is not None
        self._upload = None
        received = upload.received[1:] if self._home_slot and upload.received else upload.received
        problem = self._validate(received) if self._validate else None
        if problem is not None:
            self._text(mavlink2.MAV_SEVERITY_WARNING, problem)
            self._ack(upload.source, mavlink2.MAV_MISSION_ERROR)
            return
        self.items = list(received)
        self.current_seq = self.first_seq
        self._on_change()
        if (
            self._ap is Autopilot.ARDUPILOT
            and self.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
        ):
            self._text(mavlink2.MAV_SEVERITY_INFO, "Flight plan received")
        self._ack(upload.source, mavlink2.MAV_MISSION_ACCEPTED)

    def _download_source(self, message: mavlink2.MAVLink_message) -> tuple[int, int] | None:
        """The requester of a download, or None when an upload is in progress (DENIED)."""
        source = (message.get_srcSystem(), message.get_srcComponent())
        if self._upload is not None:
            self._ack(source, mavlink2.MAV_MISSION_DENIED)
            return None
        return source

    def handle_request_list(self, message: mavlink2.MAVLink_message) -> None:
        source = self._download_source(message)
        if source is None:
            return
        self._send(mavlink2.MAVLink_mission_count_message(*source, self.count, self.mission_type))

    def handle_request(self, message: mavlink2.MAVLink_message) -> None:
        """MISSION_REQUEST_INT (answered MISSION_ITEM_INT) or MISSION_REQUEST (MISSION_ITEM)."""
        source = self._download_source(message)
        if source is None:
            return
        item = self.item_at(int(message.seq))
        if item is None:
            if self._ap is Autopilot.ARDUPILOT:
                self._send(
                    mavlink2.MAVLink_mission_count_message(*source, self.count, self.mission_type)
                )
            self._ack(source, mavlink2.MAV_MISSION_ERROR)
            return
        as_int = message.get_type() == "MISSION_REQUEST_INT"
        current = (
            self.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
            and message.seq == self.current_seq
        )
        self._send(item.message(int(message.seq), source, self.mission_type, current, as_int))

    def handle_clear_all(self, message: mavlink2.MAVLink_message) -> None:
        source = (message.get_srcSystem(), message.get_srcComponent())
        if self._upload is not None:
            self._ack(source, mavlink2.MAV_MISSION_ERROR)
            return
        self.items = []
        self.current_seq = self.first_seq
        self._on_change()
        self._ack(source, mavlink2.MAV_MISSION_ACCEPTED)

    def update(self, now: float) -> None:
        """Repeat a request left unanswered; cancel an upload that went silent."""
        upload = self._upload
        if upload is None:
            return
        timeout, retry = (5.0, 0.25) if self._ap is Autopilot.PX4 else (8.0, 1.0)
        if now - upload.last_receive > timeout:
            self._upload = None
            if (
                self._ap is Autopilot.ARDUPILOT
                and self.mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
            ):
                self._text(mavlink2.MAV_SEVERITY_WARNING, "Mission upload timeout")
            self._ack(upload.source, mavlink2.MAV_MISSION_OPERATION_CANCELLED)
            return
        if now - upload.last_request > retry:
            self._request(now)

    def replace_items(self, items: list[MissionItem]) -> None:
        """Store ``items`` directly (a vehicle's configuration, tests)."""
        self.items = [replace(item) for item in items]
        self.current_seq = self.first_seq
        self._on_change()
