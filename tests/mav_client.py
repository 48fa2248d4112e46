"""A ground station for in-process tests of the vehicle side: pymavlink encodes and parses,
real UDP on loopback carries."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.mavlink.codec import parse_datagram
from sitl_bridge.mavlink.vehicle import VehicleServer


class Client:
    """A ground station on its own socket: pymavlink encodes and parses, UDP carries."""

    def __init__(self, server: VehicleServer, vehicle: int, sysid: int = 255):
        self.server = server
        self.to = server.address(vehicle)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.mav = mavlink.MAVLink(None, sysid, 190)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.to)

    def exchange(self, msg) -> list:
        """Send, let the vehicle side act, and return what came back."""
        self.send(msg)
        deadline = time.monotonic() + 2.0
        while (
            self.server.stats()["datagrams_received"] == self._seen and time.monotonic() < deadline
        ):
            self.server.poll()
        return self.read()

    def read(self) -> list:
        out = []
        self.sock.settimeout(0.2)
        try:
            while True:
                data = self.sock.recv(65535)
                out += parse_datagram(data)[0]
        except TimeoutError:
            pass
        return out

    @property
    def _seen(self) -> int:
        return self._rx

    def command(self, cmd: int, *p: float, as_int: bool = True, target: int = 1, frame: int = 3):
        p = (*p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
        if as_int:
            msg = self.mav.command_int_encode(target, 1, frame, cmd, 0, 0, p[0], p[1], p[2],
                                              p[3], int(p[4]), int(p[5]), p[6])  # fmt: skip
        else:
            msg = self.mav.command_long_encode(target, 1, cmd, 0, *p)
        self._rx = self.server.stats()["datagrams_received"]
        replies = self.exchange(msg)
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return acks[0].result if acks else None, replies


def run_with_mode_switches(
    scenario, switches=((12, 20.0), (15, 60.0)), vehicle: int = 1, sysid: int = 250, **run_kw
):
    """Fly ``scenario`` on kinematic over mavlink while a ground station (its own UDP socket,
    ``sysid``, allowed) switches ``vehicle``'s mode at simulated times: ``switches`` are
    ``(custom_mode, time_s)``, by default LOITER at 20 s and GUIDED again at 60 s, as
    QGroundControl would. Returns the run's result and ``{mode: simulated time sent}``."""
    from sitl_bridge.runner import run

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, sysid, 190)
    sent: dict[int, float] = {}

    def at(t: float) -> None:
        for mode, when in switches:
            if t >= when and mode not in sent:
                sent[mode] = t
                msg = mav.set_mode_encode(vehicle, 1, mode)
                gcs.sendto(msg.pack(mav), ("127.0.0.1", port))

    try:
        options = {"gcs": [f"udpin:127.0.0.1:{port}"], "allow_sysids": (sysid,)}
        result = run(scenario, "kinematic", link="mavlink", progress=at, link_options=options,
                     **run_kw)  # fmt: skip
    finally:
        gcs.close()
    return result, sent
