"""A recorded HTML opened in headless Chromium (Debian's package; no browser download).

Chromium loads the file from disk with a fresh profile, background networking off and no
way to reach any host (dead proxy, no name resolution), and we take screenshots at two
virtual times. Checks: the page builds a WebGL canvas, the scene
is drawn (pixels that are not background), the pose changes between the two times in the
robot's region, and the faulty link is red only after the fault onset.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import subprocess
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from _viewer_support import synthetic_result
from PIL import Image

from pinftc.viewer import record_html

pytestmark = pytest.mark.browser

WIDTH, HEIGHT = 800, 600
GUI_ROWS = 25  # meshcat's "Open Controls" bar
CAPTION_ROWS = 60  # pinftc's caption at the bottom

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # WebGL without a GPU: SwiftShader, explicitly (Chromium's silent fallback is deprecated).
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--hide-scrollbars",
    # No network at all: every host resolves to nothing, every request goes to a dead proxy.
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--proxy-server=http://127.0.0.1:9",
]


def chromium() -> str:
    """Debian's chromium; fail (never skip) when it is missing: CI installs it."""
    for candidate in (os.environ.get("PINFTC_CHROMIUM"), "/usr/bin/chromium", "chromium"):
        if candidate and (path := shutil.which(candidate)):
            return path
    pytest.fail(
        "Chromium not found (looked for $PINFTC_CHROMIUM, /usr/bin/chromium, chromium on PATH): "
        "install Debian's package: apt-get install chromium"
    )


def run_chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess[str]:
    cmd = [chromium(), *FLAGS, f"--user-data-dir={profile}", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, f"chromium failed ({proc.returncode}): {proc.stderr[-2000:]}"
    return proc


def screenshot(html: Path, budget_ms: int, out: Path) -> np.ndarray:
    """RGB screenshot [0, 255] after ``budget_ms`` of virtual time."""
    run_chromium(
        [
            f"--window-size={WIDTH},{HEIGHT}",
            f"--virtual-time-budget={budget_ms}",
            f"--screenshot={out}",
            html.resolve().as_uri(),
        ],
        out.parent / f"profile-{out.stem}",
    )
    image = np.asarray(Image.open(out).convert("RGB"), dtype=int)
    assert image.shape == (HEIGHT, WIDTH, 3)
    return image


def scene_area(image: np.ndarray) -> np.ndarray:
    """The 3-D view without meshcat's control bar and pinftc's caption."""
    return image[GUI_ROWS : HEIGHT - CAPTION_ROWS]


def red(image: np.ndarray) -> np.ndarray:
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 150) & (g < 90) & (b < 90)


def green(image: np.ndarray) -> np.ndarray:
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (g > r + 40) & (g > b + 15)


def foreground(image: np.ndarray) -> np.ndarray:
    """Pixels that differ from their row's background (the gradient varies by row only)."""
    background = np.median(image, axis=1, keepdims=True)
    return np.abs(image - background).sum(axis=2) > 60


def bbox(mask: np.ndarray, grow: int) -> tuple[slice, slice]:
    rows, cols = np.nonzero(mask)
    assert rows.size, "empty mask"
    return (
        slice(max(rows.min() - grow, 0), rows.max() + grow + 1),
        slice(max(cols.min() - grow, 0), cols.max() + grow + 1),
    )


@pytest.fixture(scope="module")
def two_link_shots(tmp_path_factory):
    """A 4 s two-link run, fault on joint2 at 2 s, seen at ~0.3 s and after the end."""
    folder = tmp_path_factory.mktemp("browser")
    res = synthetic_result(duration=4.0, faults=[{"joints": ["joint2"], "onset": 2.0}])
    html = record_html(res, folder / "two_link.html")
    early = screenshot(html, 300, folder / "early.png")
    late = screenshot(html, 6000, folder / "late.png")
    return html, early, late


def test_page_builds_a_webgl_canvas(two_link_shots, tmp_path):
    html, _, _ = two_link_shots
    dom = run_chromium(
        ["--virtual-time-budget=500", "--dump-dom", html.resolve().as_uri()], tmp_path / "p"
    ).stdout
    assert "<canvas" in dom
    assert 'id="meshcat-pane"' in dom


def test_scene_is_rendered(two_link_shots):
    _, early, late = two_link_shots
    for image in (early, late):
        area = scene_area(image)
        drawn = foreground(area)
        assert drawn.mean() > 0.005, "the 3-D view is blank"
        assert green(area).sum() > 100, "the reference ghost is not drawn"
        # The page is not a uniform colour (a black or failed WebGL canvas would be).
        assert area.std() > 5


