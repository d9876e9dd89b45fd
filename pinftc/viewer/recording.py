"""Self-contained HTML recordings of a run, made in-process with meshcat's own machinery.

meshcat's ``Visualizer.static_html()`` asks its ZMQ server for the scene tree and inlines
the bundled ``main.min.js``. :class:`SceneRecorder` is a drop-in "window" for
``meshcat.Visualizer`` that keeps that same scene tree (``meshcat.servers.tree``) in this
process instead, so a recording needs no server, no subprocess and no socket. The HTML it
writes replays the msgpack commands strictly in order and opens from disk with no
network. Large commands (mesh files, the animation) are gzip-compressed and inflated by
the browser (``DecompressionStream``).
"""

from __future__ import annotations

import base64
import gzip
import json
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from pinftc.errors import OutputError
from pinftc.result import Result, atomic_write_text
from pinftc.robot import RobotModel
from pinftc.viewer.scene import RunScene

__all__ = ["COMPRESS_ABOVE", "MESHCAT_JS", "SceneRecorder", "record_html", "render_html"]

MESHCAT_JS = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
"""meshcat's bundled viewer (three.js + player), inlined into every recording."""


class SceneRecorder:
    """A meshcat window that records commands into a scene tree instead of sending them.

    Use it as ``meshcat.Visualizer(window=SceneRecorder())``; the tree update rules are
    those of meshcat's server (``meshcat/servers/zmqserver.py``, ``handle_zmq``).
    """

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.commands = 0
        self._ids: dict[str, str] = {}

    def _collect_ids(self, data: Any) -> None:
        if isinstance(data, dict):
            if isinstance(data.get("uuid"), str) and data["uuid"] not in self._ids:
                self._ids[data["uuid"]] = str(uuid.UUID(int=len(self._ids) + 1))
            for v in data.values():
                self._collect_ids(v)
        elif isinstance(data, list):
            for v in data:
                self._collect_ids(v)

    def _stable_ids(self, data: Any) -> Any:
        """Replace meshcat's time-based uuids by ids numbered in command order.

        three.js only needs them unique within the page; numbering them makes a recording
        of the same run byte-identical.
        """
        if isinstance(data, dict):
            return {k: self._stable_ids(v) for k, v in data.items()}
        if isinstance(data, list):
            return [self._stable_ids(v) for v in data]
        if isinstance(data, str):
            return self._ids.get(data, data)
        return data

    def send(self, command: Any) -> None:
        """Record one meshcat command (SetObject, SetTransform, SetProperty, ...)."""
        data = command.lower()
        kind = data["type"]
        if kind not in ("set_transform", "set_object", "set_property", "set_animation", "delete"):
            raise OutputError(f"a recording cannot execute meshcat command {kind!r}")
        if kind == "set_object":
            self._collect_ids(data)
            data = self._stable_ids(data)
        # Single-precision floats (what three.js keeps anyway) halve the keyframe data.
        packed = umsgpack.packb(data, force_float_precision="single")
        path = [p for p in data["path"].split("/") if p]
        self.commands += 1
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif path:  # delete
            find_node(self.tree, path[:-1]).pop(path[-1], None)
        else:
            self.tree = SceneTree()

    def blobs(self) -> list[bytes]:
        """The scene as msgpack blobs: meshcat's server order, animations last.

        meshcat's animation player binds each track to the object at its path when the
        animation arrives; the animation sits on the root node, so replaying it first (as
        the server's tree walk does) would bind tracks of ``<object>`` nodes to placeholder
        groups that ``set_object`` then replaces.
        """
        out: list[bytes] = []
        animations: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self, title: str = "MeshCat") -> str:
        """The static HTML (what ``Visualizer.static_html()`` returns)."""
        return render_html(self.blobs(), title=title)


