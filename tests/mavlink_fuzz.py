"""Random MAVLink input for the emulator's fuzz test: garbage datagrams and well-framed
messages of the types the vehicle handles, with random field values.

Field values are drawn per wire field: often a value that steers into a handler (target
the vehicle or broadcast, a handled command, a known parameter name, a supported type
mask), otherwise anything the field's C type can hold, including NaN and infinities in
floats.  Everything is packed by pymavlink, so the frames are valid MAVLink 2 (correct
length and CRC) and reach the handlers.
"""

from __future__ import annotations

import math
import re
import struct

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # MAVLink 2, whatever mavutil chose

_INT_RANGES = {
    "b": (-(2**7), 2**7 - 1),
    "B": (0, 2**8 - 1),
    "h": (-(2**15), 2**15 - 1),
    "H": (0, 2**16 - 1),
    "i": (-(2**31), 2**31 - 1),
    "I": (0, 2**32 - 1),
    "q": (-(2**63), 2**63 - 1),
    "Q": (0, 2**64 - 1),
}
_SPECIAL_FLOATS = (0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 4.0, 6.0, 9.0, 21196.0, 1e6, -1e6, 3e9, 1e30,
                   math.nan, math.inf, -math.inf)  # fmt: skip
"""Floats worth hitting often: flags, mode numbers, the force-disarm magic, intervals."""
_MESSAGE_IDS = (0, 1, 24, 30, 32, 33, 74, 148, 193, 242, 245, 9999)
"""Message ids for the message-interval and request-message commands' ``param1``."""
_INTERVALS = (-1.0, 0.0, 1.0, 5_000.0, 100_000.0, 1e6, 3e9, 1e30, -math.inf, math.nan)
"""``param2`` of MAV_CMD_SET_MESSAGE_INTERVAL: disable, default, fast, slow, absurd."""
_MESSAGE_COMMANDS = (510, 511, 512)  # GET/SET_MESSAGE_INTERVAL, REQUEST_MESSAGE
# Copter velocity masks, then Rover's (velocity + yaw rate, velocity, yaw, yaw rate), position
# (3576), position + velocity, acceleration (3135), force, others.
_TYPE_MASKS = (0x0DC7, 0x09C7, 0x05C7, 0x05E7, 0x0DE7, 0x09FF, 0x05FF, 0x0DF8, 0x0DC0, 0x0C3F,
               0x0E3F, 0x0000, 0xFFFF)  # fmt: skip
_ATTITUDE_MASKS = (0x07, 0x38, 0x40, 0x80, 0x47, 0x00, 0xFF)
"""SET_ATTITUDE_TARGET masks: rates ignored, attitude ignored, throttle ignored, ..."""
_FTP_OPCODES = (1, 2, 3, 4, 5, 15, 6, 7, 128, 129, 0, 255)
_FTP_PATHS = (b"@PARAM/param.pck", b"@PARAM/param.pck?withdefaults=1", b"/", b"@SYS/x")
_FIELD = re.compile(r"(\d*)([a-zA-Z])")


