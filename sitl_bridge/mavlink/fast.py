"""A fast path for the few MAVLink messages that flow at 10 Hz per vehicle.

pymavlink builds a Python object per message and parses byte by byte: about 25 microseconds a
message, which at 30-40 messages a second per vehicle in a lockstep run hundreds of times faster
than real time costs more than the simulation. Here the same wire format (MAVLink 2 frames,
trailing-zero truncation, CRC-16/MCRF4XX with the dialect's CRC extra) is written and read with
one ``struct`` call, from the message definitions of pymavlink's ArduPilot dialect itself; the
tests check every message both ways against pymavlink. Only messages without array fields take
this path; everything else goes through pymavlink. Frames are built unsigned; a signed frame is
decoded with its signature left to :mod:`sitl_bridge.mavlink.signing` to check."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

from pymavlink.generator.mavcrc import x25crc

from sitl_bridge.mavlink.codec import mavlink

try:  # what pymavlink itself uses when it is there: MAVLink's CRC-16/MCRF4XX
    from fastcrc.crc16 import mcrf4xx
except ImportError:  # pragma: no cover

    def mcrf4xx(data: bytes, crc: int = 0xFFFF) -> int:
        c = x25crc()
        c.crc = crc
        c.accumulate(data)
        return c.crc


@dataclass(frozen=True)
class _Def:
    name: str
    msgid: int
    crc_extra: bytes
    body: struct.Struct
    orders: tuple[int, ...]  # fieldnames[i] is at ordered position orders[i]
    index: dict[str, int]  # field name -> position in the decoded (wire-ordered) tuple


_DEFS: dict[int, _Def] = {}


def _definition(msgid: int) -> _Def | None:
    d = _DEFS.get(msgid)
    if d is None:
        cls = mavlink.mavlink_map.get(msgid)
        if cls is None or any(cls.array_lengths):
            return None
        d = _Def(
            cls.msgname, msgid, bytes([cls.crc_extra]), struct.Struct(cls.unpacker.format),
            tuple(cls.orders), {n: i for i, n in enumerate(cls.ordered_fieldnames)},
        )  # fmt: skip
        _DEFS[msgid] = d
    return d


def field_index(msgid: int) -> dict[str, int]:
    """Positions of the fields in what :func:`decode` returns for ``msgid``."""
    d = _definition(msgid)
    if d is None:
        raise ValueError(f"message {msgid} has array fields: not on the fast path")
    return d.index


def pack(mav: Any, msgid: int, *values: float) -> bytes:
    """One MAVLink 2 frame of ``msgid`` from system ``mav`` (a pymavlink ``MAVLink``, whose
    sequence number it takes and advances). ``values`` in the order of pymavlink's
    ``<name>_encode`` arguments."""
    d = _definition(msgid)
    if d is None:
        raise ValueError(f"message {msgid} has array fields: not on the fast path")
    if len(values) != len(d.orders):
        raise ValueError(f"message {msgid} has {len(d.orders)} fields, got {len(values)}")
    ordered: list[Any] = [0] * len(values)
    for i, pos in enumerate(d.orders):
        ordered[pos] = values[i]
    payload = d.body.pack(*ordered).rstrip(b"\x00") or b"\x00"
    seq = mav.seq
    mav.seq = (seq + 1) & 0xFF
    head = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent,
        msgid & 0xFFFF, msgid >> 16,
    )  # fmt: skip
    crc = mcrf4xx(head[1:] + payload + d.crc_extra)
    return head + payload + struct.pack("<H", crc)


def decode(frame: bytes) -> tuple[int, int, int, tuple[Any, ...]] | None:
    """``(msgid, sysid, compid, fields in wire order)`` of one MAVLink 2 frame whose message is
    on the fast path and whose CRC is right; None otherwise (pymavlink's turn). A signature is
    not checked here."""
    if len(frame) < 12 or frame[0] != 0xFD or frame[2] & ~0x01:  # an unknown incompat flag
        return None
    plen = frame[1]
    if len(frame) != 12 + plen + (13 if frame[2] & 0x01 else 0):
        return None
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    d = _DEFS.get(msgid) or _definition(msgid)
    if d is None:
        return None
    end = 10 + plen
    crc = mcrf4xx(frame[1:end] + d.crc_extra)
    if crc != frame[end] | (frame[end + 1] << 8):
        return None
    payload = frame[10:end]
    if plen > d.body.size:
        return None
    if plen < d.body.size:
        payload = payload + bytes(d.body.size - plen)
    return msgid, frame[5], frame[6], d.body.unpack(payload)


class Message:
    """A decoded fast-path message with pymavlink's accessors (``get_type``, ``get_srcSystem``,
    ``get_srcComponent``, ``get_msgId`` and the fields as attributes; char arrays as str)."""

    __slots__ = ("_d", "_f", "_src")

    def __init__(self, d: _Def, src: tuple[int, int], fields: tuple[Any, ...]) -> None:
        self._d, self._src, self._f = d, src, fields

    def __getattr__(self, name: str) -> Any:
        try:
            v = self._f[self._d.index[name]]
        except KeyError:
            raise AttributeError(name) from None
        if isinstance(v, bytes):
            return v.split(b"\x00", 1)[0].decode("ascii", "replace")
        return v

    def get_type(self) -> str:
        return self._d.name

    def get_msgId(self) -> int:  # noqa: N802 (pymavlink's names)
        return self._d.msgid

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._src[0]

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src[1]


def message(frame: bytes) -> Message | None:
    """:func:`decode` as a :class:`Message` (None: not on the fast path, or corrupt)."""
    got = decode(frame)
    if got is None:
        return None
    msgid, sysid, compid, fields = got
    return Message(_DEFS[msgid], (sysid, compid), fields)
