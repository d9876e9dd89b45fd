"""The 3-D scene of a run: robot meshes, reference ghost, fault marker, camera, frames.

One :class:`RunScene` is built from a :class:`~pinftc.result.Result` and its robot. It
knows, for every displayed frame, where each node goes (forward kinematics with
``pinocchio.forwardKinematics`` + ``updateGeometryPlacements``) and when each joint's
fault starts, and emits the same scene two ways:

* :meth:`RunScene.load` + :meth:`RunScene.animation`: meshcat ``set_object`` commands and a
  ``meshcat.animation.Animation`` (recorded HTML, :mod:`pinftc.viewer.recording`);
* :meth:`RunScene.load` + :meth:`RunScene.show_frame`: ``set_transform``/``set_property``
  commands, one frame at a time (live viewer, :mod:`pinftc.viewer.live`).

Node layout under ``/meshcat/pinftc`` (three.js convention: meshcat puts an object set at
``P`` on ``P/<object>``)::

    robot/<geom>                   rigid placement oMg of geometry <geom> (animated)
    robot/<geom>/scaled            static mesh scale (URDF ``<mesh scale>``)
    robot/<geom>/scaled/<object>   the mesh; its material colour turns red at fault onset
    reference/<geom>/...           translucent ghost at the reference posture q_ref(t)
    fault/<joint>                  orange ring around a faulty joint's axis, from its onset
"""

from __future__ import annotations

import io
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from pinftc._validation import is_real
from pinftc.errors import ModelError, ParameterError, PinftcWarning, UnknownJointError
from pinftc.grants import apply_stored_grants, stored_grants
from pinftc.result import Result
from pinftc.robot import RobotModel, load_robot

__all__ = [
    "AUTO_VISUAL_LIMIT",
    "BACKGROUND_BOTTOM",
    "BACKGROUND_TOP",
    "FAULT_COLOR",
    "GEOMETRY_CHOICES",
    "GHOST_COLOR",
    "GHOST_MESH_LIMIT",
    "MARKER_COLOR",
    "MAX_GEOMETRY_ELEMENTS",
    "ROBOT_COLOR",
    "ROOT",
    "FrameSchedule",
    "RunScene",
    "fault_onsets",
    "frame_schedule",
    "robot_for",
]

ROOT = "pinftc"
"""Top node of every pinftc scene, under meshcat's ``/meshcat``."""

GEOMETRY_CHOICES = ("auto", "collision", "visual")
"""Values of the ``geometry`` switch."""

AUTO_VISUAL_LIMIT = 4_000_000
"""``geometry="auto"`` shows visual meshes up to this many bytes of mesh files [bytes],
collision meshes above (panda's visual .dae files are 10.6 MB, its collision .stl 0.12 MB)."""

MAX_GEOMETRY_ELEMENTS = 500
"""A geometry set (visual or collision) with more ``<visual>``/``<collision>`` elements than
this is not loaded for a page (counted from the URDF text first): Pinocchio's geometry
loading grows faster than linearly (0.03 s for 500 boxes, 0.3 s for 1000, 3 s for 2000,
minutes for 8000, uninterruptible meanwhile), and real arms have tens."""

GHOST_MESH_LIMIT = 1_500_000
"""The ghost uses the lightest mesh set up to this many bytes [bytes], else a stick figure
(kinova: 7 MB of collision .dae, drawn as cylinders between its joints instead)."""

ROBOT_COLOR = (0.6, 0.6, 0.65)
"""RGB [0, 1] of a robot drawn as a skeleton (a URDF without geometry)."""

FAULT_COLOR = (0.9, 0.1, 0.1)
"""RGB [0, 1] of a faulty joint's link from its fault onset on."""

GHOST_COLOR = (0.1, 0.8, 0.35)
"""RGB [0, 1] of the reference-posture ghost."""

GHOST_OPACITY = 0.35
"""Opacity of the ghost [0, 1]."""

MARKER_COLOR = (1.0, 0.55, 0.0)
"""RGB [0, 1] of the fault-onset marker rings."""

DETECTION_COLOR = (0.0, 0.45, 0.7)
"""RGB [0, 1] of the rings on the joints a fault detector isolated, from its detection (S25)."""

