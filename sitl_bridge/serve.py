"""``sitl-bridge serve``: only the vehicle side, like an ArduPilot SITL swarm.

The world flies the scenario's aircraft in real time (times ``realtime``); every vehicle is a
MAVLink system on its own UDP endpoint (``base_port + 10 k`` on ``bind_host``) and on every
``gcs`` endpoint, and obeys whoever commands it (an external planner, ``sitl-bridge plan``, or a
ground station). Nobody tells this side the plan, so its referee judges from the passes alone: a
target is engaged when ``required`` distinct vehicles pass within the capture radius within the
simultaneity tolerance of each other. It runs until stopped (Ctrl-C) or ``max_time_s``."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sitl_bridge.clock import Clock
from sitl_bridge.mavlink.codec import PLANNER_SYSID, EndpointURL, TlogWriter, wait_readable
from sitl_bridge.mavlink.signing import Signing, describe_refusals
from sitl_bridge.mavlink.vehicle import VehicleServer
from sitl_bridge.ports import VehiclePort
from sitl_bridge.scenario import Scenario
from sitl_bridge.world.referee import Pass
from sitl_bridge.world.world import World


@dataclass(frozen=True)
class ServeResult:
    end_time_s: float
    engaged: tuple[tuple[int, tuple[Pass, ...]], ...]
    passes: tuple[Pass, ...]
    faults: tuple[tuple[int, float], ...]
    stats: dict[str, int]
    interrupted: bool


def serve(
    scenario: Scenario,
    backend: str = "jsbsim",
    realtime: float = 1.0,
    gcs: Sequence[str] = (),
    base_port: int = 14560,
    bind_host: str = "127.0.0.1",
    tlog: str | os.PathLike[str] | None = None,
    announce: Callable[[str], None] = print,
    stop: threading.Event | None = None,
    max_time_s: float | None = None,
    allow_sysids: Sequence[int] = (),
    signing_key: bytes | None = None,
) -> ServeResult:
    """Serve until ``stop`` is set, ``max_time_s`` of simulated time, or KeyboardInterrupt
    (Ctrl-C: the result says ``interrupted``; the sockets are closed and the .tlog complete).
    ``signing_key``: MAVLink 2 signing (every frame out signed; only correctly signed, fresh
    frames acted on, whatever their sysid)."""
    from sitl_bridge.runspec import check_number  # the bounds every way in has

    realtime = check_number("realtime", realtime)
    if max_time_s is not None:
        max_time_s = check_number("max_time_s", max_time_s)
    world = World(scenario, backend)
    writer = TlogWriter(tlog) if tlog is not None else None
    try:
        server = VehicleServer(
            world,
            gcs,
            writer,
            base_port,
            bind_host,
            (PLANNER_SYSID, *allow_sysids),
            None if signing_key is None else Signing(signing_key),
        )
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    for vid, ep in server.endpoints.items():
        host, port = ep.address
        announce(f"vehicle {vid}: sysid {vid} compid 1 at udp {host}:{port} "
                 f"(connect with udpout:{host}:{port})")  # fmt: skip
    for ep, url in zip(server.gcs, gcs, strict=True):
        announce(f"ground stations: {url} (from udp {ep.address[0]}:{ep.address[1]})")
    if bind_host not in ("127.0.0.1", "localhost", "::1") and signing_key is None:
        announce(f"warning: the vehicles listen on {bind_host}, beyond this machine, without "
                 "message signing: anyone who can reach it and use an allowed sysid can command "
                 "them")  # fmt: skip
    for url in gcs:
        parsed = EndpointURL.parse(url)
        if (parsed.mode == "udpin" and parsed.host not in ("127.0.0.1", "localhost", "::1")
                and signing_key is None):  # fmt: skip
            announce(f"warning: the ground-station endpoint {url} listens beyond this machine, "
                     "without message signing: anyone who can reach it and use an allowed "
                     "sysid can command the vehicles")  # fmt: skip
    if signing_key is None:
        announce(f"commands accepted from sysids {sorted(server.allowed_sysids)}")
    else:
        announce("message signing on: only correctly signed commands are obeyed")
    announce(f"serving {len(server.endpoints)} vehicles ({world.name}, {realtime:g}x real time); "
             "Ctrl-C ends")  # fmt: skip
    dt = scenario.planner.control_period_s
    clock = Clock(realtime)  # the one scheduler: here the wall clock at a factor
    endpoints = server.all_endpoints()

    def answer(timeout_s: float) -> None:  # while waiting: commands and requests, at once
        wait_readable(endpoints, timeout_s)
        server.poll()

    vehicles = VehiclePort(world, server)  # the vehicle port alone
    interrupted = False
    try:
        try:
            while not (stop is not None and stop.is_set()):
                if max_time_s is not None and vehicles.time_s >= max_time_s - 1e-9:
                    break
                vehicles.begin_step()
                clock.wait_until(vehicles.time_s + dt, answer)
                vehicles.take_in()
                vehicles.advance(dt)
        except KeyboardInterrupt:
            interrupted = True
        server.close()
        if writer is not None:
            writer.close()
    except BaseException:  # an error, or a (second) signal while closing: no half .tlog
        server.close()
        if writer is not None:
            writer.abort()  # complete or absent
        raise
    ref = world.referee
    return ServeResult(
        world.time_s, tuple(ref.untasked()), tuple(ref.passes),
        tuple((f.vehicle, f.time_s) for f in world.faults), server.stats(), interrupted,
    )  # fmt: skip


def describe(result: ServeResult) -> str:
    lines = [f"served {result.end_time_s:.1f} s of simulated time; {len(result.passes)} passes "
             f"over targets"]  # fmt: skip
    for target, passes in result.engaged:
        times = [p.time_s for p in passes]
        lines.append(
            f"target {target}: engaged by vehicles {', '.join(str(p.vehicle) for p in passes)} "
            f"at {max(times):.2f} s (spread {max(times) - min(times):.3f} s, max miss "
            f"{max(p.miss_m for p in passes):.1f} m)"
        )
    if result.faults:
        lines.append("faults: " + ", ".join(f"{v}@{t:.1f}s" for v, t in result.faults))
    st = result.stats
    line = f"link: {st.get('commands', 0)} commands handled"
    if "signing_accepted" in st:
        line += "; " + describe_refusals(st)
    else:
        line += f"; ignored {st.get('rejected', 0)} from sysids not allowed"
    if st.get("peers_dropped") or st.get("addresses_dropped"):
        line += (f"; forgot {st['peers_dropped']} peers and {st['addresses_dropped']} source "
                 "addresses (tables full)")  # fmt: skip
    lines.append(line)
    if "tlog_skipped_datagrams" in st:
        lines.append(f"tlog: {st['tlog_skipped_datagrams']} datagrams arrived with junk or "
                     f"refused frames, {st['tlog_skipped_bytes']} bytes not logged")  # fmt: skip
    return "\n".join(lines)
