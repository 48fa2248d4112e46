"""MAVLink 2 message signing: who may command a vehicle is whoever holds the shared key.

A signed frame has the ``incompat_flags`` bit 0x01 set (covered by the CRC) and 13 more bytes:
the link id, a 48-bit timestamp in 10 microsecond units since 2015-01-01, and the first 6 bytes
of SHA-256(secret key + the frame up to and including the timestamp) (MAVLink's signing
specification, as pymavlink and ArduPilot implement it).

A :class:`Signing` is one side's state: it signs what the side sends and checks what it
receives, in two steps. :meth:`Signing.verify` checks the signature (stateless);
:meth:`Signing.fresh` then checks the timestamp against the last one accepted from the same
stream (link id, sysid, compid) *by the same receiver* (``scope``): the vehicle that would act
on the frame, so that a frame replayed to another of its endpoints (a ground-station port) is
still a replay, while one heartbeat sent to every vehicle is fresh at each. A stream not seen
before is accepted only if its timestamp is at most one minute behind this side's own, and no
timestamp more than a day ahead of the wall clock is ever accepted (a 48-bit stamp adopted
from a wrong clock would wrap this side's own). So a capture replays nothing once it is a
minute old; within a minute of a restart (the stream table is not kept on disk) it could.

The timestamp this side signs with is the wall clock, but always at least one more than the
last one used (or the newest one accepted), so every stream is strictly increasing.

Unlike pymavlink (which records a stream's timestamp before it checks the signature), a frame
with a wrong signature changes nothing here, so forged frames cannot block a stream."""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from sitl_bridge.mavlink.codec import frames_of, mavlink
from sitl_bridge.mavlink.fast import mcrf4xx

SIGNING_EPOCH_S = 1_420_070_400  # 2015-01-01T00:00:00Z
NEW_STREAM_WINDOW = 6_000_000  # one minute, in 10 microsecond units
MAX_AHEAD = 8_640_000_000  # a day: no timestamp further ahead of the wall clock is accepted
KEY_FILE_MAX_BYTES = 4096
SIGNED = 0x01  # incompat_flags bit
MAX_STREAMS = 4096  # accepted (correctly signed) streams remembered


class SigningKeyError(ValueError):
    """The key file cannot be used (missing, unreadable, or not 64 hexadecimal digits)."""


def read_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte secret key in ``path``: 64 hexadecimal digits on one line (``openssl rand
    -hex 32``). Raises :class:`SigningKeyError` with a one-line reason."""
    p = Path(path)
    try:
        if not p.is_file():
            raise SigningKeyError(f"{p}: not a file")
        with p.open("rb") as f:
            raw = f.read(KEY_FILE_MAX_BYTES + 1)
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if len(raw) > KEY_FILE_MAX_BYTES:
        raise SigningKeyError(f"{p}: too large for a key file (expected 64 hex digits)")
    try:
        text = raw.decode("ascii").strip()
    except UnicodeDecodeError:
        raise SigningKeyError(f"{p}: expected 64 hexadecimal digits on one line") from None
    if len(text) != 64 or any(c not in "0123456789abcdefABCDEF" for c in text):
        raise SigningKeyError(
            f"{p}: expected 64 hexadecimal digits on one line (a 32-byte key, e.g. from "
            f"'openssl rand -hex 32'), found {len(text)} characters"
        )
    key = bytes.fromhex(text)
    if key == bytes(32):
        raise SigningKeyError(f"{p}: the key is all zeros, which is no secret (make one with "
                              "'openssl rand -hex 32')")  # fmt: skip
    return key


def key_readable_by_others(path: str | os.PathLike[str]) -> bool:
    """Whether the key file's mode lets the group or others read it."""
    try:
        return bool(os.stat(path).st_mode & 0o044)
    except OSError:
        return False


def wall_timestamp(now_s: float | None = None) -> int:
    """The signing timestamp of a wall-clock time (10 microsecond units since 2015)."""
    now = time.time() if now_s is None else now_s
    return max(0, int((now - SIGNING_EPOCH_S) * 1e5))


_CRC_EXTRA: dict[int, bytes] = {}


def _crc_extra(msgid: int) -> bytes | None:
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        cls = mavlink.mavlink_map.get(msgid)
        if cls is None:
            return None
        extra = _CRC_EXTRA[msgid] = bytes([cls.crc_extra])
    return extra


@dataclass
class SigningStats:
    signed: int = 0  # frames this side signed
    accepted: int = 0  # received frames with a right signature and a fresh timestamp
    unsigned: int = 0  # received frames without a signature (MAVLink 1 included)
    bad_signature: int = 0
    replayed: int = 0  # right signature, but not newer than the stream's last
    streams_dropped: int = 0  # streams forgotten (the least recently heard) to stay bounded

    def counts(self) -> dict[str, int]:
        """The counters as ``signing_<name>`` (how a side's stats report them)."""
        return {f"signing_{k}": v for k, v in vars(self).items()}


