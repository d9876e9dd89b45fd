"""Live viewer (``pinftc view``): loopback-only meshcat server, real-time replay, clean exit.

Listening sockets are read from /proc/net/tcp{,6} by this file's own parser (not the
package's), matched to the server process through its socket inodes in /proc/<pid>/fd.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from _truths import tip_position
from _viewer_support import synthetic_result

from pinftc.errors import ParameterError
from pinftc.viewer import LiveViewer, RunScene, find_results, serve
from pinftc.viewer.live import listening_sockets
from pinftc.viewer.scene import FAULT_COLOR

LINK2_TIP = "/meshcat/pinftc/robot/link2_1"


# ---------------------------------------------------------------------------- /proc helpers
def tcp_listeners(pid: int) -> list[tuple[str, int]]:
    """(address, port) of the TCP sockets ``pid`` listens on, from /proc."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out = []
    for table, width in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 16)):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] != "0A" or cols[9] not in inodes:  # 0A: LISTEN
                continue
            hex_addr, hex_port = cols[1].split(":")
            raw = bytes.fromhex(hex_addr)
            assert len(raw) == width
            # The kernel prints the address as 32-bit words in host byte order.
            host = b"".join(raw[i : i + 4][::-1] for i in range(0, width, 4))
            out.append((str(ipaddress.ip_address(host)), int(hex_port, 16)))
    return sorted(out)


def server_processes(parent: int) -> list[int]:
    """Pids of pinftc viewer servers started by process ``parent``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            args = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"pinftc.viewer._server" in args and str(parent).encode() in args:
            i = args.index(b"--parent-pid")
            if args[i + 1] == str(parent).encode():
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def is_loopback(address: str) -> bool:
    return ipaddress.ip_address(address).is_loopback


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A ``pinftc run``-style folder: runs/<controller>.npz + .json."""
    root = tmp_path_factory.mktemp("run")
    res = synthetic_result(duration=1.0, faults=[{"joints": ["joint2"], "onset": 0.5}])
    res.save(root / "runs" / "aftsmc")
    return root


def test_proc_parser_sees_a_wildcard_listener():
    """Positive control: the parser reports a socket on all interfaces as 0.0.0.0."""
    with socket.socket() as sock:
        sock.bind(("0.0.0.0", 0))
        sock.listen()
        port = sock.getsockname()[1]
        assert ("0.0.0.0", port) in tcp_listeners(os.getpid())
        assert ("0.0.0.0", port) in listening_sockets(os.getpid())


# ---------------------------------------------------------------------------- server
def test_server_listens_on_loopback_only_and_is_reaped():
    viewer = LiveViewer()
    try:
        url = viewer.start()
        pid = viewer.pid
        assert pid is not None and alive(pid)
        m = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", url)
        assert m, url
        sockets = tcp_listeners(pid)
        ports = {p for _, p in sockets}
        assert int(m.group(1)) in ports  # the web server
        assert int(viewer.zmq_url.rsplit(":", 1)[1]) in ports  # the ZMQ socket
        exposed = [s for s in sockets if not is_loopback(s[0])]
        assert not exposed, f"listening on non-loopback addresses: {exposed}"
    finally:
        viewer.close()
    assert not alive(pid), "the server process outlived close()"
    viewer.close()  # idempotent


def test_busy_ports_are_skipped():
    with socket.socket() as web, socket.socket() as zmq_sock:
        web.bind(("127.0.0.1", 0))
        web.listen()
        zmq_sock.bind(("127.0.0.1", 0))
        zmq_sock.listen()
        busy_web, busy_zmq = web.getsockname()[1], zmq_sock.getsockname()[1]
        with LiveViewer(port=busy_web, zmq_port=busy_zmq) as viewer:
            web_port = int(viewer.url.split(":")[2].split("/")[0])
            zmq_port = int(viewer.zmq_url.rsplit(":", 1)[1])
            assert web_port != busy_web and web_port > busy_web
            assert zmq_port != busy_zmq and zmq_port > busy_zmq


def test_bad_port_is_a_parameter_error():
    with pytest.raises(ParameterError, match="port"):
        LiveViewer(port=0)
    with pytest.raises(ParameterError, match="port"):
        LiveViewer(port=70000)