BACKGROUND_TOP = (0.97, 0.97, 0.98)
"""RGB [0, 1] at the top of the background gradient."""

BACKGROUND_BOTTOM = (0.86, 0.87, 0.9)
"""RGB [0, 1] at the bottom of the background gradient."""

_STEP_GAP = 1e-3
"""Width [s] of the colour ramp at a fault onset (a step, to the eye)."""


def _hex(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


@dataclass(frozen=True)
class FrameSchedule:
    """Which stored samples are shown, at the display rate.

    Attributes:
        times: Display times k / fps [s], (K,), starting at the first sample's time.
        indices: Index of the stored sample nearest to each display time, (K,).
        fps: Display rate [frames/s].
    """

    times: np.ndarray
    indices: np.ndarray
    fps: float

    def __len__(self) -> int:
        return int(self.times.size)


def frame_schedule(t: np.ndarray, fps: float) -> FrameSchedule:
    """Subsample sample times ``t`` to ``fps`` frames per second of simulated time.

    Frame k is shown at t[0] + k / fps and uses the sample nearest to that time (the
    simulator's samples are far denser than the display rate), so playback is real time.

    Raises:
        ParameterError: ``fps`` is not in [1, 240], or ``t`` is empty or not increasing.
    """
    if not (is_real(fps) and math.isfinite(fps) and 1.0 <= fps <= 240.0):
        raise ParameterError("fps", fps, "a number of frames per second in [1, 240]")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ParameterError("result.t", t.shape, "a non-empty 1-D array of times [s]")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ParameterError("result.t", "non-increasing", "strictly increasing times [s]")
    n = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    times = t[0] + np.arange(n) / fps
    right = np.clip(np.searchsorted(t, times), 1, max(t.size - 1, 1))
    left = right - 1
    if t.size == 1:
        indices = np.zeros(n, dtype=int)
    else:
        indices = np.where(np.abs(t[left] - times) <= np.abs(t[right] - times), left, right)
    return FrameSchedule(times=times, indices=indices.astype(int), fps=float(fps))


def fault_onsets(result: Result, robot: RobotModel) -> np.ndarray:
    """Per-joint fault onset [s] (inf for healthy joints), length nv.

    A joint is faulty from the earliest onset among the faults that act on it
    (``result.scenario["faults"][i]["joints"]``, None meaning all joints; S2-S3).

    Raises:
        UnknownJointError: a fault names a joint the robot does not have.
    """
    onsets = np.full(robot.nv, math.inf)
    for fault in result.scenario.get("faults") or []:
        onset = float(fault.get("onset", 0.0))
        joints = fault.get("joints")
        idx = range(robot.nv) if joints is None else [robot.joint_index(j) for j in joints]
        for i in idx:
            onsets[i] = min(onsets[i], onset)
    if not result.scenario.get("faults") and math.isfinite(result.fault_onset):
        onsets[:] = result.fault_onset  # a result without its fault list: mark every joint
    return onsets


def robot_for(
    result: Result,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    *,
    result_dir: str | os.PathLike[str] | None = None,
) -> RobotModel:
    """Rebuild the robot of a result from ``result.scenario["robot"]``.

    Loads the stored URDF path when that file exists (with the stored locked joints, so a
    registry arm loaded from its path is the same arm), else the stored name.

    The paths stored with the run are the sender's data, not a grant
    (docs/scenario-format.md, "Trust model"): a stored package dir is searched, for
    ``package://`` URIs only, when it lies inside ``result_dir`` (the folder the result was
    loaded from) or inside one of ``package_dirs`` (the caller's grant); any other is
    withheld, and a mesh only it could supply is skipped with a warning. Likewise the
    stored URDF's own folder supplies meshes only when the URDF lies inside ``result_dir``,
    one of ``package_dirs``, pinftc's shipped robots, example-robot-data or
    ``ROS_PACKAGE_PATH`` (else ``RobotModel.urdf_dir_granted`` is False
    and its meshes are skipped with a warning).

    Args:
        result: The run.
        package_dirs: Your package dirs (any folder: a grant), searched first.
        result_dir: The folder the result was loaded from (``pinftc view RUN_DIR``), or
            None when unknown (then only ``package_dirs`` can re-grant stored folders).

    Raises:
        ModelError: the scenario names no robot, or it cannot be loaded.
    """
    spec = result.scenario.get("robot")
    if not isinstance(spec, dict) or not (spec.get("name") or spec.get("urdf")):
        raise ModelError(
            "the result's scenario names no robot (scenario['robot'] with 'name' or 'urdf'); "
            "pass robot=load_robot(...)"
        )
    urdf = spec.get("urdf")
    source = str(urdf) if urdf and Path(urdf).is_file() else str(spec.get("name") or urdf)
    locked = spec.get("locked_joints")
    stored = spec.get("package_dirs") or []
    if not (isinstance(stored, list) and all(isinstance(d, str) for d in stored)):
        raise ModelError(
            f"the result's scenario['robot']['package_dirs'] must be a list of folders, "
            f"got {stored!r}"
        )
    grants = stored_grants(stored, package_dirs, result_dir)
    try:
        robot = load_robot(
            source,
            package_dirs=grants.search,
            locked_joints=None if locked is None else tuple(locked),
            validate=False,
        )
    except UnknownJointError:
        raise
    except ModelError as exc:
        raise ModelError(f"cannot rebuild the run's robot {source!r}: {exc}") from None
    return apply_stored_grants(robot, grants)


# ---------------------------------------------------------------------------- geometry
def _mesh_bytes(geom: pin.GeometryModel) -> int:
    total = 0
    for obj in geom.geometryObjects:
        path = obj.meshPath
        if path and os.path.isfile(path):
            total += os.path.getsize(path)
    return total


class _Cylinder(mg.Cylinder):
    """A three.js cylinder (axis y) turned to coal's convention (axis z)."""

    def intrinsic_transform(self) -> np.ndarray:
        # meshcat flattens this row-major into three.js's column-major ``matrix``: pass
        # the transpose so the object gets exactly this rotation (y -> z).
        rot = np.array(
            [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0, 0, 0, 1.0]]
        )
        return rot.T