def test_pose_changes_in_the_robots_region(two_link_shots):
    _, early, late = two_link_shots
    a, b = scene_area(early), scene_area(late)
    robot = foreground(a) | foreground(b)
    # Ignore the static floor grid: the robot region is where the arm's colours are.
    arm = green(a) | green(b) | red(a) | red(b) | (a.sum(axis=2) < 250) | (b.sum(axis=2) < 250)
    region = bbox(arm & robot, grow=15)
    changed = np.abs(a - b).sum(axis=2) > 60
    inside = changed[region].sum()
    assert inside > 300, f"only {inside} pixels changed in the robot's region"
    assert inside >= 0.9 * changed.sum(), "changes outside the robot's region"
    # The ghost (reference posture) moved.
    ys_a, xs_a = np.nonzero(green(a))
    ys_b, xs_b = np.nonzero(green(b))
    shift = np.hypot(xs_a.mean() - xs_b.mean(), ys_a.mean() - ys_b.mean())
    assert shift > 10, f"ghost centroid moved only {shift:.1f} px"


def test_faulty_link_is_red_only_after_onset(two_link_shots):
    _, early, late = two_link_shots
    assert red(scene_area(early)).sum() < 20, "red before the fault onset"
    assert red(scene_area(late)).sum() > 200, "the faulty link is not red after the onset"


def test_panda_collision_meshes_render(tmp_path):
    # Parsing the meshes costs virtual time too: the onset is well after page load.
    faults = [{"joints": ["panda_joint4"], "onset": 3.0}]
    res = synthetic_result("panda", nv=7, duration=4.0, faults=faults)
    html = record_html(res, tmp_path / "panda.html", geometry="auto")
    early = scene_area(screenshot(html, 200, tmp_path / "early.png"))
    late = scene_area(screenshot(html, 6000, tmp_path / "late.png"))
    assert foreground(late).mean() > 0.02, "panda meshes are not drawn"
    assert red(early).sum() < 20
    assert red(late).sum() > 200, "panda's faulty link 4 is not red after the onset"


# ---------------------------------------------------------------------------- real time
class DevTools:
    """A minimal Chrome DevTools Protocol client (tornado's websocket; loopback only)."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.counter = 0

    async def call(self, method: str, **params):
        self.counter += 1
        ident = self.counter
        await self.ws.write_message(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(await self.ws.read_message())
            if message.get("id") == ident:
                assert "error" not in message, message
                return message["result"]

    async def evaluate(self, expression: str):
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        assert "exceptionDetails" not in result, result
        return result["result"].get("value")


def test_animation_plays_at_real_time_in_the_browser(two_link_shots, tmp_path):
    """Without virtual time, the player's clock advances like the page's own clock."""
    from tornado.websocket import websocket_connect

    html, _, _ = two_link_shots
    cmd = [
        chromium(),
        *FLAGS,
        f"--user-data-dir={tmp_path / 'profile'}",
        "--remote-debugging-address=127.0.0.1",
        "--remote-debugging-port=0",
        f"--window-size={WIDTH},{HEIGHT}",
        "about:blank",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        endpoint = None
        assert proc.stderr is not None
        for line in proc.stderr:
            if m := re.search(r"DevTools listening on (ws://127\.0\.0\.1:(\d+)/\S+)", line):
                endpoint = int(m.group(2))
                break
        assert endpoint, "chromium did not open its DevTools endpoint on 127.0.0.1"
        with urllib.request.urlopen(f"http://127.0.0.1:{endpoint}/json", timeout=30) as r:
            targets = json.load(r)
        (page,) = [t for t in targets if t["type"] == "page"]

        async def measure():
            ws = await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=1 << 26)
            tools = DevTools(ws)
            await tools.call("Page.navigate", url=html.resolve().as_uri())
            probe = (
                "typeof viewer !== 'undefined' && viewer.animator.actions.length > 0"
                " ? [performance.now(), viewer.animator.actions[0].time,"
                " viewer.renderer.getContext() instanceof WebGLRenderingContext"
                " || viewer.renderer.getContext() instanceof WebGL2RenderingContext,"
                " viewer.animator.duration]"
                " : null"
            )
            # Sample once the player is running (its first frame carries the shader
            # compilation time); each sample then lags the page clock by at most a frame.
            for _ in range(400):
                first = await tools.evaluate(probe)
                if first is not None and first[1] > 0.3:
                    break
                await asyncio.sleep(0.02)
            assert first is not None and first[1] > 0.3, "the animation never started"
            await asyncio.sleep(1.5)
            second = await tools.evaluate(probe)
            ws.close()
            return first, second

        first, second = asyncio.run(measure())
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert first[2], "the canvas has no WebGL context"
    assert first[3] == pytest.approx(4.0), "the clip must last as long as the run [s]"
    page_clock = (second[0] - first[0]) / 1000.0
    player_clock = second[1] - first[1]
    assert page_clock > 1.0
    # The player advances by the measured wall time every frame; allow a few slow frames.
    assert player_clock == pytest.approx(page_clock, abs=0.3), (player_clock, page_clock)
