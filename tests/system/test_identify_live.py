"""``sitl-bridge identify --connect``: model (1) of a live fixed-wing over MAVLink, against a
real ``sitl-bridge serve`` subprocess on loopback UDP; the fitting alone, without a simulator;
a scenario's ``identified:`` type."""

from __future__ import annotations

import math
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from planners.model import TYPE1
from sitl_bridge.cli import main
from sitl_bridge.identify.fitting import SAMPLE_HZ, Track, fit_heading, fit_speed, model_heading
from sitl_bridge.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
REALTIME = 40.0  # serve's speed-up: the client keeps to the vehicle's own clock

ONE_PLANE = """\
name: one-plane
seed: 1
vehicles:
  - {{id: 1, type: {vtype}, x_m: 0, y_m: 0, heading_deg: 45, speed_mps: 135, altitude_m: 1000}}
targets:
  - {{id: 1, x_m: 30000, y_m: 30000, required: 1}}
{extra}"""


def _default_sigint() -> None:
    """In the child: Ctrl-C as a terminal gives it, even when the tests run in a background
    job (which ignores SIGINT and passes that on)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Proc:
    """A subprocess whose stdout lines we can wait for."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        self.p = subprocess.Popen(
            [sys.executable, "-m", "sitl_bridge.cli", *args], cwd=cwd, env=ENV,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=_default_sigint,
        )  # fmt: skip
        self.lines: list[str] = []
        self.sel = selectors.DefaultSelector()
        self.sel.register(self.p.stdout, selectors.EVENT_READ)

    def wait_for(self, text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.lines:
                if text in line:
                    return line
            if self.sel.select(0.1):
                line = self.p.stdout.readline()
                if not line:
                    break
                self.lines.append(line.rstrip("\n"))
        raise AssertionError(f"no {text!r} in {self.lines} (stderr: {self.stderr_now()})")

    def stderr_now(self) -> str:
        return "" if self.p.poll() is None else self.p.stderr.read()

    def finish(self, timeout_s: float) -> tuple[int, str, str]:
        out, err = self.p.communicate(timeout=timeout_s)
        return self.p.returncode, "\n".join([*self.lines, out]), err

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        for f in (self.p.stdout, self.p.stderr):
            f.close()


def serve(tmp_path: Path, backend: str = "kinematic", vtype: str = "type1", extra: str = "",
          realtime: float = REALTIME) -> tuple[Proc, str]:  # fmt: skip
    scen = tmp_path / "one.yaml"
    scen.write_text(ONE_PLANE.format(vtype=vtype, extra=extra))
    # a ground-station port of its own (the command line refuses port 0 there: nobody would
    # know where to send), so that nothing goes to a real ground station's 14550
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        gcs_port = probe.getsockname()[1]
    proc = Proc(["serve", str(scen), "--backend", backend, "--realtime", f"{realtime:g}",
                 "--base-port", "0", "--gcs", f"udpin:127.0.0.1:{gcs_port}"],
                tmp_path)  # fmt: skip
    line = proc.wait_for("connect with udpout:", 60.0)
    return proc, line.split("connect with ")[1].rstrip(")")


@pytest.fixture
def served(tmp_path):
    proc, url = serve(tmp_path)
    yield url
    proc.stop()


def identify_cli(tmp_path: Path, url: str, *opts: str) -> Proc:
    return Proc(["identify", "--connect", url, "--sysid", "1", "--out",
                 str(tmp_path / "plane.yaml"), *opts], tmp_path)  # fmt: skip


# ------------------------------------------------------------------ the fitting, no simulator


def _model_track(alpha: float, rate: float, step: float) -> Track:
    n = round(8.0 * SAMPLE_HZ) + 1  # long enough to see both the rate limit and the lag
    t = np.arange(n) / SAMPLE_HZ
    tr = Track("heading", 1000.0, (50.0 + step) % 360.0, 135.0, t, np.full(n, 50.0),
               np.full(n, 135.0), np.full(n, 1000.0))  # fmt: skip
    tr.heading_deg = model_heading(tr, alpha, rate) % 360.0
    return tr


def test_fitting_recovers_model1_from_its_own_tracks():
    """The fitting alone (what both identifications share): model (1)'s own step responses
    give back its parameters, with the in-process grid and with the live one."""
    tracks = [_model_track(0.8, 15.0, s) for s in (10.0, -90.0)]
    a, w, rms = fit_heading(tracks)
    # grid of 3 rounds; measured 0.0063, 0.031 and 0.052 (2026-12-16, this test with -s)
    assert abs(a - 0.8) < 0.013 and abs(w - 15.0) < 0.07 and rms < 0.11
    a, w, rms = fit_heading(tracks, (0.05, 3.0), (7.5, 22.5), rounds=5)
    # measured 0.00034, 0.0069 and 0.0118 (2026-12-16, this test with -s)
    assert abs(a - 0.8) < 0.0007 and abs(w - 15.0) < 0.014 and rms < 0.025
    t = np.arange(401) / SAMPLE_HZ
    sp = 121.0 + (148.0 - 121.0) * (1 - np.exp(-0.21 * t))
    tr = Track("speed", 1000.0, 0.0, 148.0, t, np.zeros_like(t), sp, np.full_like(t, 1000.0))
    av, rms_v = fit_speed([tr])
    assert abs(av - 0.21) < 1e-10 and rms_v < 1e-10  # measured 2.8e-14, 6.1e-13 (2026-12-16)


# ------------------------------------------------------------------ errors, quickly


def test_no_answer_is_one_clear_error(tmp_path, capsys):
    # a port nobody serves
    assert main(["identify", "--connect", "udpout:127.0.0.1:9", "--sysid", "3",
                 "--timeout-s", "0.5", "--out", str(tmp_path / "x.yaml")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.strip() == (
        "error: identify: no heartbeat from sysid 3 at udpout:127.0.0.1:9 within 0.5 s"
    )
    assert not (tmp_path / "x.yaml").exists()


@pytest.mark.parametrize(
    ("opts", "message"),
    [
        (["--connect", "udpout:127.0.0.1:9"], "--connect needs --sysid N"),
        (["--connect", "tcp:1:2", "--sysid", "1"], "--connect: 'tcp:1:2': expected udpout"),
        (["--connect", "udpout:127.0.0.1:9", "--sysid", "0"], "--sysid must be 1..250"),
        (["--sysid", "1"], "--sysid goes with --connect URL"),
        (["--connect", "udpout:127.0.0.1:9", "--sysid", "1", "--v-min-mps", "20"],
         "give both --v-min-mps and --v-max-mps"),
        (["--connect", "udpout:127.0.0.1:9", "--sysid", "1", "--p3", "-1"],
         "--p3 values must be in (0, 200]"),
        (["f16", "--connect", "udpout:127.0.0.1:9", "--sysid", "1"], "it takes no AIRFRAME"),
    ],
)  # fmt: skip
def test_bad_live_options(capsys, opts, message):
    assert main(["identify", *opts]) == 2
    assert message in capsys.readouterr().err


# ------------------------------------------------------------------ identified types in scenarios


def _write_type(path: Path, **over) -> None:
    data = {"identified_over": "mavlink", "alpha_theta": 0.9, "alpha_v": 0.2, "v_min_mps": 121.0,
            "v_max_mps": 148.0, "turn_rate_max_dps": 18.0, "tracks": []}  # fmt: skip
    data.update(over)
    path.write_text(yaml.safe_dump(data))


def _scenario_with(tmp_path: Path, entry: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(ONE_PLANE.format(vtype="plane", extra="").replace(
        "vehicles:", f"vehicle_types:\n  plane: {entry}\nvehicles:"))  # fmt: skip
    return p


def test_scenario_reads_an_identified_type_relative_to_itself(tmp_path, monkeypatch):
    (tmp_path / "types").mkdir()
    _write_type(tmp_path / "types" / "p.yaml")
    monkeypatch.chdir("/")  # relative to the scenario file, not the working directory
    sc = load_scenario(_scenario_with(tmp_path, "{identified: types/p.yaml}"))
    vt = sc.vehicle_type(sc.vehicles[0])
    assert (vt.name, vt.alpha_theta, vt.alpha_v, vt.turn_rate_max_dps) == ("plane", 0.9, 0.2, 18.0)
    assert (vt.v_min_mps, vt.v_max_mps) == (121.0, 148.0)


def test_identified_type_found_in_the_user_types_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("SITL_BRIDGE_AIRCRAFT_DIR", str(tmp_path / "cfg" / "aircraft"))
    (tmp_path / "cfg" / "types").mkdir(parents=True)
    _write_type(tmp_path / "cfg" / "types" / "sysid1.yaml", alpha_theta=0.7)
    sc = load_scenario(_scenario_with(tmp_path, "{identified: sysid1.yaml}"))
    assert sc.vehicle_type(sc.vehicles[0]).alpha_theta == 0.7


@pytest.mark.parametrize(
    ("entry", "content", "reason"),
    [
        ("{identified: nope.yaml}", None, "vehicle_types.plane.identified: no file 'nope.yaml'"),
        ("{identified: 3}", None, "identified: expected the path of a vehicle-type file"),
        ("{identified: t.yaml, alpha_v: 1}", {}, "plane.alpha_v: unknown key 'alpha_v'"),
        ("{identifed: t.yaml}", {}, "did you mean 'identified'?"),
        ("{identified: t.yaml}", {"alpha_v": -1.0}, "t.yaml: alpha_v: must be > 0"),
        ("{identified: t.yaml}", {"turn_rate_max_dps": None}, "t.yaml: turn_rate_max_dps:"),
        ("{identified: t.yaml}", {"turn_rate_max_dps": 95.0},
         "t.yaml: turn_rate_max_dps: turn_rate_max_dps / alpha_theta must be below 90"),
        ("{identified: t.yaml}", "text", "t.yaml: not a vehicle-type file"),
    ],
)  # fmt: skip
def test_identified_types_are_validated_strictly(tmp_path, entry, content, reason):
    if isinstance(content, dict):
        _write_type(tmp_path / "t.yaml", **content)
        if content.get("turn_rate_max_dps", 0) is None:
            data = yaml.safe_load((tmp_path / "t.yaml").read_text())
            del data["turn_rate_max_dps"]
            (tmp_path / "t.yaml").write_text(yaml.safe_dump(data))
    elif content is not None:
        (tmp_path / "t.yaml").write_text(content)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(_scenario_with(tmp_path, entry))
    assert reason in str(exc.value), str(exc.value)
    assert str(exc.value).startswith(str(tmp_path / "s.yaml") + ": vehicle_types.plane")


# ------------------------------------------------------------------ against a live serve


def _within(got: float, want: float, frac: float) -> bool:
    return abs(got - want) <= frac * abs(want)


@pytest.mark.slow
def test_identify_recovers_the_kinematic_model_and_plans_example1(tmp_path, served):
    """The kinematic backend flies model (1) itself: identification over MAVLink gets its
    parameters back (measured: alpha_theta 0.991, the others exact), and a planner
    using the identified type engages every target of example1 over MAVLink."""
    proc = identify_cli(tmp_path, served)
    rc, out, err = proc.finish(300)
    proc.stop()
    assert rc == 0, err
    assert f"wrote {tmp_path / 'plane.yaml'}" in out
    res = yaml.safe_load((tmp_path / "plane.yaml").read_text())
    assert (
        (tmp_path / "plane.yaml")
        .read_text()
        .startswith("# Model (1) identified over MAVLink: sitl-bridge identify --connect")
    )
    # measured 2026-12-17 (this test with -s): alpha_theta 0.991 (0.9 % off), the others exact
    # as the file rounds them, the fitted turn rate 20.01, RMS 0.012 deg and 0.0 m/s
    assert _within(res["alpha_theta"], TYPE1.alpha_theta, 0.02), res["alpha_theta"]
    for key in ("alpha_v", "v_min_mps", "v_max_mps", "turn_rate_max_dps"):
        assert _within(res[key], getattr(TYPE1, key), 0.002), (key, res[key])
    assert _within(res["fit_turn_rate_dps"], TYPE1.turn_rate_max_dps, 0.002)
    assert res["fit_rms_heading_deg"] < 0.025
    assert res["fit_rms_speed_mps"] < 0.01
    assert res["speed_range_from"] == "parameters AIRSPEED_MIN, AIRSPEED_MAX"
    # the data it came from: 8 heading steps and 5 speed steps, every sample
    kinds = [t["kind"] for t in res["tracks"]]
    assert kinds.count("heading") == 8 and kinds.count("speed") == 5
    assert all(len(t["t_s"]) == len(t["heading_deg"]) > 200 for t in res["tracks"])
    # our vehicles turn at their limit whatever p3 asks; the sweep says so
    assert [r["p3_mps2"] for r in res["turn_rate_vs_p3"]] == [5.0, 10.0, 20.0, 40.0]
    assert all(_within(r["rate_dps"], 20.0, 0.002) for r in res["turn_rate_vs_p3"])  # 20.0
    assert res["max_distance_from_start_m"] <= res["radius_m"]
    # it turned back: flown straight, 939 s (measured) at 121 m/s or more is 9x the radius
    assert res["flight_time_s"] * TYPE1.v_min_mps > 3.0 * res["radius_m"]
    assert res["steps_cut_short"] == 0
    # example1 with every vehicle of the identified type, planned over MAVLink
    text = (ROOT / "scenarios" / "example1.yaml").read_text().replace("type: type1", "type: plane")
    text = text.replace("vehicles:", "vehicle_types:\n  plane: {identified: plane.yaml}\nvehicles:")
    (tmp_path / "example1-identified.yaml").write_text(text)
    out_dir = tmp_path / "run"
    assert main(["run", str(tmp_path / "example1-identified.yaml"), "--link", "mavlink",
                 "--out", str(out_dir)]) == 0  # fmt: skip
    summary = yaml.safe_load((out_dir / "summary.json").read_text())
    assert summary["link"] == "mavlink"
    assert summary["all_engaged"], summary["unengaged_targets"]


@pytest.mark.slow
def test_mode_switch_mid_identification_stops_it(tmp_path, served):
    """A ground station switches the vehicle to LOITER during the heading steps: the
    identification ends at once, says why, and writes nothing."""
    from sitl_bridge.mavlink.codec import EndpointURL, mavlink, new_mav

    proc = identify_cli(tmp_path, served, "--p3", "20")
    proc.wait_for("heading steps", 120)
    import socket

    url = EndpointURL.parse(served)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = new_mav(255, 191)  # another ground station (MAVProxy, QGroundControl use sysid 255)
    gcs.sendto(mav.set_mode_encode(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12).pack(mav),
               (url.host, url.port))  # fmt: skip
    gcs.close()
    rc, _out, err = proc.finish(60)
    proc.stop()
    assert rc == 2
    assert err.strip().startswith("error: identify: vehicle 1 left GUIDED for LOITER"), err
    assert "nothing written" in err
    assert not (tmp_path / "plane.yaml").exists()


@pytest.mark.slow
def test_a_vehicle_gone_silent_is_one_error(tmp_path):
    """The vehicle fails 60 s into the identification (a scheduled fault: it stops sending):
    one error, nothing written."""
    proc_s, url = serve(tmp_path, extra="faults:\n  - {vehicle: 1, time_s: 60.0}\n")
    try:
        proc = identify_cli(tmp_path, url, "--p3", "20")
        rc, _out, err = proc.finish(120)
        proc.stop()
    finally:
        proc_s.stop()
    assert rc == 2
    assert err.strip() == (
        f"error: identify: vehicle 1 at {url} went silent (nothing for 5 s): identification "
        "stopped, nothing written"
    )
    assert not (tmp_path / "plane.yaml").exists()


@pytest.mark.slow
def test_denied_commands_are_one_error(tmp_path, served):
    """An altitude outside what the vehicle accepts (its band is 1000 +- 2000 m): DENIED, and
    nothing else is flown."""
    proc = identify_cli(tmp_path, served, "--altitude-m", "5000")
    rc, out, err = proc.finish(60)
    proc.stop()
    assert rc == 2
    assert err.strip() == (
        "error: identify: vehicle 1 refused GUIDED_CHANGE_ALTITUDE (43001) (altitude 5000 m): "
        "DENIED; identification stopped, nothing written"
    )
    assert "continuous turns" not in out
    assert not (tmp_path / "plane.yaml").exists()


@pytest.mark.slow
def test_ctrl_c_leaves_the_vehicle_safe(tmp_path, served):
    """A real SIGINT during the heading steps: the vehicle is left flying towards its start
    point at the middle speed (it does, seen from its telemetry afterwards), it says so, exit
    130, nothing written."""
    from sitl_bridge.mavlink.identify_client import LiveVehicle

    proc = identify_cli(tmp_path, served, "--p3", "20")
    proc.wait_for("heading step +10", 120)
    proc.p.send_signal(signal.SIGINT)
    rc, _out, err = proc.finish(30)
    proc.stop()
    assert rc == 130, err
    line = err.strip()
    assert line.startswith("interrupted: vehicle 1 left in GUIDED flying heading "), line
    assert line.endswith("at 135 m/s, 1000 m above home; nothing written")
    heading = float(line.split("flying heading ")[1].split(" deg")[0])
    assert not (tmp_path / "plane.yaml").exists()
    v = LiveVehicle(served, 1)
    try:
        v.connect(10)
        t0 = v.time_s
        while v.time_s < t0 + 20.0:  # 20 s of its time: the turn is long over
            v.pump()
        s = v.samples
        assert abs((s.course_deg[-1] - heading + 180.0) % 360.0 - 180.0) < 1.0
        assert math.isclose(s.speed_mps[-1], 135.0, abs_tol=1.0)
        assert v.mode == 15
    finally:
        v.close()


@pytest.mark.slow
def test_identify_over_mavlink_agrees_with_in_process_on_the_f16(tmp_path):
    """JSBSim's F-16 under our autopilot (configuration f16), served, against the in-process
    identification of the same configuration (aircraft/f16.yaml, which test_identify
    reproduces; it fits 1000 and 1600 m together, this flies 1000 m).

    Measured: alpha_v 0.035-0.0351 (in process 0.035), the fit's turn-rate limit 11.89-11.96
    deg/s (11.72: +1.5-2 %), the sustained turn 11.79 (11.8), the speed range the same: within
    5 %. alpha_theta 0.6659 (four runs) and 0.6883 (one) against 0.6563: +1.5 to +4.9 %, bound
    at 10 % (once 0.5718, -13 %, in a run starved of CPU before each step waited for a steady
    course), because the heading fit's valley is flat along alpha_theta (on these
    tracks its cost changes by less than 1 % between 0.60 and 0.72, trading against the turn
    rate), so the exact instants the commands land move the optimum along it. What does not
    move is how well the other side's model explains the tracks: in-process parameters on the
    MAVLink tracks give 1.69 deg against the fit's 1.63 (+4.3 %)."""
    from sitl_bridge.identify.fitting import heading_rms

    proc_s, url = serve(tmp_path, backend="jsbsim")
    try:
        proc = identify_cli(tmp_path, url, "--p3", "20")
        rc, _out, err = proc.finish(600)
        proc.stop()
    finally:
        proc_s.stop()
    assert rc == 0, err
    live = yaml.safe_load((tmp_path / "plane.yaml").read_text())
    ref = yaml.safe_load((ROOT / "aircraft" / "f16.yaml").read_text())
    for key in ("alpha_v", "v_min_mps", "v_max_mps", "turn_rate_max_dps", "fit_turn_rate_dps"):
        assert _within(live[key], ref[key], 0.05), (key, live[key], ref[key])
    assert _within(live["alpha_theta"], ref["alpha_theta"], 0.10), live["alpha_theta"]
    tracks = [
        Track("heading", 1000.0, t["heading_cmd_deg"], t["speed_cmd_mps"], np.array(t["t_s"]),
              np.array(t["heading_deg"]), np.array(t["speed_mps"]), np.array(t["alt_m"]))
        for t in live["tracks"] if t["kind"] == "heading"
    ]  # fmt: skip
    theirs = heading_rms(tracks, ref["alpha_theta"], ref["fit_turn_rate_dps"])
    assert theirs <= 1.10 * live["fit_rms_heading_deg"], (theirs, live["fit_rms_heading_deg"])
    assert live["fit_rms_heading_deg"] <= 2.0  # measured 1.48-1.63 (in process: 1.88)
    assert live["fit_rms_speed_mps"] <= 0.1  # measured 0.04-0.05


def test_an_aircraft_that_is_not_a_fixed_wing_is_refused(tmp_path, capsys):
    """Our vehicles are all fixed-wing, so a socket that heartbeats as a quadrotor stands in
    for a copter (the one fake here): one error, and no command is sent to it."""
    import socket
    import threading

    from sitl_bridge.mavlink.codec import mavlink, new_mav, parse_datagram

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    mav = new_mav(7, 1)
    stop = threading.Event()
    got: list[str] = []

    def copter() -> None:
        peer = None
        while not stop.is_set():
            try:
                data, peer = sock.recvfrom(65535)
                got.extend(m.get_type() for m in parse_datagram(data)[0])
            except TimeoutError:
                pass
            if peer is not None:
                beat = mav.heartbeat_encode(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 4
                )
                pos = mav.global_position_int_encode(1000, 0, 0, 0, 0, 0, 0, 0, 0)
                sock.sendto(beat.pack(mav) + pos.pack(mav), peer)

    th = threading.Thread(target=copter, daemon=True)
    th.start()
    try:
        port = sock.getsockname()[1]
        assert main(["identify", "--connect", f"udpout:127.0.0.1:{port}", "--sysid", "7",
                     "--out", str(tmp_path / "x.yaml"), "--timeout-s", "5"]) == 2  # fmt: skip
    finally:
        stop.set()
        th.join()
        sock.close()
    err = capsys.readouterr().err
    assert "vehicle 7 is not a fixed-wing (HEARTBEAT type 2)" in err
    assert "COMMAND_INT" not in got and "PARAM_REQUEST_READ" not in got
    assert not (tmp_path / "x.yaml").exists()