class _MeshFile(mg.MeshGeometry):
    """A mesh file as geometry, under the type name meshcat's viewer expects.

    meshcat 0.3.2's Python side still emits the deprecated ``_meshfile`` (a console warning).
    """

    def lower(self, object_data: Any) -> dict[str, Any]:
        """Three.js JSON of the geometry."""
        return {**super().lower(object_data), "type": "_meshfile_geometry"}


_STL_FACET = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


def _stl_with_normals(contents: bytes) -> bytes:
    """A binary STL with every zero facet normal replaced by the facet's own normal.

    three.js lights a facet by the normal stored in the file; many exporters write
    (0, 0, 0) (example-robot-data's UR collision meshes all do), which renders as a black
    silhouette on which no fault colour shows. ASCII STL and malformed files pass unchanged.
    """
    if len(contents) < 84:
        return contents
    count = int(np.frombuffer(contents, dtype="<u4", count=1, offset=80)[0])
    if len(contents) != 84 + count * _STL_FACET.itemsize:
        return contents  # ASCII ("solid ...") or truncated
    facets = np.frombuffer(contents, dtype=_STL_FACET, count=count, offset=84).copy()
    zero = ~np.any(facets["normal"] != 0.0, axis=1)
    if not zero.any():
        return contents
    v = facets["vertices"][zero].astype(float)
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    facets["normal"][zero] = normal
    return contents[:84] + facets.tobytes()


