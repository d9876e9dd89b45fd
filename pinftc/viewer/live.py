"""Live playback: a loopback-only meshcat server and a real-time replay of saved runs.

:class:`LiveViewer` starts :mod:`pinftc.viewer._server` (meshcat's own server, bound to
127.0.0.1) as a child process, connects meshcat's ``Visualizer`` to it over ZMQ and streams
``set_transform``/``set_property`` commands at the display rate. It checks after start-up
that every listening socket of the server is on a loopback address (Linux ``/proc``), and
:meth:`LiveViewer.close` terminates and reaps the server (also at interpreter exit).
"""

from __future__ import annotations

import atexit
import contextlib
import io
import ipaddress
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from pinftc.errors import OutputError, ParameterError, PinftcError
from pinftc.result import Result
from pinftc.viewer.scene import ROOT, RunScene, robot_for

__all__ = [
    "DEFAULT_PORT",
    "DEFAULT_ZMQ_PORT",
    "LiveViewer",
    "ViewerServerError",
    "find_results",
    "listening_sockets",
    "serve",
]

DEFAULT_PORT = 7000
"""First HTTP/websocket port tried (meshcat's default); the next free one is used."""

DEFAULT_ZMQ_PORT = 6000
"""First ZMQ port tried (meshcat's default)."""


class ViewerServerError(PinftcError):
    """The meshcat server could not be started, or it listens where it must not."""


# ---------------------------------------------------------------------------- run folders
def find_results(path: str | os.PathLike[str]) -> list[Path]:
    """The saved results (``.npz`` written by ``Result.save``) under ``path``, sorted.

    Accepts a single ``.npz``/``.json`` file, a run folder with ``runs/*.npz`` (``pinftc run``)
    or ``runs/<experiment>/*.npz`` (``pinftc reproduce``), or a folder of ``.npz`` files.
    Hidden files and staging folders (names starting with ``.``) are ignored.

    Raises:
        ParameterError: nothing loadable there.
    """
    root = Path(path).expanduser()
    expected = "a .npz written by Result.save, or a run folder with runs/*.npz"
    if root.is_file():
        if root.suffix not in (".npz", ".json"):
            raise ParameterError("RUN_DIR", str(root), expected)
        npz = root.with_suffix(".npz")
        if not npz.is_file():
            raise ParameterError("RUN_DIR", str(root), f"{expected} ({npz.name} is missing)")
        return [npz]
    if not root.is_dir():
        raise ParameterError("RUN_DIR", str(root), f"{expected} (it does not exist)")
    base = root / "runs" if (root / "runs").is_dir() else root
    found = sorted(
        p
        for p in base.rglob("*.npz")
        if not any(part.startswith(".") for part in p.relative_to(base).parts)
    )
    if not found:
        raise ParameterError("RUN_DIR", str(root), f"{expected} (no .npz found)")
    return found