_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#pinftc-caption {{ position: absolute; left: 8px; bottom: 8px; font: 13px sans-serif;
  color: #222; background: rgba(255,255,255,0.75); padding: 4px 8px; border-radius: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="pinftc-caption">{caption}</div>
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var pinftc_commands = {commands};
// Each entry is one msgpack meshcat command, base64; {{"z": ...}} when gzip-compressed.
// They are applied strictly in order (the animation, last, binds to the objects).
async function pinftc_replay(commands) {{
  for (const entry of commands) {{
    const packed = typeof entry !== "string";
    const raw = atob(packed ? entry.z : entry);
    let bytes = new Uint8Array(raw.length);
    for (let j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
    if (packed) {{
      const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
      bytes = new Uint8Array(await new Response(stream).arrayBuffer());
    }}
    viewer.handle_command_bytearray(bytes);
  }}
}}
pinftc_replay(pinftc_commands);
</script>
</body>
</html>
"""


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


COMPRESS_ABOVE = 16_384
"""Commands larger than this [bytes] (meshes, the animation) are stored gzip-compressed."""


def _encode(blob: bytes) -> str | dict[str, str]:
    """base64 of a command; gzip first when it is large and compresses well (mesh text)."""
    if len(blob) > COMPRESS_ABOVE:
        packed = gzip.compress(blob, compresslevel=9, mtime=0)  # mtime=0: reproducible bytes
        if len(packed) < 0.8 * len(blob):
            return {"z": base64.b64encode(packed).decode("ascii")}
    return base64.b64encode(blob).decode("ascii")


def render_html(blobs: list[bytes], *, title: str = "MeshCat", caption: str = "") -> str:
    """A self-contained page replaying ``blobs`` (msgpack meshcat commands) in order."""
    js = MESHCAT_JS.read_text(encoding="utf-8")
    encoded = json.dumps([_encode(b) for b in blobs], separators=(",", ":"))
    return _TEMPLATE.format(
        title=_escape(title),
        caption=_escape(caption),
        meshcat_js=js.replace("</script", "<\\/script"),
        commands=encoded,
    )


def _caption(scene: RunScene) -> str:
    res = scene.result
    label = res.controller.get("label") or res.controller.get("name") or "run"
    parts = [
        f"{label} on {scene.robot.name}",
        f"{scene.schedule.times[-1] - scene.schedule.times[0]:.2f} s at real time",
        f"green ghost: reference q_d; {scene.geometry_kind} meshes",
    ]
    if scene.faulty_joints:
        names = ", ".join(scene.robot.joint_names[j] for j in scene.faulty_joints)
        onset = min(scene.onsets[j] for j in scene.faulty_joints)
        parts.append(
            f"fault on {names} from t = {onset:g} s: link turns red, orange ring on the joint"
        )
    if scene.detected_joints:
        isolated = ", ".join(scene.robot.joint_names[j] for j in scene.detected_joints)
        parts.append(
            f"fault detected at t = {scene.detected_at:g} s on {isolated}: blue ring (S25)"
        )
    if res.status != "completed":
        parts.append(f"status: {res.status}")
    return " · ".join(parts)


def record_html(
    result: Result,
    path: str | os.PathLike[str],
    *,
    robot: RobotModel | None = None,
    fps: float = 30.0,
    geometry: str = "visual",
    package_dirs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """Write one self-contained HTML file that plays ``result`` in meshcat at real time.

    The page shows the robot (visual or collision meshes; the two-link arm's cylinders and
    spheres), a translucent green ghost at the reference posture q_d(t), and the fault
    onset: each faulty joint's link turns red and an orange ring appears around the joint
    from its fault's onset on (S2-S3). It opens from disk with no network and no
    server; meshcat's player (play/pause/scrub) is in the top-right panel.

    Args:
        result: The run.
        path: The ``.html`` file to write (atomically; parent folders are created).
        robot: The run's robot; rebuilt from ``result.scenario["robot"]`` when None.
        fps: Display rate [frames/s]: frames are subsampled to it (30-60 recommended).
        geometry: ``"visual"``, ``"collision"`` or ``"auto"`` (collision meshes when the
            visual mesh files exceed :data:`pinftc.viewer.scene.AUTO_VISUAL_LIMIT`).
        package_dirs: Folders you grant for the rebuilt robot's meshes (any folder),
            searched first. The package dirs stored with the run are not a grant: without
            ``robot``, each is searched only when it lies inside one of these, else meshes
            only it could supply are skipped with a warning (docs/scenario-format.md,
            "Trust model").

    Returns:
        The path written.

    Raises:
        ParameterError: bad ``fps`` or ``geometry``, or arrays that do not fit the robot.
        ModelError: the robot cannot be rebuilt or has no displayable geometry.
        OutputError: the file cannot be written.
    """
    scene = RunScene(result, robot, geometry=geometry, fps=fps, package_dirs=package_dirs)
    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    scene.load(vis)
    vis.set_animation(scene.animation(vis), play=True, repetitions=1)
    html = render_html(
        recorder.blobs(),
        title=f"pinftc: {result.controller.get('name', 'run')} on {scene.robot.name}",
        caption=_caption(scene),
    )
    out = Path(path)
    atomic_write_text(out, html)
    return out