def _meshcat_geometry(obj: pin.GeometryObject) -> Any | None:
    """The meshcat geometry of a Pinocchio geometry object, or None if unsupported."""
    geom = obj.geometry
    kind = type(geom).__name__
    path = obj.meshPath
    suffix = Path(path).suffix.lower() if path else ""
    if suffix in (".dae", ".stl", ".obj") and os.path.isfile(path):
        if suffix == ".stl":
            fixed = _stl_with_normals(Path(path).read_bytes())
            mesh = mg.StlMeshGeometry.from_stream(io.BytesIO(fixed))
        elif suffix == ".dae":
            mesh = mg.DaeMeshGeometry.from_file(path)
        else:
            mesh = mg.ObjMeshGeometry.from_file(path)
        return _MeshFile(mesh.contents, mesh.mesh_format)
    if kind == "Cylinder":
        return _Cylinder(2.0 * float(geom.halfLength), float(geom.radius))
    if kind == "Sphere":
        return mg.Sphere(float(geom.radius))
    if kind == "Box":
        return mg.Box([float(x) for x in 2.0 * np.asarray(geom.halfSide)])
    if kind == "Capsule":
        from pinocchio.visualize.meshcat_visualizer import createCapsule

        return createCapsule(2.0 * float(geom.halfLength), float(geom.radius))
    if kind == "Ellipsoid":
        return mg.Ellipsoid(np.asarray(geom.radii, dtype=float))
    return None


@dataclass(frozen=True)
class _Part:
    """One displayed geometry object.

    Attributes:
        node: Animated node path (relative to ``/meshcat``).
        geom_id: Index in its geometry model.
        joint: Velocity index of the joint moving it (-1: fixed to the base).
        color: RGB [0, 1] before any fault.
    """

    node: str
    geom_id: int
    joint: int
    color: tuple[float, float, float]


