"""MAVLink 2 message signing on the vehicle side, as ArduPilot does it.

ArduPilot (``libraries/GCS_MAVLink/GCS_Signing.cpp``) keeps one 32-byte key and a 48-bit
timestamp (10 us units since 2015-01-01) in its storage and activates them at boot
(``load_signing_key``) or when a SETUP_SIGNING arrives (``handle_setup_signing``; a key
and timestamp of all zeros turns signing off).  With a key set:

* every frame sent is signed (MAVLINK_SIGNING_FLAG_SIGN_OUTGOING), each signature's
  timestamp one more than the last;
* a frame received must carry a signature that matches (the first 6 bytes of
  SHA-256(key + header + payload + CRC + link id + timestamp), the C library's
  ``mavlink_signature_check``) with a timestamp newer than the last one of its
  (link id, system, component) stream, or, for a new stream, not more than a minute
  older than the vehicle's timestamp; the vehicle's timestamp follows the newest one
  accepted;
* anything else, unsigned or wrongly signed, is dropped, except RADIO_STATUS and RADIO
  (``accept_unsigned_callback``; ArduPilot also accepts everything on its USB channel 0,
  which the emulator, all UDP, does not have).  A SETUP_SIGNING must therefore itself be
  signed with the current key to change it.

The timestamp also follows the clock (ArduPilot's ``update_signing_timestamp`` at GPS
time): :meth:`Signing.set_unix_time`.  The key is never logged or repr'd here.
"""

from __future__ import annotations

import hashlib
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = [
    "EPOCH_2015",
    "SigningCounters",
    "Signing",
    "load_key",
    "signing_timestamp",
]

EPOCH_2015 = 1_420_070_400
"""Unix time of 2015-01-01, the origin of signing timestamps."""

_UNSIGNED_OK = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})
_SIGNED_FLAG = mavlink2.MAVLINK_IFLAG_SIGNED
_ONE_MINUTE = 60 * 100_000


def signing_timestamp(unix_seconds: float) -> int:
    """The signing timestamp (10 us units since 2015) of a Unix time."""
    return max(0, int((unix_seconds - EPOCH_2015) * 100_000))


@dataclass
class SigningCounters:
    """What signing did with the frames received (mutable, for tests and logs)."""

    accepted: int = 0
    unsigned_accepted: int = 0
    rejected_unsigned: int = 0
    rejected_bad_signature: int = 0
    rejected_replay: int = 0

    @property
    def rejected(self) -> int:
        return self.rejected_unsigned + self.rejected_bad_signature + self.rejected_replay


@dataclass
class Signing:
    """The vehicle's key, timestamp and stream timestamps; :attr:`counters` says what
    happened to the frames checked."""

    key: bytes | None = field(default=None, repr=False)
    timestamp: int = 0
    counters: SigningCounters = field(default_factory=SigningCounters)
    _streams: dict[tuple[int, int, int], int] = field(default_factory=dict, repr=False)

    @property
    def active(self) -> bool:
        return self.key is not None

    def set_key(self, key: bytes, timestamp: int) -> None:
        """Use ``key`` from ``timestamp`` on (all zeros: signing off), as SETUP_SIGNING."""
        if len(key) != 32:
            raise ValueError("a signing key has 32 bytes")
        if not any(key) and timestamp == 0:
            self.key = None
            return
        self.key = bytes(key)
        self.timestamp = max(self.timestamp, int(timestamp))
        self._streams.clear()

    def set_unix_time(self, unix_seconds: float) -> None:
        """Raise the timestamp to the clock's (never lowers it)."""
        self.timestamp = max(self.timestamp, signing_timestamp(unix_seconds))

    def check(self, message: mavlink2.MAVLink_message) -> bool:
        """Whether a received message may be acted upon (counts the outcome)."""
        if self.key is None:
            return True
        frame = bytes(message.get_msgbuf())
        signed = frame[:1] == b"\xfd" and len(frame) >= 13 + 12 and frame[2] & _SIGNED_FLAG
        if not signed:
            if message.get_msgId() in _UNSIGNED_OK:
                self.counters.unsigned_accepted += 1
                return True
            self.counters.rejected_unsigned += 1
            return False
        if hashlib.sha256(self.key + frame[:-6]).digest()[:6] != frame[-6:]:
            if message.get_msgId() in _UNSIGNED_OK:
                self.counters.unsigned_accepted += 1
                return True
            self.counters.rejected_bad_signature += 1
            return False
        link_id = frame[-13]
        low, high = struct.unpack("<IH", frame[-12:-6])
        stamp = low | (high << 32)
        stream = (link_id, message.get_srcSystem(), message.get_srcComponent())
        last = self._streams.get(stream)
        if (last is not None and stamp <= last) or (
            last is None and stamp + _ONE_MINUTE < self.timestamp
        ):
            self.counters.rejected_replay += 1
            return False
        self._streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        self.counters.accepted += 1
        return True

    def configure_packer(self, packer: mavlink2.MAVLink, link_id: int) -> None:
        """Make ``packer`` sign with this key (or stop signing), sharing the timestamp."""
        state = packer.signing
        if self.key is None:
            state.secret_key = None
            state.sign_outgoing = False
            return
        state.secret_key = self.key
        state.sign_outgoing = True
        state.link_id = link_id & 0xFF
        state.timestamp = max(state.timestamp, self.timestamp)

    def after_send(self, packer: mavlink2.MAVLink) -> None:
        """Keep one timestamp across the links: the newest any packer used."""
        self.timestamp = max(self.timestamp, packer.signing.timestamp)


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte key in the file at ``path``: 64 hex digits, or else a passphrase whose
    SHA-256 is the key (what MAVProxy's ``signing setup PASSPHRASE`` uses).  Errors name
    the file, never its contents."""
    try:
        raw = Path(path).read_bytes()
    except OSError as error:
        raise ValueError(f"signing key file {str(path)!r}: {error.strerror}") from None
    text = raw.strip()
    if not text:
        raise ValueError(f"signing key file {str(path)!r} is empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()
