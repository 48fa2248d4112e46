"""MAVLink 2 framing shared by both sides: the ArduPilot dialect, UDP endpoints with the counters
lockstep needs, endpoint URLs, datagram parsing that never raises, and the .tlog writer.

Every MAVLink message travels in UDP datagrams on loopback (several messages of one sender may
share a datagram, as ArduPilot's own UDP links do); a datagram is parsed on its own, so a
truncated or corrupt one cannot disturb the next. Both MAVLink 1 and 2 frames are accepted."""

from __future__ import annotations

import math
import os
import select
import socket
import struct
from collections.abc import Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["mavlink"]

# ArduPlane's mode numbers (custom_mode)
MODE_RTL = 11
MODE_LOITER = 12
MODE_GUIDED = 15
MODE_NAMES = {MODE_RTL: "RTL", MODE_LOITER: "LOITER", MODE_GUIDED: "GUIDED"}

PLANNER_SYSID = 255
PLANNER_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190

# .tlog stamps: simulated time from this fixed epoch (2026-01-01T00:00:00Z), so a replay runs
# at the flight's own pace and two runs of one scenario give the same file.
TLOG_EPOCH_S = 1_767_225_600

MAX_DATAGRAM = 65_535


def new_mav(sysid: int, compid: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder for one system (its own sequence numbers)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


def parse_datagram(data: bytes) -> tuple[list[mavlink.MAVLink_message], int]:
    """The well-formed messages in one datagram, and how many bad frames or bytes it had.
    Never raises: random, truncated and bit-flipped input yields no message."""
    parser = mavlink.MAVLink(None, 0, 0)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # a corrupt frame pymavlink does not catch itself
        return [], 1
    good = [m for m in msgs if m.get_type() != "BAD_DATA"]
    bad = len(msgs) - len(good) + (1 if parser.buf_len() else 0)
    return good, bad


def finite(*values: float) -> bool:
    isfinite = math.isfinite
    for v in values:  # noqa: SIM110 (a loop: no generator on the hot path)
        if not (isinstance(v, (int, float)) and isfinite(v)):
            return False
    return True


# --------------------------------------------------------------------------- endpoints

Address = tuple[str, int]


@dataclass(frozen=True)
class EndpointURL:
    """``udpout:HOST:PORT`` (send to HOST:PORT from a port of our own; replies come back to it)
    or ``udpin:HOST:PORT`` (listen on HOST:PORT; whoever sends to it is answered)."""

    mode: str
    host: str
    port: int

    @classmethod
    def parse(cls, text: str) -> EndpointURL:
        mode, _, rest = text.partition(":")
        host, _, port = rest.rpartition(":")
        if mode not in ("udpout", "udpin") or not host or not port.isdigit():
            raise ValueError(f"{text!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
        p = int(port)
        if not (0 < p < 65536 or (mode == "udpin" and p == 0)):
            raise ValueError(f"{text!r}: port must be 1-65535")
        try:
            socket.getaddrinfo(host, p, socket.AF_INET, socket.SOCK_DGRAM)
        except OSError:
            raise ValueError(f"{text!r}: unknown host {host!r}") from None
        return cls(mode, host, p)

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


MAX_ADDRESSES = 256  # per endpoint: the per-address traffic counters kept (strangers' evicted)


class Endpoint:
    """One UDP socket with the traffic counters lockstep needs (datagrams by address).

    Every table a stranger can add to is bounded: ``peers`` holds ``max_peers`` (announced
    ground stations), ``rx`` and ``tx`` (datagrams by address) :data:`MAX_ADDRESSES`. When one
    is full the least recently heard entry goes first, never a pinned address (:meth:`pin`: the
    planner side of a run), a kept peer (an allowed system's) or the fixed peer; ``dropped``
    counts what was evicted, and ``rx_datagrams``/``tx_datagrams`` the totals."""

    def __init__(self, bind: Address, fixed_peer: Address | None = None, max_peers: int = 8):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        try:
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.address: Address = self.sock.getsockname()
        self.fixed_peer = fixed_peer
        # who has announced itself (udpin): address -> kept (an allowed system's peer is kept
        # before another's when the table is full), in order of last announcement
        self.peers: dict[Address, bool] = {}
        self.max_peers = max_peers
        self.max_addresses = MAX_ADDRESSES
        self.pinned: set[Address] = set()
        self.tx: dict[Address, int] = {}  # in order of last use (least recent first)
        self.rx: dict[Address, int] = {}
        self.tx_bytes = 0
        self.rx_bytes = 0
        self.tx_datagrams = 0
        self.rx_datagrams = 0
        self.send_errors = 0
        self.peers_dropped = 0
        self.addresses_dropped = 0

    def pin(self, *addresses: Address) -> None:
        """Never evict these addresses' counters (lockstep counts on them)."""
        self.pinned.update(addresses)

    def _kept(self, addr: Address) -> bool:
        return addr in self.pinned or addr == self.fixed_peer or self.peers.get(addr, False)

    def _trim(self, table: dict[Address, int]) -> None:
        while len(table) > self.max_addresses:
            drop = next((a for a in table if not self._kept(a)), None)
            if drop is None:  # all kept (never with the defaults): the oldest
                drop = next(iter(table))
            del table[drop]
            self.addresses_dropped += 1

    def destinations(self) -> list[Address]:
        if self.fixed_peer is not None:
            return [self.fixed_peer]
        return list(self.peers)

    def send(self, data: bytes, to: Address) -> None:
        try:
            self.sock.sendto(data, to)
        except OSError:  # a full buffer or an unreachable peer: UDP may lose it
            self.send_errors += 1
            return
        tx = self.tx
        tx[to] = tx.pop(to, 0) + 1
        if len(tx) > self.max_addresses:
            self._trim(tx)
        self.tx_bytes += len(data)
        self.tx_datagrams += 1

    def receive(self, limit: int | None = None) -> list[tuple[bytes, Address]]:
        """What has arrived (never blocks); at most ``limit`` datagrams (lockstep knows how
        many it is owed, and reading no further saves the call that finds the socket empty)."""
        out: list[tuple[bytes, Address]] = []
        rx = self.rx
        recvfrom = self.sock.recvfrom
        while limit is None or len(out) < limit:
            try:
                data, addr = recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:  # ICMP port unreachable, reported on a later call
                continue
            except OSError:  # the socket itself is broken: nothing more to read
                return out
            rx[addr] = rx.pop(addr, 0) + 1
            if len(rx) > self.max_addresses:
                self._trim(rx)
            self.rx_bytes += len(data)
            self.rx_datagrams += 1
            out.append((data, addr))
        return out

    def add_peer(self, addr: Address, keep: bool = True) -> None:
        """``addr`` announced itself (a HEARTBEAT): it gets what this endpoint streams. The
        table holds ``max_peers``; when full, the longest-silent peer that is not ``keep`` goes
        first, so a flood of strangers cannot push out the planner."""
        if self.fixed_peer is not None:
            return
        self.peers.pop(addr, None)
        self.peers[addr] = keep
        while len(self.peers) > self.max_peers:
            drop = next((a for a, k in self.peers.items() if not k), next(iter(self.peers)))
            self.peers.pop(drop)
            self.peers_dropped += 1

    def close(self) -> None:
        self.sock.close()


def open_endpoint(url: EndpointURL, bind_host: str = "127.0.0.1") -> Endpoint:
    if url.mode == "udpin":
        return Endpoint((url.host, url.port))
    return Endpoint((bind_host, 0), fixed_peer=(socket.gethostbyname(url.host), url.port))


def wait_readable(endpoints: Iterable[Endpoint], timeout_s: float) -> None:
    socks = [e.sock for e in endpoints]
    if socks:
        select.select(socks, [], [], max(timeout_s, 0.0))


# --------------------------------------------------------------------------- .tlog


class TlogWriter:
    """Every datagram as MAVLink's .tlog: each frame after an 8-byte big-endian timestamp in
    microseconds since the Unix epoch (here :data:`TLOG_EPOCH_S` plus simulated time). Written
    to a hidden temporary file beside the target and renamed into place by :meth:`close`, so the
    file is complete or absent; :meth:`abort` removes the temporary file."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from sitl_bridge.outputs import AtomicFile

        self._file = AtomicFile(path, buffering=1 << 20)  # refuses a FIFO, a device, a link
        self.path = self._file.path
        self._pack = struct.Struct(">Q").pack
        self.frames = 0

    def write(self, sim_time_s: float, data: bytes) -> None:
        """``data``: one datagram (it may hold several frames: each gets its own stamp)."""
        stamp = self._pack(round((TLOG_EPOCH_S + sim_time_s) * 1e6))
        for frame in split_frames(data):
            self._file.write(stamp + frame)
            self.frames += 1

    def close(self) -> None:
        """Complete the file (:class:`~sitl_bridge.outputs.OutputError` when it cannot be, a
        full disk for one; then nothing is left)."""
        if not self._file.closed:
            self._file.commit()

    def abort(self) -> None:
        self._file.abort()


def split_frames(data: bytes) -> list[bytes]:
    """The MAVLink frames of a well-formed datagram, by their length fields (v1 0xFE, v2 0xFD
    with the signature flag); what does not fit that framing ends the list (see
    :func:`frames_of`)."""
    return frames_of(data)[0]


def frames_of(data: bytes) -> tuple[list[bytes], bool]:
    """:func:`split_frames`, and whether the frames were the whole datagram."""
    out, i, n = [], 0, len(data)
    while i + 2 <= n:
        magic, length = data[i], data[i + 1]
        if magic == 0xFD:
            size = 10 + length + 2 + (13 if i + 2 < n and data[i + 2] & 0x01 else 0)
        elif magic == 0xFE:
            size = 6 + length + 2
        else:
            break
        if i + size > n:
            break
        out.append(data[i : i + size])
        i += size
    return out, i == n