# ---------------------------------------------------------------------------- streaming
class BrowserStandIn:
    """A websocket client like meshcat's page: collects the binary commands it receives."""

    def __init__(self, url: str) -> None:
        self.ws_url = url.replace("http://", "ws://").replace("/static/", "/")
        self.messages: list[dict] = []
        self.connected = threading.Event()
        self.done = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    async def _run(self) -> None:
        from tornado.websocket import websocket_connect

        ws = await websocket_connect(self.ws_url, max_message_size=1 << 26)
        self.connected.set()
        while not self.done.is_set():
            try:
                msg = await asyncio.wait_for(ws.read_message(), 0.2)
            except asyncio.TimeoutError:
                continue
            if msg is None:
                break
            self.messages.append(umsgpack.unpackb(msg))
        ws.close()

    def __enter__(self) -> BrowserStandIn:
        self.thread.start()
        assert self.connected.wait(20), "could not connect to the viewer's websocket"
        return self

    def __exit__(self, *exc: object) -> None:
        self.done.set()
        self.thread.join(10)


def test_replay_streams_the_run_at_real_time(run_dir):
    """serve() waits for a browser, then streams frames of the run in real time."""
    result_path = find_results(run_dir)[0]
    from pinftc.result import Result

    res = Result.load(result_path)
    lines: list[str] = []
    urls: list[str] = []
    outcome: dict[str, object] = {}

    def out(line: str) -> None:
        lines.append(line)
        if "http://" in line:
            urls.append(line.split()[-1])

    def target() -> None:
        t0 = time.monotonic()
        outcome["played"] = serve(run_dir, out=out, wait=True, wait_timeout=60)
        outcome["seconds"] = time.monotonic() - t0

    thread = threading.Thread(target=target)
    thread.start()
    assert wait_until(lambda: bool(urls), 30), lines
    with BrowserStandIn(urls[0]) as browser:
        thread.join(60)
        time.sleep(0.3)
    assert outcome["played"] == 1
    assert any("playing aftsmc" in line for line in lines)
    tips = [
        np.array(m["matrix"]).reshape(4, 4).T[:3, 3]
        for m in browser.messages
        if m["type"] == "set_transform" and m["path"] == LINK2_TIP
    ]
    assert len(tips) >= 15, f"only {len(tips)} frames of the 1 s run reached the browser"
    # Every streamed pose is the closed-form pose of one of the run's samples.
    truth = tip_position(res.q)
    for tip in tips:
        assert np.min(np.linalg.norm(truth - tip, axis=1)) < 1e-9
    assert np.linalg.norm(tips[-1] - tips[0]) > 0.1, "the arm did not move"
    # Each frame sends the tip's pose, then its colour: pair every colour with the sample
    # time of the pose just before it (identified above to 1e-9).
    onset = res.fault_onset
    assert onset == 0.5
    frame_times: list[float] = []
    colours: list[tuple[float, ...]] = []
    sample = None
    for m in browser.messages:
        if m["type"] == "set_transform" and m["path"] == LINK2_TIP:
            tip = np.array(m["matrix"]).reshape(4, 4).T[:3, 3]
            sample = int(np.argmin(np.linalg.norm(truth - tip, axis=1)))
        elif m["type"] == "set_property" and m["path"] == LINK2_TIP + "/scaled/<object>":
            assert sample is not None, "a colour arrived before any pose"
            frame_times.append(float(res.t[sample]))
            colours.append(tuple(m["value"][:3]))
    first_red = colours.index(FAULT_COLOR)
    assert first_red > 0 and all(c == FAULT_COLOR for c in colours[first_red:])
    # red from the first frame at or after the onset, not one frame earlier
    assert frame_times[first_red] >= onset > frame_times[first_red - 1], frame_times
    # The 1 s run took about 1 s to replay (server start-up and waiting excluded).
    assert outcome["seconds"] >= 1.0


def test_play_keeps_real_time(run_dir):
    from pinftc.result import Result

    scene = RunScene(Result.load(find_results(run_dir)[0]), fps=30.0)
    with LiveViewer() as viewer:
        t0 = time.monotonic()
        sent = viewer.play(scene)
        elapsed = time.monotonic() - t0
        # A stop event ends a looping replay.
        stop = threading.Event()
        timer = threading.Timer(0.5, stop.set)
        timer.start()
        t1 = time.monotonic()
        viewer.play(scene, loop=True, stop=stop)
        assert time.monotonic() - t1 == pytest.approx(0.5, abs=0.4)
    assert 1.0 <= elapsed < 1.6, f"1 s of run replayed in {elapsed:.2f} s"
    assert 20 <= sent <= len(scene.schedule) == 31