def describe_refusals(stats: Mapping[str, int]) -> str:
    """What a side refused, from its stats (:meth:`SigningStats.counts`' keys)."""
    return (f"refused {stats['signing_unsigned']} unsigned, {stats['signing_bad_signature']} "
            f"wrongly signed and {stats['signing_replayed']} replayed frames")  # fmt: skip


class Signing:
    """One side's signing state (see the module's description). ``clock``: wall time, s."""

    def __init__(
        self, key: bytes, link_id: int = 0, clock: Callable[[], float] = time.time
    ) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")
        if not any(key):
            raise ValueError("a MAVLink signing key of all zeros is no secret")
        if not 0 <= link_id <= 255:
            raise ValueError("link_id is 0-255")
        self.key = bytes(key)
        self.link_id = link_id
        self.clock = clock
        self.timestamp = wall_timestamp(clock())
        self.streams: dict[tuple[object, int, int, int], int] = {}
        self.stats = SigningStats()

    # ------------------------------------------------------------------ out
    def _next_timestamp(self) -> int:
        self.timestamp = max(self.timestamp + 1, wall_timestamp(self.clock()))
        return self.timestamp

    def sign_frame(self, frame: bytes) -> bytes:
        """``frame`` (an unsigned MAVLink 2 frame) signed: the flag set, the CRC redone and the
        signature appended. Anything else (MAVLink 1, already signed) is returned as it is."""
        if len(frame) < 12 or frame[0] != 0xFD or frame[2] & SIGNED:
            return frame
        msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        extra = _crc_extra(msgid)
        if extra is None:
            return frame
        end = 10 + frame[1]
        head = bytes((0xFD, frame[1], frame[2] | SIGNED)) + frame[3:end]
        crc = mcrf4xx(head[1:] + extra)
        body = head + struct.pack("<H", crc) + struct.pack("<BQ", self.link_id,
                                                           self._next_timestamp())[:7]  # fmt: skip
        self.stats.signed += 1
        return body + hashlib.sha256(self.key + body).digest()[:6]

    def sign(self, data: bytes) -> bytes:
        """A datagram with every frame signed."""
        frames, whole = frames_of(data)
        if not whole:  # not ours to mend: sent as it is (the receiver refuses it)
            return data
        return b"".join(self.sign_frame(f) for f in frames)

    # ------------------------------------------------------------------ in
    def verify(self, frame: bytes) -> tuple[int, int, int, int] | None:
        """``(link_id, sysid, compid, timestamp)`` of a correctly signed frame, None (counted)
        for an unsigned or wrongly signed one. Changes no state: freshness is :meth:`fresh`'s."""
        st = self.stats
        if len(frame) < 25 or frame[0] != 0xFD or not frame[2] & SIGNED:
            st.unsigned += 1
            return None
        if len(frame) != 25 + frame[1]:
            st.bad_signature += 1
            return None
        expected = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, frame[-6:]):
            st.bad_signature += 1
            return None
        return frame[-13], frame[5], frame[6], int.from_bytes(frame[-12:-6], "little")

    def fresh(self, signed: tuple[int, int, int, int], scope: object = None) -> bool:
        """Whether a verified frame (:meth:`verify`'s answer) is fresh at receiver ``scope``,
        and if so, remember it (counted either way)."""
        link_id, sysid, compid, stamp = signed
        stream = (scope, link_id, sysid, compid)
        last = self.streams.get(stream)
        wall = wall_timestamp(self.clock())
        own = max(self.timestamp, wall)
        if (
            (last is not None and stamp <= last)
            or (last is None and stamp + NEW_STREAM_WINDOW < own)
            or stamp > wall + MAX_AHEAD
        ):
            self.stats.replayed += 1
            return False
        if last is None and len(self.streams) >= MAX_STREAMS:
            self.streams.pop(next(iter(self.streams)))  # the least recently heard
            self.stats.streams_dropped += 1
        self.streams.pop(stream, None)
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        self.stats.accepted += 1
        return True

    def check(self, frame: bytes, scope: object = None) -> bool:
        """:meth:`verify` and :meth:`fresh` in one (for a receiver that is one system)."""
        signed = self.verify(frame)
        return signed is not None and self.fresh(signed, scope)

    def verified_frames(self, data: bytes) -> list[tuple[bytes, tuple[int, int, int, int]]]:
        """The correctly signed frames of a datagram with :meth:`verify`'s answer (a datagram
        that is not cleanly framed counts as one frame with a bad signature for the rest)."""
        frames, whole = frames_of(data)
        if not whole:
            self.stats.bad_signature += 1
        out = []
        for f in frames:
            signed = self.verify(f)
            if signed is not None:
                out.append((f, signed))
        return out

    def accepted_frames(self, data: bytes, scope: object = None) -> list[bytes]:
        """The frames of a datagram that are correctly signed and fresh at ``scope``."""
        return [f for f, signed in self.verified_frames(data) if self.fresh(signed, scope)]