class MessageFuzzer:
    """Draws random, well-framed messages of ``kinds`` for a vehicle with ``system_id``."""

    def __init__(
        self,
        rng: np.random.Generator,
        kinds: frozenset[str],
        commands: frozenset[int],
        param_names: tuple[str, ...],
        system_id: int = 1,
    ) -> None:
        self.rng = rng
        self.classes = [
            getattr(mavlink, f"MAVLink_{kind.lower()}_message") for kind in sorted(kinds)
        ]
        self.commands = sorted(commands)
        self.param_names = [name.encode() for name in param_names]
        self.system_id = system_id
        self.packer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    # ------------------------------------------------------------------ values

    def _pick(self, choices):
        return choices[int(self.rng.integers(len(choices)))]

    def _integer(self, code: str) -> int:
        low, high = _INT_RANGES[code]
        if self.rng.random() < 0.3:
            return self._pick((0, 1, low, high, max(low, -1)))
        return int(
            self.rng.integers(
                low, high, endpoint=True, dtype=np.uint64 if code == "Q" else np.int64
            )
        )

    def _float(self, code: str) -> float:
        if self.rng.random() < 0.5:
            return float(self._pick(_SPECIAL_FLOATS + _MESSAGE_IDS + tuple(range(30))))
        raw = self.rng.bytes(4 if code == "f" else 8)
        return struct.unpack("<f" if code == "f" else "<d", raw)[0]

    def _chars(self, length: int) -> bytes:
        if self.rng.random() < 0.6:
            return self._pick(self.param_names)
        return self.rng.bytes(int(self.rng.integers(0, length + 1)))

    def _value(self, name: str, code: str, count: int):
        if code == "s":
            return self._chars(count)
        if count > 1:
            return [self._value(name, code, 1) for _ in range(count)]
        steered = self.rng.random() < 0.8
        if steered and name == "target_system":
            return self._pick((0, self.system_id, self.system_id))
        if steered and name == "target_component":
            return self._pick((0, 1))
        if steered and name == "command":
            return self._pick(self.commands)
        if steered and name == "type_mask":
            return self._pick(_ATTITUDE_MASKS if code == "B" else _TYPE_MASKS)
        if steered and name in ("seq", "count"):
            return int(self.rng.integers(0, 6))
        if steered and name in ("coordinate_frame", "frame"):
            return self._pick((1, 7, 8, 9, 12))
        if steered and name in ("req_stream_id", "mission_type", "param_index", "start_stop"):
            return int(self.rng.integers(-1 if name == "param_index" else 0, 13))
        if steered and name == "base_mode":
            return self._pick((0, 1, 129, 217))
        if code in "fd":
            return self._float(code)
        return self._integer(code)

    # ------------------------------------------------------------------ frames

    def _ftp_payload(self) -> list[int]:
        """A FILE_TRANSFER_PROTOCOL payload: header with a plausible opcode, size, offset."""
        path = self._pick(_FTP_PATHS)
        opcode = self._pick(_FTP_OPCODES)
        size = len(path) if opcode == 4 else int(self.rng.integers(0, 256))
        offset = self._pick((0, 1, 239, 4096, 2**31, int(self.rng.integers(0, 2**32))))
        header = struct.pack("<HBBBBBBI", int(self.rng.integers(0, 2**16)), self._pick((0, 1, 7)),
                             opcode, size, 0, 0, 0, offset)  # fmt: skip
        body = path if opcode == 4 else self.rng.bytes(int(self.rng.integers(0, 240)))
        return list((header + body).ljust(251, b"\0")[:251])

    def message(self):
        """One random message object of a handled type."""
        cls = self._pick(self.classes)
        codes = _FIELD.findall(cls.unpacker.format.lstrip("<"))
        values = {
            name: self._value(name, code, int(count or 1))
            for name, (count, code) in zip(cls.ordered_fieldnames, codes, strict=True)
        }
        if cls.msgname == "FILE_TRANSFER_PROTOCOL" and self.rng.random() < 0.8:
            values["payload"] = self._ftp_payload()
            values["target_network"] = 0
        if values.get("command") in _MESSAGE_COMMANDS and self.rng.random() < 0.8:
            # A message id and an interval (COMMAND_INT params are floats too).
            values["param1"] = float(self._pick(_MESSAGE_IDS))
            values["param2"] = self._pick(_INTERVALS)
        return cls(**values)

    def frame(self) -> bytes:
        """One packed frame, from a random sender (mostly a GCS, sometimes the vehicle itself)."""
        self.packer.srcSystem = self._pick(
            (255, 255, 255, 254, self.system_id, int(self.rng.integers(0, 256)))
        )
        self.packer.srcComponent = int(self.rng.integers(0, 256))
        self.packer.seq = int(self.rng.integers(0, 256))
        return self.message().pack(self.packer)

    def garbage(self) -> bytes:
        """One hostile datagram: noise, a truncated, corrupted or MAVLink-looking frame, or
        a frame behind noise."""
        kind = int(self.rng.integers(0, 6))
        if kind == 0:
            return self.rng.bytes(int(self.rng.integers(0, 300)))
        good = bytearray(self.frame())
        if kind == 1:  # truncated
            return bytes(good[: int(self.rng.integers(1, len(good)))])
        if kind == 2:  # bad CRC
            good[-1 - int(self.rng.integers(0, 2))] ^= 0xFF
            return bytes(good)
        if kind == 3:  # a byte flipped anywhere after the magic
            good[int(self.rng.integers(1, len(good)))] ^= int(self.rng.integers(1, 256))
            return bytes(good)
        if kind == 4:  # valid magic, random header and body (MAVLink 2 or 1)
            return self._pick((b"\xfd", b"\xfe")) + self.rng.bytes(int(self.rng.integers(0, 280)))
        return self.rng.bytes(int(self.rng.integers(0, 20))) + bytes(good)  # noise first