# ---------------------------------------------------------------------------- sockets
def _proc_listening(table: str) -> dict[int, tuple[str, int]]:
    """Inode -> (address, port) of LISTEN sockets in /proc/net/tcp or tcp6."""
    out: dict[int, tuple[str, int]] = {}
    try:
        lines = Path(table).read_text().splitlines()[1:]
    except OSError:
        return out
    for line in lines:
        fields = line.split()
        if len(fields) < 10 or fields[3] != "0A":  # 0A = TCP_LISTEN
            continue
        addr_hex, port_hex = fields[1].split(":")
        raw = bytes.fromhex(addr_hex)
        # /proc prints each 32-bit word in host (little-endian) order.
        words = [raw[i : i + 4][::-1] for i in range(0, len(raw), 4)]
        addr = str(ipaddress.ip_address(b"".join(words)))
        out[int(fields[9])] = (addr, int(port_hex, 16))
    return out


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket process ``pid`` listens on (Linux /proc).

    Returns an empty list where /proc is unavailable.
    """
    inodes: set[int] = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    try:
        for fd in fd_dir.iterdir():
            with contextlib.suppress(OSError):
                m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(fd))
                if m:
                    inodes.add(int(m.group(1)))
    except OSError:
        return []
    table = {**_proc_listening("/proc/net/tcp"), **_proc_listening("/proc/net/tcp6")}
    return sorted(table[i] for i in inodes if i in table)


def _is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    mapped = getattr(ip, "ipv4_mapped", None)
    return bool(ip.is_loopback or (mapped is not None and mapped.is_loopback))


# ---------------------------------------------------------------------------- viewer
class LiveViewer:
    """A meshcat server on 127.0.0.1 plus a client that replays runs on it.

    Use as a context manager (the server is stopped on exit)::

        with LiveViewer() as viewer:
            print(viewer.url)
            viewer.play(RunScene(result), loop=False)

    Args:
        port: First HTTP/websocket port to try; the next free one is taken.
        zmq_port: First ZMQ port to try.
        startup_timeout: How long to wait for the server to report its URLs [s].
    """

    def __init__(
        self,
        *,
        port: int = DEFAULT_PORT,
        zmq_port: int = DEFAULT_ZMQ_PORT,
        startup_timeout: float = 30.0,
    ) -> None:
        for name, value in (("port", port), ("zmq_port", zmq_port)):
            if not (isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 65535):
                raise ParameterError(name, value, "a TCP port in [1, 65535]")
        self.port = port
        self.zmq_port = zmq_port
        self.startup_timeout = startup_timeout
        self.process: subprocess.Popen[bytes] | None = None
        self.url = ""
        self.zmq_url = ""
        self._stderr: IO[bytes] | None = None
        self._vis: Any = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> str:
        """Start the server (once) and connect to it; returns the browser URL.

        Raises:
            ViewerServerError: the server did not start, or listens on a non-loopback
                address (it is then stopped).
        """
        if self.process is not None:
            return self.url
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 (closed in close())
        cmd = [
            sys.executable,
            "-u",
            "-m",
            "pinftc.viewer._server",
            "--port",
            str(self.port),
            "--zmq-port",
            str(self.zmq_port),
            "--parent-pid",
            str(os.getpid()),
        ]
        self.process = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # Ctrl-C in a terminal reaches us, and we stop it
        )
        atexit.register(self.close)
        try:
            self.zmq_url, self.url = self._read_urls()
            self._check_loopback()
            self._connect()
        except BaseException:
            self.close()
            raise
        return self.url

    def _read_urls(self) -> tuple[str, str]:
        process = self._running()
        stdout = process.stdout
        if stdout is None:
            raise ViewerServerError("the meshcat server was started without a stdout pipe")
        found: dict[str, str] = {}
        lines: list[str] = []

        def reader() -> None:
            for raw in stdout:
                line = raw.decode("utf-8", "replace").strip()
                lines.append(line)
                key, _, value = line.partition("=")
                if key in ("zmq_url", "web_url"):
                    found[key] = value
                if len(found) == 2:
                    return

        thread = threading.Thread(target=reader, daemon=True)
        thread.start()
        thread.join(self.startup_timeout)
        if len(found) < 2:
            raise ViewerServerError(
                f"the meshcat server did not start within {self.startup_timeout:g} s "
                f"(exit code {process.poll()}): {self._server_errors() or lines}"
            )
        return found["zmq_url"], found["web_url"]

    def _running(self) -> subprocess.Popen[bytes]:
        """The server process; an internal error if it was never started."""
        if self.process is None:
            raise ViewerServerError("the meshcat server is not running (call start() first)")
        return self.process

    def _server_errors(self) -> str:
        if self._stderr is None:
            return ""
        with contextlib.suppress(OSError, ValueError):
            self._stderr.seek(0)
            return self._stderr.read().decode("utf-8", "replace").strip()[-2000:]
        return ""

    def _check_loopback(self) -> None:
        process = self._running()
        if not Path("/proc").is_dir():
            return
        sockets = listening_sockets(process.pid)
        exposed = [(a, p) for a, p in sockets if not _is_loopback(a)]
        if exposed:
            raise ViewerServerError(
                f"the meshcat server listens on non-loopback addresses {exposed}; stopped it"
            )

    def _connect(self) -> None:
        import meshcat

        # meshcat's ViewerWindow prints the URL itself: we report it our own way.
        with contextlib.redirect_stdout(io.StringIO()):
            self._vis = meshcat.Visualizer(zmq_url=self.zmq_url)

    @property
    def visualizer(self) -> Any:
        """The connected ``meshcat.Visualizer`` (after :meth:`start`; imported lazily)."""
        if self._vis is None:
            raise ViewerServerError("the viewer is not started; call start() first")
        return self._vis

    @property
    def pid(self) -> int | None:
        """Process id of the server (None before start)."""
        return None if self.process is None else self.process.pid

    def close(self) -> None:
        """Stop the server and reap it (idempotent)."""
        vis, self._vis = self._vis, None
        if vis is not None:
            with contextlib.suppress(Exception):
                vis.window.zmq_socket.close(linger=0)
        proc = self.process
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        with contextlib.suppress(Exception):
            atexit.unregister(self.close)

    def __enter__(self) -> LiveViewer:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ playback
    def wait_for_browser(
        self, timeout: float | None = None, stop: threading.Event | None = None
    ) -> bool:
        """Block until a browser tab is connected (True) or ``timeout`` [s] passes (False)."""
        import zmq

        window = self.visualizer.window
        window.zmq_socket.send(b"wait")
        deadline = None if timeout is None else time.monotonic() + timeout
        while not window.zmq_socket.poll(200, zmq.POLLIN):
            if (stop is not None and stop.is_set()) or (
                deadline is not None and time.monotonic() > deadline
            ):
                # A REQ socket left waiting for its reply cannot send again: reconnect.
                window.zmq_socket.close(linger=0)
                window.connect_zmq()
                return False
        window.zmq_socket.recv()
        return True

    def show(self, scene: RunScene) -> None:
        """Replace whatever is shown by ``scene`` at its first frame."""
        vis = self.visualizer
        vis[ROOT].delete()
        scene.load(vis)

    def play(
        self,
        scene: RunScene,
        *,
        loop: bool = False,
        speed: float = 1.0,
        stop: threading.Event | None = None,
        on_frame: Callable[[int], None] | None = None,
    ) -> int:
        """Replay ``scene`` at real time (times ``speed``); returns the frames sent.

        Frames that fall behind the wall clock are skipped so the replay stays in time.
        With ``loop`` it repeats until ``stop`` is set (or Ctrl-C).
        """
        if not (speed > 0 and speed < 1e3):
            raise ParameterError("speed", speed, "a playback rate in (0, 1000)")
        self.show(scene)
        vis = self.visualizer
        times = scene.schedule.times - scene.schedule.times[0]
        sent = 0
        while True:
            start = time.monotonic()
            k = 0
            while k < len(times):
                if stop is not None and stop.is_set():
                    return sent
                scene.show_frame(vis, k)
                sent += 1
                if on_frame is not None:
                    on_frame(k)
                elapsed = (time.monotonic() - start) * speed
                nxt = int(max(k + 1, elapsed * scene.schedule.fps + 1))  # skip late frames
                if nxt < len(times):
                    delay = times[nxt] / speed - (time.monotonic() - start)
                    if delay > 0:
                        if stop is not None:
                            if stop.wait(delay):
                                return sent
                        else:
                            time.sleep(delay)
                elif k < len(times) - 1:
                    nxt = len(times) - 1  # always show the last frame
                k = nxt
            if not loop:
                return sent


# ---------------------------------------------------------------------------- command
def _label(path: Path, run_dir: Path) -> str:
    """A run's name: its path under ``runs/`` without suffix (``fault_rate_1/aftsmc``)."""
    for base in (run_dir / "runs", run_dir):
        with contextlib.suppress(ValueError):
            return str(path.relative_to(base).with_suffix(""))
    return path.stem


