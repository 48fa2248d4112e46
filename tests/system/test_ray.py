"""``batch --ray`` (issue 10): a local Ray cluster and a joined one give the process pool's rows
(timing columns aside), the joined cluster's nodes import the package from the runtime
environment, Ray is always shut down (no stray raylet), and a bad ``--ray`` is one error line.

Real Ray throughout: a local cluster started by ``batch --ray``, and a head node started here
with ``ray start --head`` from a Python that cannot import sitl_bridge (no checkout, no
install: only the dependencies), stopped by its process id at teardown."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import tempfile
import textwrap
import time
import venv
from collections.abc import Iterator
from pathlib import Path

import pytest
from scenario_texts import TINY

pytestmark = [pytest.mark.ray]

ROOT = Path(__file__).resolve().parents[2]
TIMING = ("wall_s", "max_decision_compute_s")  # wall-clock figures: the only columns that differ

# three vehicles, two of them drawn lost at arrivals by the seed; one flies the f16-agile
# configuration (JSBSim reads aircraft/*.yaml for every vehicle: a node must have them)
TRIO = """\
name: trio
vehicle_types:
  agile: {airframe: f16-agile}
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135, fault_probability: 0.5}
  - {id: 2, type: agile, x_m: 0, y_m: 2000, heading_deg: 90, speed_mps: 135, fault_probability: 0.5}
  - {id: 3, type: type1, x_m: 0, y_m: -2000, heading_deg: 90, speed_mps: 135}
targets:
  - {id: 1, x_m: 6000, y_m: 1500, required: 2}
  - {id: 2, x_m: 9000, y_m: -3000}
"""
BATCH = ["--backend", "jsbsim", "--link", "mavlink", "--jitter", "--no-plot"]


def _cli(*argv: str, cwd: Path, env: dict | None = None, timeout: float = 300):
    return subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", *argv], capture_output=True, text=True,
        timeout=timeout, cwd=cwd, env={**os.environ, **(env or {})},
    )  # fmt: skip


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "batch.csv").open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def _processes_mentioning(marker: str) -> list[int]:
    """Ids of the live processes whose command line mentions ``marker`` (a Ray temp dir)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                cmdline = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                state = next(ln for ln in (d / "status").read_text().splitlines() if "State" in ln)
            except (OSError, StopIteration):
                continue
            if marker in cmdline and "zombie" not in state:
                pids.append(int(d.name))
    return pids


