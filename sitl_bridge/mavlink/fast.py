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
from collections.abc import Callable
from dataclasses import dataclass
from operator import itemgetter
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
    wire: Callable[[tuple[Any, ...]], Any]  # encode arguments -> wire order (one call)
    cls: type  # the decoded message's class (a tuple of the fields and the source)


_DEFS: dict[int, _Def] = {}
DEFS = _DEFS  # msgid -> definition, of the messages looked up so far (hot paths read it)
_HEAD = struct.Struct("<BBBBBBHB")  # a MAVLink 2 header after its 0xFD
_CRC = struct.Struct("<H")


def _definition(msgid: int) -> _Def | None:
    d = _DEFS.get(msgid)
    if d is None:
        cls = mavlink.mavlink_map.get(msgid)
        if cls is None or any(cls.array_lengths):
            return None
        orders = tuple(cls.orders)
        inverse = [0] * len(orders)
        for i, pos in enumerate(orders):
            inverse[pos] = i
        wire = itemgetter(*inverse) if len(inverse) > 1 else (lambda v: (v[0],))
        body = struct.Struct(cls.unpacker.format)
        index = {n: i for i, n in enumerate(cls.ordered_fieldnames)}
        d = _Def(
            cls.msgname, msgid, bytes([cls.crc_extra]), body, orders, index, wire,
            _message_class(cls.msgname, msgid, index, body),
        )  # fmt: skip
        _DEFS[msgid] = d
    return d


def field_index(msgid: int) -> dict[str, int]:
    """Positions of the fields in what :func:`decode` returns for ``msgid``."""
    d = _definition(msgid)
    if d is None:
        raise ValueError(f"message {msgid} has array fields: not on the fast path")
    return d.index


def float_fields(msgid: int) -> tuple[int, ...]:
    """Positions of the float fields in what :func:`decode` returns for ``msgid`` (the ones
    that can hold NaN or infinity)."""
    d = _definition(msgid)
    if d is None:
        raise ValueError(f"message {msgid} has array fields: not on the fast path")
    return tuple(i for i, code in enumerate(_codes(d.body.format)) if code[-1] in "fd")


def packer(msgid: int) -> Callable[..., bytes]:
    """:func:`pack` for one message, with its definition bound (the hot paths' version): a
    function of ``mav`` and the message's fields (a wrong number of them is a TypeError),
    written for the message so that its fields go to ``struct`` in wire order without a
    tuple in between."""
    d = _definition(msgid)
    if d is None:
        raise ValueError(f"message {msgid} has array fields: not on the fast path")
    n = len(d.orders)
    inverse = [0] * n
    for i, pos in enumerate(d.orders):
        inverse[pos] = i
    args = ", ".join(f"a{i}" for i in range(n))
    wire = ", ".join(f"a{inverse[k]}" for k in range(n))
    src = (
        f"def pack_{d.name.lower()}(mav, {args}):\n"
        f"    payload = body_pack({wire}).rstrip(ZERO) or ZERO\n"
        "    seq = mav.seq\n"
        "    mav.seq = (seq + 1) & 0xFF\n"
        "    body = head_pack(len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent,"
        f" {msgid & 0xFFFF}, {msgid >> 16}) + payload\n"
        "    return MAGIC + body + crc_pack(mcrf4xx(body + extra))\n"
    )
    scope = {"body_pack": d.body.pack, "head_pack": _HEAD.pack, "crc_pack": _CRC.pack,
             "mcrf4xx": mcrf4xx, "extra": d.crc_extra, "ZERO": b"\x00",
             "MAGIC": b"\xfd"}  # fmt: skip
    exec(src, scope)  # (only names and numbers of pymavlink's own dialect go into it)
    return scope[f"pack_{d.name.lower()}"]


def pack(mav: Any, msgid: int, *values: float) -> bytes:
    """One MAVLink 2 frame of ``msgid`` from system ``mav`` (a pymavlink ``MAVLink``, whose
    sequence number it takes and advances). ``values`` in the order of pymavlink's
    ``<name>_encode`` arguments."""
    d = _DEFS.get(msgid) or _definition(msgid)
    if d is None:
        raise ValueError(f"message {msgid} has array fields: not on the fast path")
    if len(values) != len(d.orders):
        raise ValueError(f"message {msgid} has {len(d.orders)} fields, got {len(values)}")
    payload = d.body.pack(*d.wire(values)).rstrip(b"\x00") or b"\x00"
    seq = mav.seq
    mav.seq = (seq + 1) & 0xFF
    head = _HEAD.pack(
        len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent, msgid & 0xFFFF, msgid >> 16
    )
    body = head + payload
    return b"\xfd" + body + _CRC.pack(mcrf4xx(body + d.crc_extra))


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


def _message_class(name: str, msgid: int, index: dict[str, int], body: struct.Struct) -> type:
    """A tuple of the fields (wire order) and the source (sysid, compid) with pymavlink's
    accessors: ``get_type``, ``get_srcSystem``, ``get_srcComponent``, ``get_msgId`` and the
    fields as attributes (char arrays as str), each read in C (no ``__getattr__``)."""
    n = len(index)
    chars = {i for i, code in enumerate(_codes(body.format)) if code[-1] in "sc"}
    attrs: dict[str, Any] = {"__slots__": ()}
    for field_name, i in index.items():
        if i in chars:
            attrs[field_name] = property(lambda self, i=i: _text(self[i]))
        else:
            attrs[field_name] = property(itemgetter(i))
    attrs["get_type"] = lambda self: name
    attrs["get_msgId"] = lambda self: msgid
    attrs["get_srcSystem"] = lambda self: self[n]
    attrs["get_srcComponent"] = lambda self: self[n + 1]
    attrs["__repr__"] = lambda self: (
        f"{name}({', '.join(f'{k}={getattr(self, k)!r}' for k in index)})"
    )
    return type(f"Fast_{name}", (tuple,), attrs)


def _codes(fmt: str) -> list[str]:
    """The struct codes of ``fmt``, one per field (a count kept with its code: ``16s``)."""
    out, num = [], ""
    for c in fmt.lstrip("<>=!@"):
        if c.isdigit():
            num += c
        else:
            out.append(num + c)
            num = ""
    return out


def _text(v: bytes) -> str:
    return v.split(b"\x00", 1)[0].decode("ascii", "replace")


Message = tuple  # a decoded fast-path message: an instance of a class of :func:`_message_class`


def message(frame: bytes) -> Any | None:
    """:func:`decode` as a message object with pymavlink's accessors (None: not on the fast
    path, or corrupt)."""
    got = decode(frame)
    if got is None:
        return None
    msgid, sysid, compid, fields = got
    return _DEFS[msgid].cls((*fields, sysid, compid))