def _corners(obj: pin.GeometryObject) -> np.ndarray:
    """The 8 corners of a geometry's local bounding box [m] (its origin if it has none)."""
    try:
        obj.geometry.computeLocalAABB()
        box = obj.geometry.aabb_local
        lo, hi = np.array(box.min_, dtype=float), np.array(box.max_, dtype=float)
    except (AttributeError, RuntimeError):
        return np.zeros((1, 3))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return np.zeros((1, 3))
    return np.array(
        [
            [(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
            for i in (0, 1)
            for j in (0, 1)
            for k in (0, 1)
        ]
    )


class _Torus(mg.Geometry):
    """A three.js torus (ring in its local x-y plane, axis z)."""

    def __init__(self, radius: float, tube: float) -> None:
        super().__init__()
        self.radius = radius
        self.tube = tube

    def lower(self, object_data: Any) -> dict[str, Any]:
        """Three.js JSON of the geometry."""
        return {
            "uuid": self.uuid,
            "type": "TorusGeometry",
            "radius": self.radius,
            "tube": self.tube,
            "radialSegments": 12,
            "tubularSegments": 48,
        }


def _safe(name: str) -> str:
    return name.replace("/", "_") or "unnamed"


class RunScene:
    """Everything needed to show one run, independent of how it is sent.

    Args:
        result: The run.
        robot: Its robot; rebuilt from ``result.scenario["robot"]`` when None.
        geometry: ``"visual"``, ``"collision"`` or ``"auto"`` (visual meshes unless their
            files exceed :data:`AUTO_VISUAL_LIMIT`, then collision meshes; the kinematic
            skeleton for a URDF without geometry).
        fps: Display rate [frames/s] (frames are subsampled to it; playback is real time).
        package_dirs: Your package dirs for rebuilding the robot (see :func:`robot_for`);
            ignored when ``robot`` is given.

    Raises:
        ParameterError: bad ``geometry``/``fps``, or result arrays that do not match the
            robot.
        ModelError: the robot has no displayable geometry of the requested kind.
    """

    def __init__(
        self,
        result: Result,
        robot: RobotModel | None = None,
        *,
        geometry: str = "visual",
        fps: float = 30.0,
        package_dirs: Sequence[str | os.PathLike[str]] = (),
    ) -> None:
        if geometry not in GEOMETRY_CHOICES:
            raise ParameterError("geometry", geometry, f"one of {', '.join(GEOMETRY_CHOICES)}")
        self.result = result
        self.robot = robot if robot is not None else robot_for(result, package_dirs)
        shown = self._check_arrays()
        self.schedule = frame_schedule(np.asarray(result.t)[:shown], fps)
        self.onsets = fault_onsets(result, self.robot)
        visual = self._load_geometry("visual", geometry)
        collision = self._load_geometry("collision", geometry)
        self._model = self.robot.model
        self._data = self._model.createData()
        self.geometry_kind = self._choose(geometry, visual, collision)
        main = {"visual": visual, "collision": collision}.get(self.geometry_kind)
        if main is None:  # a URDF without any geometry: draw its skeleton
            main = self._skeleton(ROBOT_COLOR, 1.0)
        # The ghost is translucent: the lightest meshes do, or a stick figure when even
        # those would make the file heavy.
        candidates = [
            (_mesh_bytes(g), kind, g)
            for kind, g in (("visual", visual), ("collision", collision))
            if g.ngeoms
        ]
        size, ghost_kind, ghost = min(
            candidates,
            key=lambda c: (c[0], c[1] != self.geometry_kind),
            default=(0, "skeleton", None),
        )
        if ghost is None or size > GHOST_MESH_LIMIT:
            ghost_kind, ghost = "skeleton", self._skeleton(GHOST_COLOR, GHOST_OPACITY)
        self.ghost_kind = ghost_kind
        self._geom = {"robot": main, "reference": ghost}
        self._geom_data = {k: pin.GeometryData(g) for k, g in self._geom.items()}
        self._objects: dict[str, dict[str, Any]] = {}
        self.parts: dict[str, list[_Part]] = {
            key: self._parts(key, gm) for key, gm in self._geom.items()
        }
        if not self.parts["robot"]:
            raise ModelError(
                f"robot {self.robot.name!r} has no {self.geometry_kind} geometry meshcat can show"
            )
        # Parts fixed to the base get one transform, not a keyframe per frame.
        self._static = {p.node for parts in self.parts.values() for p in parts if p.joint < 0}
        self.faulty_joints = [int(i) for i in np.flatnonzero(np.isfinite(self.onsets))]
        # A run with a detector (S25): a blue ring on each isolated joint from detection on.
        detected = result.detected_at
        self.detected_at = detected if np.isfinite(detected) else np.inf
        names = self.robot.joint_names
        self.detected_joints = [
            names.index(n) for n in result.isolated_joints if np.isfinite(detected) and n in names
        ]
        self.marker_radius = 0.1 * self._reach()
        self._marker_offset = self._joint_axes()
        self._q_ref = np.array(
            [self.robot.configuration(a) for a in np.asarray(result.q_ref)[self.schedule.indices]]
        )
        self._q = np.asarray(result.q, dtype=float)[self.schedule.indices]

    # ------------------------------------------------------------------ construction
    def _check_arrays(self) -> int:
        """Validate shapes; the number of leading samples with finite positions."""
        q = np.asarray(self.result.q)
        q_ref = np.asarray(self.result.q_ref)
        n = len(self.result.t)
        if q.shape != (n, self.robot.nq):
            raise ParameterError("result.q", q.shape, f"shape ({n}, {self.robot.nq})")
        if q_ref.shape != (n, self.robot.nv):
            raise ParameterError("result.q_ref", q_ref.shape, f"shape ({n}, {self.robot.nv})")
        finite = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(q_ref), axis=1)
        shown = int(np.argmin(finite)) if not np.all(finite) else n
        if shown == 0:
            raise ParameterError("result.q", "non-finite first sample", "finite joint positions")
        if shown < n:  # a diverged run: show it up to its last finite sample
            warnings.warn(
                f"run has non-finite positions from t = {self.result.t[shown]:g} s; "
                f"showing it up to t = {self.result.t[shown - 1]:g} s",
                PinftcWarning,
                stacklevel=4,
            )
        return shown

    def _load_geometry(self, kind: str, requested: str) -> pin.GeometryModel:
        """The robot's ``kind`` geometry, or none when it has too many elements for a page.

        Raises:
            ModelError: ``kind`` was asked for explicitly and has too many elements.
        """
        count = self.robot.geometry_count(kind)
        if count <= MAX_GEOMETRY_ELEMENTS:
            return self.robot.load_geometry(kind)
        too_many = (
            f"robot {self.robot.name!r} has {count} {kind} geometry elements, more than a "
            f"playback page shows ({MAX_GEOMETRY_ELEMENTS})"
        )
        if requested == kind:
            raise ModelError(f"{too_many}; use geometry='auto'")
        warnings.warn(f"{too_many}: not loaded for the page", PinftcWarning, stacklevel=3)
        return pin.GeometryModel()

    def _choose(
        self, geometry: str, visual: pin.GeometryModel, collision: pin.GeometryModel
    ) -> str:
        if geometry == "collision" and not collision.ngeoms:
            raise ModelError(
                f"robot {self.robot.name!r} has no collision geometry; use geometry='visual'"
            )
        if geometry == "visual" and not visual.ngeoms:
            raise ModelError(
                f"robot {self.robot.name!r} has no visual geometry; use geometry='auto'"
            )
        if geometry != "auto":
            return geometry
        if not (visual.ngeoms or collision.ngeoms):
            return "skeleton"
        if collision.ngeoms and (not visual.ngeoms or _mesh_bytes(visual) > AUTO_VISUAL_LIMIT):
            return "collision"
        return "visual"

    def _parts(self, key: str, geom: pin.GeometryModel) -> list[_Part]:
        parts = []
        objects: dict[str, Any] = {}
        for gid, obj in enumerate(geom.geometryObjects):
            if key == "reference" and obj.parentJoint == 0:
                continue  # the base does not move: its ghost would only hide it
            shape = _meshcat_geometry(obj)
            if shape is None:
                warnings.warn(
                    f"geometry {obj.name!r} ({type(obj.geometry).__name__}) cannot be shown "
                    "in meshcat; skipped",
                    PinftcWarning,
                    stacklevel=3,
                )
                continue
            node = f"{ROOT}/{key}/{_safe(obj.name)}"
            joint = int(obj.parentJoint) - 1
            color = tuple(float(c) for c in np.asarray(obj.meshColor)[:3])
            parts.append(_Part(node=node, geom_id=gid, joint=joint, color=color))  # type: ignore[arg-type]
            scale = np.asarray(obj.meshScale, dtype=float)
            objects[node] = {"shape": shape, "scale": scale, "corners": _corners(obj) * scale}
        self._objects.update(objects)
        return parts

    def _skeleton(self, color: Sequence[float], opacity: float) -> pin.GeometryModel:
        """The arm's kinematic skeleton as geometry, rigid in each link.

        Cylinders join successive joint origins (and the last one to the farthest frame or
        the centre of mass of the last link); a sphere sits on every joint.
        """
        import coal

        model = self._model
        radius = 0.02 * self._reach()
        geom = pin.GeometryModel()

        def add(name: str, joint: int, shape: Any, placement: pin.SE3) -> None:
            obj = pin.GeometryObject(name, joint, placement, shape)
            obj.meshColor = np.array([*color, opacity])
            geom.addGeometryObject(obj)

        def segment(name: str, joint: int, tip: np.ndarray) -> None:
            length = float(np.linalg.norm(tip))
            if length < 1e-6:
                return
            rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), tip / length)
            add(name, joint, coal.Cylinder(radius, length), pin.SE3(rot.matrix(), tip / 2))

        for j in range(1, model.njoints):
            add(f"joint{j}", j, coal.Sphere(1.6 * radius), pin.SE3.Identity())
            if j > 1:  # the segment from the base to joint 1 never moves
                segment(f"link{j - 1}", j - 1, np.array(model.jointPlacements[j].translation))
        last = model.njoints - 1
        tips = [np.array(f.placement.translation) for f in model.frames if f.parentJoint == last]
        tips.append(np.array(model.inertias[last].lever))  # no tool frame: its centre of mass
        if tips:
            segment(f"link{last}", last, max(tips, key=lambda p: float(np.linalg.norm(p))))
        return geom

    def _joint_axes(self) -> list[np.ndarray]:
        """Per joint, a rotation taking z to the joint's axis (the marker ring's axis)."""
        pin.forwardKinematics(self._model, self._data, pin.neutral(self._model))
        out = []
        for j in range(1, self._model.njoints):
            motion = np.array(self._data.joints[j].S, dtype=float).reshape(-1)
            linear, angular = motion[:3], motion[3:]
            axis = angular if np.linalg.norm(angular) > 1e-9 else linear
            rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis).matrix()
            out.append(pin.SE3(rot, np.zeros(3)).homogeneous)
        return out

    def _reach(self) -> float:
        pin.forwardKinematics(self._model, self._data, pin.neutral(self._model))
        pts = [np.array(self._data.oMi[j].translation) for j in range(self._model.njoints)]
        span = max(float(np.linalg.norm(p)) for p in pts)
        return max(span, 0.3)

    # ------------------------------------------------------------------ kinematics
    def placements(self, key: str, q: np.ndarray) -> dict[str, np.ndarray]:
        """Homogeneous placement [m] of every part of ``key`` ("robot"/"reference") at q."""
        geom, gdata = self._geom[key], self._geom_data[key]
        pin.forwardKinematics(self._model, self._data, q)
        pin.updateGeometryPlacements(self._model, self._data, geom, gdata)
        return {p.node: np.array(gdata.oMg[p.geom_id].homogeneous) for p in self.parts[key]}

    def joint_placements(self, q: np.ndarray) -> list[np.ndarray]:
        """Homogeneous placement [m] of every actuated joint frame at q (length nv)."""
        pin.forwardKinematics(self._model, self._data, q)
        return [np.array(self._data.oMi[j + 1].homogeneous) for j in range(self.robot.nv)]

    def frame_poses(self, k: int) -> dict[str, np.ndarray]:
        """Every animated node's placement at display frame ``k``."""
        poses = {
            node: pose
            for key, q in (("robot", self._q[k]), ("reference", self._q_ref[k]))
            for node, pose in self.placements(key, q).items()
            if node not in self._static
        }
        joints = self.joint_placements(self._q[k])
        for j in self.faulty_joints:
            poses[self._marker_node(j)] = joints[j] @ self._marker_offset[j]
        for j in self.detected_joints:
            poses[self._marker_node(j, "detected")] = joints[j] @ self._marker_offset[j]
        return poses

    def _marker_node(self, joint: int, kind: str = "fault") -> str:
        return f"{ROOT}/{kind}/{_safe(self.robot.joint_names[joint])}"

    # ------------------------------------------------------------------ camera
    def _camera(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre of the motion and camera offset from it [m] (world frame)."""
        pts = []
        stride = max(1, len(self.schedule) // 60)
        for k in range(0, len(self.schedule), stride):
            for key, q in (("robot", self._q[k]), ("reference", self._q_ref[k])):
                for node, pose in self.placements(key, q).items():
                    corners = self._objects[node]["corners"]
                    pts += list(corners @ pose[:3, :3].T + pose[:3, 3])
                # np.array copies: Pinocchio returns views into its data.
                pts += [np.array(d.translation) for d in self._data.oMi]
        cloud = np.array(pts)
        lo, hi = cloud.min(axis=0), cloud.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.3)
        # Look along the direction of least motion (the normal of a planar arm's plane).
        _, vecs = np.linalg.eigh(np.cov((cloud - centre).T) + 1e-12 * np.eye(3))
        view = vecs[:, 0]
        if view @ np.array([0.3, -1.0, 0.2]) < 0:
            view = -view
        view[2] = max(float(view[2]), 0.0) + 0.35  # from slightly above, never from below
        view /= np.linalg.norm(view)
        return centre, view * 1.6 * radius

    # ------------------------------------------------------------------ meshcat commands
    def load(self, vis: meshcat.Visualizer) -> None:
        """Send the scene's objects (and the camera) to ``vis``, at frame 0."""
        for key, parts in self.parts.items():
            for part in parts:
                info = self._objects[part.node]
                if key == "robot":
                    material = mg.MeshPhongMaterial(color=_hex(part.color))
                else:
                    material = mg.MeshPhongMaterial(
                        color=_hex(GHOST_COLOR),
                        opacity=GHOST_OPACITY,
                        transparent=True,
                        depthWrite=False,
                    )
                scaled = vis[part.node]["scaled"]
                scaled.set_object(info["shape"], material)
                scaled.set_transform(np.diag(np.append(info["scale"], 1.0)))
        for j in self.faulty_joints:
            node = vis[self._marker_node(j)]
            node.set_object(
                _Torus(self.marker_radius, 0.1 * self.marker_radius),
                mg.MeshPhongMaterial(color=_hex(MARKER_COLOR), opacity=0.6, transparent=True),
            )
        for j in self.detected_joints:
            vis[self._marker_node(j, "detected")].set_object(
                _Torus(1.3 * self.marker_radius, 0.06 * self.marker_radius),
                mg.MeshPhongMaterial(color=_hex(DETECTION_COLOR), opacity=0.8, transparent=True),
            )
        static = self.placements("robot", self._q[0]) | self.placements("reference", self._q[0])
        for node in sorted(self._static):
            vis[node].set_transform(static[node])
        # Red means "faulty" here: hide meshcat's world axes (x is drawn red).
        vis["/Axes"].set_property("visible", False)
        # A light, nearly uniform background (meshcat's default is a blue gradient).
        vis["/Background"].set_property("top_color", list(BACKGROUND_TOP))
        vis["/Background"].set_property("bottom_color", list(BACKGROUND_BOTTOM))
        centre, offset = self._camera()
        # meshcat's orbit controls always look at the world origin: shift the run (and the
        # floor grid and axes with it) so the centre of the motion sits there.
        shift = pin.SE3(np.eye(3), -centre).homogeneous
        for node in (ROOT, "/Grid", "/Axes"):
            vis[node].set_transform(shift)
        # The camera lives in meshcat's y-up "rotated" frame: (x, y, z) -> (x, z, -y).
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
        )
        self.show_frame(vis, 0)

    def show_frame(self, vis: meshcat.Visualizer, k: int) -> None:
        """Place every node at display frame ``k`` and update the fault colours (live)."""
        for node, pose in self.frame_poses(k).items():
            vis[node].set_transform(pose)
        t = float(self.schedule.times[k])
        for part in self.parts["robot"]:
            if part.joint in self.faulty_joints:
                faulty = t >= self.onsets[part.joint]
                rgb = FAULT_COLOR if faulty else part.color
                vis[part.node]["scaled"]["<object>"].set_property("color", [*rgb, 1.0])
        for j in self.faulty_joints:
            vis[self._marker_node(j)]["<object>"].set_property("visible", bool(t >= self.onsets[j]))
        for j in self.detected_joints:
            node = vis[self._marker_node(j, "detected")]["<object>"]
            node.set_property("visible", bool(t >= self.detected_at))

    def animation(self, vis: meshcat.Visualizer) -> Animation:
        """The whole run as a meshcat animation (frame k at time k / fps: real time)."""
        fps = self.schedule.fps
        anim = Animation(default_framerate=fps)
        for k in range(len(self.schedule)):
            with anim.at_frame(vis, k) as frame:
                for node, pose in self.frame_poses(k).items():
                    frame[node].set_transform(pose)
        t0 = float(self.schedule.times[0])
        last = len(self.schedule) - 1
        for part in self.parts["robot"]:
            if part.joint not in self.faulty_joints:
                continue
            onset_frame = (self.onsets[part.joint] - t0) * fps
            keys = self._step_keys(onset_frame, last, list(part.color), list(FAULT_COLOR))
            for frame_no, value in keys:
                anim.at_frame(vis, frame_no)[part.node]["scaled"]["<object>"].set_property(
                    "material.color", "color", value
                )
        rings = [(self._marker_node(j), self.onsets[j]) for j in self.faulty_joints]
        rings += [
            (self._marker_node(j, "detected"), self.detected_at) for j in self.detected_joints
        ]
        for node, start in rings:
            for frame_no, value in self._step_keys((start - t0) * fps, last, False, True):
                anim.at_frame(vis, frame_no)[node]["<object>"].set_property(
                    "visible", "boolean", value
                )
        return anim

    @staticmethod
    def _step_keys(
        onset_frame: float, last: int, before: Any, after: Any
    ) -> list[tuple[float, Any]]:
        """Keyframes of a value that switches from ``before`` to ``after`` at ``onset_frame``."""
        if onset_frame <= 0:
            return [(0.0, after), (float(last), after)]
        if onset_frame > last:
            return [(0.0, before), (float(last), before)]
        gap = _STEP_GAP * 60.0  # in frames; < 1 frame at any display rate up to 60 fps
        gap = min(gap, 0.5)
        return [
            (0.0, before),
            (onset_frame - gap, before),
            (onset_frame, after),
            (float(last), after),
        ]