def _gone(marker: str, within_s: float = 60) -> list[int]:
    """The processes mentioning ``marker`` still alive after waiting up to ``within_s`` (a hang
    guard: Ray's processes exit a moment after their shutdown)."""
    deadline = time.monotonic() + within_s
    while (left := _processes_mentioning(marker)) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A temp dir with a short path: Ray puts unix sockets under it (108-byte limit)."""
    d = Path(tempfile.mkdtemp(prefix="sbray-", dir="/tmp"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory) -> list[str]:
    d = tmp_path_factory.mktemp("scenarios")
    (d / "tiny.yaml").write_text(TINY)
    (d / "trio.yaml").write_text(TRIO)
    return [str(d / "tiny.yaml"), str(d / "trio.yaml")]


@pytest.fixture(scope="module")
def pool_rows(scenarios, tmp_path_factory) -> list[dict[str, str]]:
    """The process pool's rows of the batch (2 workers), the reference for Ray's."""
    out = tmp_path_factory.mktemp("pool") / "b"
    proc = _cli("batch", *scenarios, "--seeds", "0:2", *BATCH, "--workers", "2", "--out",
                str(out), cwd=ROOT)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = _rows(out)
    assert len(rows) == 4 and not any(r["error"] for r in rows)
    assert len({tuple(r.values()) for r in rows}) == 4  # the seeds' jitter and faults differ
    assert {r["faults"] for r in rows if r["scenario"] == "trio"} != {"0"}
    return rows


# ------------------------------------------------------------------ a local cluster


@pytest.mark.slow
def test_local_ray_gives_the_pool_rows_and_shuts_down(scenarios, pool_rows, tmp_path, short_tmp):
    out = tmp_path / "ray"
    env = {"RAY_TMPDIR": str(short_tmp)}  # this batch's own Ray processes, and only them
    proc = _cli("batch", *scenarios, "--seeds", "0:2", *BATCH, "--ray", "--workers", "2",
                "--out", str(out), cwd=tmp_path, env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert list((short_tmp / "ray").glob("session_*")), "Ray did not run under RAY_TMPDIR"
    assert _rows(out) == pool_rows
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(
        f"{s}_seed{n}_jsbsim.json" for s in ("tiny", "trio") for n in (0, 1)
    )
    assert _gone(str(short_tmp)) == [], "Ray processes left after the batch"


@pytest.mark.slow
def test_ctrl_c_during_a_ray_batch_shuts_ray_down(tmp_path, short_tmp):
    far = tmp_path / "far.yaml"  # a run of several seconds
    far.write_text(TINY.replace("x_m: 3000", "x_m: 300000"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_bridge.cli", "batch", str(far), "--seeds", "0:4", "--ray",
         "--workers", "2", "--out", str(out)],
        cwd=tmp_path, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True, env={**os.environ, "RAY_TMPDIR": str(short_tmp)},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not (out / "batch.csv").exists() and time.monotonic() < deadline:  # Ray is up
            time.sleep(0.1)
        time.sleep(1.0)  # flying
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("interrupted: 0 of 4 runs done"), err
    assert "Traceback" not in err, err
    assert _gone(str(short_tmp)) == [], "Ray processes left after Ctrl-C"


# ------------------------------------------------------------------ a cluster of its own


@pytest.fixture
def head(short_tmp) -> Iterator[dict]:
    """A real Ray head node (1 CPU) whose Python has Ray and the project's dependencies but
    not sitl_bridge or planners: a node without a checkout. Stopped by its process id (and
    any process of its temp dir left after that), not by ``ray stop``, which would end every
    Ray on the machine."""
    env_dir = short_tmp / "node"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    purelib = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    # our site-packages, linked entry by entry (JSBSim finds its data through the site dirs),
    # less this checkout's editable install
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.startswith(("__editable__", "sitl_bridge")):
            Path(purelib, entry.name).symlink_to(entry)
    probe = textwrap.dedent(
        """\
        import ray, casadi, pymavlink, jsbsim
        jsbsim.get_default_root_dir()  # JSBSim finds its aircraft
        for name in ("sitl_bridge", "planners"):
            try:
                __import__(name)
            except ImportError:
                print("no", name)
        """
    )
    got = subprocess.run([python, "-c", probe], capture_output=True, text=True, cwd=short_tmp)
    assert got.stdout.split("\n") == ["no sitl_bridge", "no planners", ""], got.stdout + got.stderr
    port = _free_port()
    temp = short_tmp / "t"
    log = (short_tmp / "head.log").open("w")
    start = "import sys; from ray.scripts.scripts import main; sys.argv[0] = 'ray'; main()"
    proc = subprocess.Popen(
        [python, "-c", start, "start", "--head", "--block", "--port", str(port),
         "--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--include-dashboard=false",
         "--disable-usage-stats", "--temp-dir", str(temp)],
        cwd=short_tmp, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        text = ""
        while "Ray runtime started" not in text and time.monotonic() < deadline:
            assert proc.poll() is None, (short_tmp / "head.log").read_text()
            time.sleep(0.2)
            text = (short_tmp / "head.log").read_text()
        assert "Ray runtime started" in text, text
        yield {"address": f"127.0.0.1:{port}", "temp": temp, "python": str(python)}
    finally:
        proc.send_signal(signal.SIGTERM)  # ray start --block ends its node's processes
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
        for pid in _gone(str(temp), within_s=30):
            os.kill(pid, signal.SIGKILL)
        log.close()
    assert _gone(str(temp), within_s=10) == [], "the head node's processes outlived it"


WHERE = textwrap.dedent(
    """\
    import json, sys, tempfile
    import ray
    from sitl_bridge.batch import stage_packages

    with tempfile.TemporaryDirectory() as tmp:
        ray.init(address=sys.argv[1], runtime_env={"py_modules": stage_packages(tmp)},
                 log_to_driver=False)

    @ray.remote
    def where():
        import planners, sitl_bridge
        from sitl_bridge.airframes import AIRCRAFT_DIR, configurations
        return {"sitl_bridge": sitl_bridge.__file__, "planners": planners.__file__,
                "aircraft": str(AIRCRAFT_DIR), "configurations": configurations(),
                "python": sys.executable}

    print(json.dumps(ray.get(where.remote(), timeout=120)))
    ray.shutdown()
    """
)


@pytest.mark.slow
def test_ray_address_joins_a_cluster_whose_node_has_no_checkout(
    head, scenarios, pool_rows, tmp_path
):
    out = tmp_path / "ray"
    # run from a directory without the package: Ray adds the driver's directory to workers'
    # sys.path
    proc = _cli("batch", *scenarios, "--seeds", "0:2", *BATCH, "--ray", head["address"],
                "--out", str(out), cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr + (out / "batch.csv").read_text()
    assert _rows(out) == pool_rows
    # the package the node's workers imported: the runtime environment's copy, aircraft inside
    unpacked = sorted(head["temp"].glob("session_*/runtime_resources/py_modules_files/*/*"))
    assert {p.name for p in unpacked} == {"sitl_bridge", "planners"}, unpacked
    sb = next(p for p in unpacked if p.name == "sitl_bridge")
    assert (sb / "aircraft" / "f16-agile.yaml").is_file()
    # what a task of that runtime environment sees on the node
    got = subprocess.run(
        [sys.executable, "-c", WHERE, head["address"]], capture_output=True, text=True,
        cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert got.returncode == 0, got.stderr
    where = json.loads(got.stdout.strip().splitlines()[-1])
    resources = str(head["temp"].resolve())
    for key in ("sitl_bridge", "planners", "aircraft"):
        assert where[key].startswith(resources) and "runtime_resources" in where[key], where
    assert where["python"] == head["python"]
    assert "f16-agile" in where["configurations"]


# ------------------------------------------------------------------ bad --ray


@pytest.mark.slow
@pytest.mark.parametrize(
    ("address", "start"),
    [
        ("127.0.0.1:{port}", "error: --ray: no Ray cluster at 127.0.0.1:{port}: "),
        ("localhost", "error: --ray: expected HOST:PORT, ray://HOST:PORT or auto, got "),
        ("127.0.0.1:0", "error: --ray: expected HOST:PORT"),
    ],
)
def test_a_bad_ray_address_is_one_error_line_and_writes_nothing(tmp_path, address, start):
    port = _free_port()  # nothing listens there now
    address, start = address.format(port=port), start.format(port=port)
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    out = tmp_path / "b"
    # timeout: a hang guard (Ray alone retries an address where nothing listens for minutes)
    proc = _cli("batch", str(path), "--ray", address, "--out", str(out), cwd=tmp_path, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), proc.stderr
    assert proc.stdout == ""
    assert not out.exists()


def test_ray_not_installed_is_one_error_line(tmp_path):
    """A Python where ``import ray`` fails (a package named ray that raises ImportError first
    on the path, as Python reports a missing module)."""
    shadow = tmp_path / "shadow" / "ray"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError(\"No module named 'ray'\")\n")
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    out = tmp_path / "b"
    env = {"PYTHONPATH": os.pathsep.join([str(shadow.parent), os.environ.get("PYTHONPATH", "")])}
    proc = _cli("batch", str(path), "--ray", "--out", str(out), cwd=tmp_path, env=env, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "error: --ray: Ray is not installed: pip install 'sitl-bridge[ray]' (or pip install ray)"
    ]
    assert not out.exists()