def test_no_browser_within_timeout_stops_cleanly(run_dir):
    lines: list[str] = []
    assert serve(run_dir, wait=True, wait_timeout=0.5, out=lines.append) is None
    assert "no browser connected" in lines[-1]
    assert not server_processes(os.getpid())


# ---------------------------------------------------------------------------- run folders
def test_find_results_accepts_both_layouts_and_a_file(tmp_path):
    res = synthetic_result(duration=0.1, faults=[])
    res.save(tmp_path / "run" / "runs" / "ctc")
    res.save(tmp_path / "rep" / "runs" / "fault_rate_1" / "aftsmc")
    res.save(tmp_path / "rep" / "runs" / "fault_rate_10" / "aftsmc")
    (tmp_path / "rep" / "runs" / ".partial-x").mkdir()
    res.save(tmp_path / "rep" / "runs" / ".partial-x" / "junk")
    assert find_results(tmp_path / "run") == [tmp_path / "run" / "runs" / "ctc.npz"]
    assert [p.parent.name for p in find_results(tmp_path / "rep")] == [
        "fault_rate_1",
        "fault_rate_10",
    ]
    single = tmp_path / "run" / "runs" / "ctc.json"
    assert find_results(single) == [single.with_suffix(".npz")]
    for bad in (tmp_path / "missing", tmp_path / "run" / "runs" / "ctc.txt", tmp_path / "empty"):
        if bad.name == "empty":
            bad.mkdir()
        with pytest.raises(ParameterError, match="RUN_DIR"):
            find_results(bad)


# ---------------------------------------------------------------------------- command line
def cli(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "pinftc.cli", "view", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def test_cli_replays_and_leaves_no_server(run_dir):
    proc = cli(str(run_dir), "--no-wait", "--geometry", "visual")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert re.search(r"meshcat viewer \(loopback only\): http://127\.0\.0\.1:\d+/static/", out)
    assert "playing aftsmc (1.00 s, visual meshes)" in out
    assert not server_processes(proc.pid)


def test_cli_sigterm_during_loop_stops_the_server(run_dir):
    proc = cli(str(run_dir / "runs" / "aftsmc.npz"), "--loop", "--no-wait")
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("playing"):
                break
        servers = server_processes(proc.pid)
        assert len(servers) == 1
        (server,) = servers
        assert all(is_loopback(a) for a, _ in tcp_listeners(server))
        time.sleep(1.5)  # past the end of the 1 s run: it is looping
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0
    assert wait_until(lambda: not alive(server), 10), "server left running after SIGTERM"


def test_server_exits_when_its_parent_is_killed(run_dir):
    proc = cli(str(run_dir), "--loop", "--no-wait")
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("playing"):
                break
        (server,) = server_processes(proc.pid)
        proc.kill()  # no chance to clean up
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert wait_until(lambda: not alive(server), 10), "orphaned meshcat server"


def test_cli_errors_are_one_line(tmp_path, run_dir):
    proc = cli(str(tmp_path / "nothing"))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert err.startswith("pinftc view: error: RUN_DIR") and "Traceback" not in err
    proc = cli(str(run_dir), "--port", "0", "--no-wait")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert err.startswith("pinftc view: error: port must be") and "Traceback" not in err
    assert not server_processes(proc.pid)


def test_cli_geometry_choices_match_the_viewer():
    from pinftc.commands import view
    from pinftc.viewer.scene import GEOMETRY_CHOICES

    assert view.GEOMETRY_CHOICES == GEOMETRY_CHOICES


def test_cli_parser_does_not_import_meshcat():
    code = "import sys, pinftc.cli as c; c.build_parser(); print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_reproduce_layout_runs_are_named_by_experiment(tmp_path):
    res = synthetic_result(duration=0.2, faults=[])
    for exp in ("fault_rate_1", "fault_rate_10"):
        for ctrl in ("aftsmc", "ctc"):
            res.save(tmp_path / "runs" / exp / ctrl)
    lines: list[str] = []
    played = serve(tmp_path, wait=False, select=["fault_rate_10/"], out=lines.append)
    assert played == 2
    assert [ln.split()[1] for ln in lines if ln.startswith("playing")] == [
        "fault_rate_10/aftsmc",
        "fault_rate_10/ctc",
    ]
    with pytest.raises(ParameterError, match="fault_rate_1/aftsmc"):
        serve(tmp_path, wait=False, select=["nope"], out=lines.append)
