"""MAVLink FTP (FILE_TRANSFER_PROTOCOL): the read side a ground station's parameter
download uses.

ArduPilot (``libraries/GCS_MAVLink/GCS_FTP.cpp``) serves its parameters as the virtual
file ``@PARAM/param.pck`` (``libraries/AP_Filesystem/AP_Filesystem_Param.cpp``), which
MAVProxy and Mission Planner fetch before falling back to PARAM_REQUEST_LIST.  The
emulator serves that file (ArduPilot flavour) with OpenFileRO, ReadFile, BurstReadFile,
TerminateSession and ResetSessions, in ArduPilot's packed format: a header (magic 0x671b,
or 0x671c with ``?withdefaults=1``; parameter count twice), then per parameter a type
byte (1 int8, 2 int16, 3 int32, 4 float; bit 4 set when a default follows), a byte
``(characters stored - 1) << 4 | characters shared with the previous name``, the
characters after the shared ones, the value (and the default), little-endian; an entry never crosses a 256-byte
boundary (zero padding before it).

Every other file is FileNotFound, every other operation UnknownCommand; PX4 has no
``@PARAM`` file, so there the parameter download's open fails at once and the client
falls back to PARAM_REQUEST_LIST without waiting for a timeout.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.mavlink_params import ParamTable, ParamType

__all__ = ["FtpServer", "pack_params"]

OP_TERMINATE, OP_RESET, OP_LIST, OP_OPEN_RO, OP_READ = 1, 2, 3, 4, 5
OP_BURST_READ = 15
OP_ACK, OP_NAK = 128, 129
ERR_FAIL, ERR_EOF, ERR_UNKNOWN, ERR_NOT_FOUND, ERR_INVALID_SESSION = 1, 6, 7, 10, 4
_DATA = 239
_HEADER = struct.Struct("<HBBBBBBI")
_BURST_CHUNKS = 32
"""Chunks sent for one BurstReadFile before the client asks for more."""

_TYPES = {
    ParamType.INT8: (1, "<b"),
    ParamType.UINT8: (1, "<b"),
    ParamType.INT16: (2, "<h"),
    ParamType.INT32: (3, "<i"),
    ParamType.REAL32: (4, "<f"),
}


def pack_params(table: ParamTable, with_defaults: bool) -> bytes:
    """``@PARAM/param.pck`` of ``table`` (see the module docstring)."""
    out = bytearray(
        struct.pack("<HHH", 0x671C if with_defaults else 0x671B, len(table), len(table))
    )
    previous = b""
    for name in table.names:
        spec = table.spec(name)
        code, fmt = _TYPES[spec.param_type]
        raw = name.encode("ascii")
        common = 0  # characters shared with the previous name (at least one is stored)
        while common < min(len(raw) - 1, len(previous), 15) and raw[common] == previous[common]:
            common += 1
        value = table.get(name)
        default = spec.default
        has_default = with_defaults and value != default
        cast = (lambda v: int(v)) if code != 4 else float  # noqa: E731 - a one-line cast
        body = struct.pack(fmt, cast(value)) + (
            struct.pack(fmt, cast(default)) if has_default else b""
        )
        entry = (
            bytes([code | (0x10 if has_default else 0), ((len(raw) - common - 1) << 4) | common])
            + raw[common:]
            + body
        )
        if len(out) // 256 != (len(out) + len(entry) - 1) // 256:
            out += bytes(256 - len(out) % 256)  # pad: no entry crosses a 256-byte boundary
        out += entry
        previous = raw
    return bytes(out)


@dataclass
class _Session:
    number: int
    data: bytes


class FtpServer:
    """One vehicle's FTP server; :meth:`handle` returns the replies to a request."""

    def __init__(self, params: ParamTable, serve_params: bool) -> None:
        self._params = params
        self._serve_params = serve_params
        self._session: _Session | None = None

    def _reply(
        self,
        request: tuple,
        opcode: int,
        data: bytes = b"",
        offset: int | None = None,
        burst_complete: int = 0,
    ) -> bytes:
        seq, session, req_opcode, _size, _rq, _burst, _pad, req_offset = request
        header = _HEADER.pack(
            (seq + 1) & 0xFFFF, session, opcode, len(data), req_opcode, burst_complete, 0,
            req_offset if offset is None else offset,
        )  # fmt: skip
        return (header + data).ljust(251, b"\0")

    def _nak(self, request: tuple, error: int) -> bytes:
        return self._reply(request, OP_NAK, bytes([error]))

    def _open(self, request: tuple, path: bytes) -> list[bytes]:
        name = path.split(b"\0", 1)[0].decode("ascii", errors="replace")
        base, _, query = name.partition("?")
        if not (self._serve_params and base == "@PARAM/param.pck"):
            return [self._nak(request, ERR_NOT_FOUND)]
        data = pack_params(self._params, with_defaults="withdefaults=1" in query.split("&"))
        number = request[1]
        self._session = _Session(number, data)
        return [self._reply(request, OP_ACK, struct.pack("<I", len(data)))]

    def _read(self, request: tuple, burst: bool) -> list[bytes]:
        session = self._session
        if session is None or session.number != request[1]:
            return [self._nak(request, ERR_INVALID_SESSION)]
        size = min(max(request[3], 1), _DATA)
        offset = request[7]
        chunks = []
        for _ in range(_BURST_CHUNKS if burst else 1):
            if offset >= len(session.data):
                break
            chunks.append((session.data[offset : offset + size], offset))
            offset += len(chunks[-1][0])
        if not chunks:
            return [self._reply(request, OP_NAK, bytes([ERR_EOF]), offset, int(burst))]
        last = len(chunks) - 1
        return [
            self._reply(request, OP_ACK, chunk, at, int(burst and k == last))
            for k, (chunk, at) in enumerate(chunks)
        ]

    def handle(self, message: mavlink2.MAVLink_message) -> list[bytes]:
        """Payloads (251 bytes) of the FILE_TRANSFER_PROTOCOL replies to ``message``."""
        payload = bytes(message.payload).ljust(251, b"\0")
        request = _HEADER.unpack(payload[: _HEADER.size])
        opcode = request[2]
        data = payload[_HEADER.size : _HEADER.size + min(request[3], _DATA)]
        if opcode == OP_OPEN_RO:
            return self._open(request, data)
        if opcode in (OP_READ, OP_BURST_READ):
            return self._read(request, opcode == OP_BURST_READ)
        if opcode in (OP_TERMINATE, OP_RESET):
            self._session = None
            return [self._reply(request, OP_ACK)]
        if opcode == OP_LIST:
            return [self._nak(request, ERR_NOT_FOUND)]
        return [self._nak(request, ERR_UNKNOWN)]