def serve(
    run_dir: str | os.PathLike[str],
    *,
    loop: bool = False,
    port: int = DEFAULT_PORT,
    geometry: str = "auto",
    fps: float = 30.0,
    wait: bool = True,
    wait_timeout: float | None = None,
    select: Iterable[str] = (),
    stop: threading.Event | None = None,
    out: Callable[[str], None] = print,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
) -> int | None:
    """Replay every run under ``run_dir`` in a loopback meshcat server (``pinftc view``).

    Args:
        run_dir: A run folder, or one ``.npz`` (see :func:`find_results`).
        loop: Repeat until interrupted.
        port: First HTTP port to try (the next free one is used).
        geometry: ``"visual"``, ``"collision"`` or ``"auto"``.
        fps: Display rate [frames/s].
        wait: Wait for a browser tab before playing.
        wait_timeout: Give up waiting after this long [s] (None: forever).
        select: Only runs whose name (path under ``runs/``, e.g. ``fault_rate_1/aftsmc``)
            contains one of these.
        stop: Set it to end the replay (tests, GUIs).
        out: Where progress lines go.
        package_dirs: Your package dirs for the runs' meshes (a grant: any folder),
            searched first. A folder stored with a run is searched only when it lies inside
            ``run_dir`` or one of these (:func:`pinftc.viewer.scene.robot_for`).

    Returns:
        The number of runs replayed, or None when no browser connected within
        ``wait_timeout`` (nothing was replayed).
    """
    paths = find_results(run_dir)
    # Stored package dirs inside the folder the runs were loaded from need no new grant.
    root = Path(run_dir) if Path(run_dir).is_dir() else Path(run_dir).parent
    labels = {p: _label(p, Path(run_dir)) for p in paths}
    wanted = list(select)
    if wanted:
        chosen = [p for p in paths if any(w in labels[p] for w in wanted)]
        if not chosen:
            raise ParameterError(
                "--run", wanted, f"parts of run names among {sorted(labels.values())}"
            )
        paths = chosen
    scenes = []
    for path in paths:
        try:
            result = Result.load(path)
        except (OSError, ValueError, KeyError) as exc:
            raise OutputError(f"cannot read run {path}: {exc}") from None
        robot = robot_for(result, package_dirs, result_dir=root)
        scenes.append((path, RunScene(result, robot, geometry=geometry, fps=fps)))
    with LiveViewer(port=port) as viewer:
        out(f"meshcat viewer (loopback only): {viewer.url}")
        if wait:
            out("waiting for a browser tab to connect (open the URL above; Ctrl-C to quit)")
            if not viewer.wait_for_browser(wait_timeout, stop):
                if stop is not None and stop.is_set():
                    return 0  # interrupted while waiting: the user stopped it
                out("no browser connected; stopping")
                return None
        played = 0
        while True:
            for path, scene in scenes:
                if stop is not None and stop.is_set():
                    return played
                duration = scene.schedule.times[-1] - scene.schedule.times[0]
                out(f"playing {labels[path]} ({duration:.2f} s, {scene.geometry_kind} meshes)")
                viewer.play(scene, loop=loop and len(scenes) == 1, stop=stop)
                played += 1
            if not loop or len(scenes) == 1:
                return played
