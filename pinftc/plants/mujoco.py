"""MuJoCo as the simulated arm: physics the controller's model was not derived from.

:class:`MuJoCoPlant` builds a MuJoCo model of the scenario's robot and steps it with
MuJoCo's own integrator (``mj_forward`` then ``mj_RungeKutta`` or ``mj_Euler``, which is
what ``mj_step`` does) while the controller's command is held (sampled mode, see
:mod:`pinftc.plants.sampled`).

The model:

* a URDF arm is written as MJCF from the Pinocchio model pinftc loaded (same joints, joint
  placements and link inertias, locked joints already merged), to ``<directory>/<robot>
  _mujoco.xml``; MuJoCo needs rotational inertias > 0, so principal moments below
  1e-12 kg m² (the paper arm's point masses) are raised to 1e-12 kg m² and reported;
* an MJCF arm (``load_robot("arm.xml")``) is loaded by MuJoCo from its own file, its
  includes followed (its actuators are replaced, locked joints removed; keyframes keep the
  remaining joints' values; tendons, equality constraints and sensors naming a removed
  joint or actuator are removed, since MuJoCo would refuse them).

Nothing the Pinocchio plant lacks is switched on unless asked: joint damping, friction loss,
joint position limits and contacts are off by default, armature is the Pinocchio model's
(which ``pinocchio.aba`` also includes); an MJCF file's MuJoCo-only physics (stiffness,
gravity compensation, fluid forces, equality constraints, tendons) is removed unless
``keep_mujoco_physics=True``. The motors have no control or force limits: pinftc saturates
the command τ itself, and the faulty torque τ_a = sat(τ) + ψ (S2) must reach the joint
unclipped, as in pinftc's plant. Every such choice is listed in
:meth:`MuJoCoPlant.describe` (logged on ``pinftc.plants.mujoco`` and stored in
``result.scenario["plant"]``).

Plant inputs at every stage: MuJoCo calls its global control callback ``mjcb_control``
inside each ``mj_forwardSkip``, and ``mj_RungeKutta`` sets ``d.time`` to the stage time
t + c_i h and (qpos, qvel) to the stage state before each of its stages. The callback
installed here writes the faulty actuator torque τ_a(t, q, q̇, τ) (S2) to ``ctrl`` (one
motor per joint, gear 1) and τ_d − F(q̇) (S1) to ``qfrc_applied``, so faults, disturbance
and friction are evaluated at every stage exactly as in pinftc's own plant. The callback is
process-global: runs of this plant are serialised by a lock, and other MuJoCo models must
not be stepped in the same process while one runs.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from pinftc._validation import as_float_array
from pinftc.errors import ModelError, ParameterError, PinftcError
from pinftc.mjcf import check_files
from pinftc.plants.base import Plant, PlantInputs
from pinftc.result import atomic_write_text

if TYPE_CHECKING:
    from pinftc.robot import RobotModel
    from pinftc.scenario import Scenario

__all__ = ["MIN_ROTATIONAL_INERTIA", "MuJoCoOptions", "MuJoCoPlant", "mujoco_xml"]

Array = np.ndarray
JointValues = None | Literal["model"] | float | Sequence[float] | Array
"""Off (None), the robot file's own values (``"model"``), or one value / one per joint."""

MIN_ROTATIONAL_INERTIA = 1e-12
"""Principal moments below this [kg m²] are raised to it in the MuJoCo model."""

INTEGRATORS = ("euler", "rk4")
"""The scenario integrators MuJoCo has."""

_LOG = logging.getLogger(__name__)
_CALLBACK_LOCK = threading.Lock()
_CALLBACK_OWNER: list[int | None] = [None]  # thread id of the run holding the lock


def _acquire_callback() -> None:
    """Own the process-global control callback (other threads wait; this one may not nest)."""
    me = threading.get_ident()
    if _CALLBACK_OWNER[0] == me:
        raise PinftcError(
            "a MuJoCo plant run is already running in this thread (MuJoCo's control callback "
            "is process-global): start the second run after the first ends, or in another "
            "process"
        )
    _CALLBACK_LOCK.acquire()
    _CALLBACK_OWNER[0] = me


def _release_callback() -> None:
    _CALLBACK_OWNER[0] = None
    _CALLBACK_LOCK.release()


def _import_mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise ModelError(
            "the MuJoCo plant needs the mujoco package: pip install 'pinftc[mujoco]'"
        ) from None
    return mujoco


def _joint_vector(name: str, value: Any, n: int, unit: str) -> Array:
    expected = f"None, 'model', or one or {n} finite values >= 0" + (f" {unit}" if unit else "")
    try:  # bools and ragged lists are refused too
        arr = as_float_array(name, value).reshape(-1)
    except ParameterError:
        raise ParameterError(name, value, expected) from None
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ParameterError(name, value, expected)
    return arr


@dataclass(frozen=True)
class MuJoCoOptions:
    """What the MuJoCo model adds to the Pinocchio model (each off unless given).

    Attributes:
        damping: Joint viscous damping [N m s/rad]: None (off, as in the Pinocchio plant),
            ``"model"`` (the URDF ``<dynamics damping>`` or MJCF joint damping), or values.
        armature: Rotor inertia added to each joint [kg m²]: None (the Pinocchio model's
            armature, which ABA includes: zero for URDF arms), ``"model"`` (the same), or
            values (the difference is unmodelled).
        frictionloss: Dry joint friction [N m] (a MuJoCo constraint): None (off),
            ``"model"`` (URDF ``<dynamics friction>``), or values.
        contacts: Collide the links' collision geometry (primitives and STL/OBJ meshes of
            a URDF; an MJCF file's own geoms).
        joint_limits: Enforce the joint position limits (the Pinocchio plant has none).
        keep_mujoco_physics: Keep an MJCF file's MuJoCo-only physics (joint stiffness and
            spring reference, gravity compensation, fluid density/viscosity/wind, equality
            constraints, tendons), which the Pinocchio model does not have. Default: off,
            each removed or zeroed and listed in the plant's notes. Kept or not, a tendon
            through a locked joint, and an equality on such a joint, is removed (noted).
        directory: Where the MuJoCo-ready copy of the model is written (default: a
            temporary folder, removed when the run ends).
    """

    damping: JointValues = None
    armature: JointValues = None
    frictionloss: JointValues = None
    contacts: bool = False
    joint_limits: bool = False
    keep_mujoco_physics: bool = False
    directory: str | Path | None = None

    def __post_init__(self) -> None:
        for name in ("damping", "armature", "frictionloss"):
            value = getattr(self, name)
            if value is None or (isinstance(value, str) and value == "model"):
                continue
            if isinstance(value, str):
                raise ParameterError(name, value, "None, 'model', or values >= 0")
            try:  # a ragged list cannot even be counted
                count = as_float_array(name, value).size or 1
            except ParameterError:
                raise ParameterError(name, value, "None, 'model', or finite values >= 0") from None
            _joint_vector(name, value, count, "")
        for name in ("contacts", "joint_limits", "keep_mujoco_physics"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, getattr(self, name), "True or False")
        if self.directory is not None:
            if not isinstance(self.directory, (str, Path)) or "\0" in str(self.directory):
                raise ParameterError("directory", self.directory, "None or a folder path")
            path = Path(self.directory)
            try:
                is_file = path.exists() and not path.is_dir()
            except OSError as exc:  # a name too long, a folder we may not read...
                raise ParameterError("directory", str(path), f"a usable folder ({exc})") from None
            if is_file:
                raise ParameterError("directory", str(path), "a folder (this is a file)")

    def resolve(self, name: str, robot: RobotModel, model_values: Array, unit: str) -> Array:
        """The per-joint values of option ``name`` (zeros when off)."""
        value = getattr(self, name)
        if value is None:
            return model_values.copy() if name == "armature" else np.zeros(robot.nv)
        if isinstance(value, str):
            return model_values.copy()
        return _joint_vector(name, value, robot.nv, unit)


def _fmt(values: Any) -> str:
    return " ".join(repr(float(x)) for x in np.asarray(values, dtype=float).reshape(-1))


def _raised_inertia(rot: Array) -> tuple[Array, Array, bool]:
    """(rotational inertia with principal moments >= the minimum, the moments, changed?)."""
    sym = 0.5 * (rot + rot.T)
    moments, axes = np.linalg.eigh(sym)
    if moments.min() >= MIN_ROTATIONAL_INERTIA:
        return sym, moments, False
    raised = np.maximum(moments, MIN_ROTATIONAL_INERTIA)
    return (axes * raised) @ axes.T, moments, True


def mujoco_xml(
    robot: RobotModel,
    *,
    damping: Array,
    armature: Array,
    frictionloss: Array,
    joint_limits: bool,
    collision: Sequence[str] = (),
    assets: Sequence[str] = (),
) -> tuple[str, list[str]]:
    """MJCF text of ``robot``'s Pinocchio model, and the notes on what was changed.

    One body per joint, placed by the joint placement, carrying the Pinocchio link inertia
    (mass, centre of mass, full rotational inertia about it), one hinge or slide joint and
    one motor (gear 1, no control limits: pinftc saturates the command itself).

    Args:
        robot: The arm.
        damping: Joint damping [N m s/rad], per joint.
        armature: Joint armature [kg m²], per joint.
        frictionloss: Joint dry friction [N m], per joint.
        joint_limits: Write the position limits of bounded joints as ``range``.
        collision: MJCF ``<geom>`` elements of the fixed base, then of each joint's body
            (contacts), or empty.
        assets: MJCF ``<mesh>`` elements the collision geoms use.

    Returns:
        (MJCF text, one note per raised inertia).
    """
    model = robot.model
    notes: list[str] = []
    lines = [
        f"<mujoco model={quoteattr(robot.name + '_mujoco')}>",
        '  <compiler angle="radian" autolimits="true"/>',
    ]
    if assets:
        lines += ["  <asset>", *(f"    {a}" for a in assets), "  </asset>"]
    lines += ["  <worldbody>"]
    if collision:
        lines += [f"    {geom}" for geom in collision[0].splitlines() if geom]
    indent = "    "
    for j in range(1, model.njoints):
        i = j - 1
        placement = model.jointPlacements[j]
        quat = pin.Quaternion(placement.rotation)  # MJCF wants w x y z
        inertia = model.inertias[j]
        rot, moments, raised = _raised_inertia(np.array(inertia.inertia))
        link = robot.link_names[i]
        if raised:
            notes.append(
                f"link {link}: principal rotational inertias {_fmt(moments)} kg m² raised to "
                f"{_fmt(np.maximum(moments, MIN_ROTATIONAL_INERTIA))} kg m² (MuJoCo needs them "
                f"> 0; pinftc's model keeps {_fmt(moments)})"
            )
        kind = model.joints[j].shortname()
        axis = _joint_axis(model, j)
        joint_type = "slide" if "JointModelP" in kind else "hinge"
        attrs = (
            f'name={quoteattr(robot.joint_names[i])} type="{joint_type}" axis="{_fmt(axis)}" '
            f'damping="{float(damping[i])!r}" armature="{float(armature[i])!r}" '
            f'frictionloss="{float(frictionloss[i])!r}"'
        )
        bounded = "RUB" not in kind and "Unbounded" not in kind
        if joint_limits and bounded:
            low = float(model.lowerPositionLimit[model.idx_qs[j]])
            high = float(model.upperPositionLimit[model.idx_qs[j]])
            if math.isfinite(low) and math.isfinite(high) and low < high:
                attrs += f' range="{low!r} {high!r}"'
        full = (rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2], rot[1, 2])
        lines += [
            f'{indent}<body name={quoteattr(link)} pos="{_fmt(placement.translation)}" '
            f'quat="{_fmt([quat.w, quat.x, quat.y, quat.z])}">',
            f'{indent}  <inertial pos="{_fmt(inertia.lever)}" mass="{float(inertia.mass)!r}" '
            f'fullinertia="{_fmt(full)}"/>',
            f"{indent}  <joint {attrs}/>",
        ]
        if collision:
            lines += [f"{indent}  {geom}" for geom in collision[j].splitlines() if geom]
        indent += "  "
    for _ in range(1, model.njoints):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines.append("  </worldbody>")
    lines.append("  <actuator>")
    for name in robot.joint_names:
        lines.append(f'    <motor name={quoteattr(name)} joint={quoteattr(name)} gear="1"/>')
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines), notes


def _joint_axis(model: pin.Model, j: int) -> Array:
    kind = model.joints[j].shortname()
    for suffix, axis in (("X", (1.0, 0, 0)), ("Y", (0, 1.0, 0)), ("Z", (0, 0, 1.0))):
        if kind.endswith(suffix):
            return np.array(axis)
    return np.array(model.joints[j].extract().axis, dtype=float)


def _collision_geoms(robot: RobotModel) -> tuple[list[str], list[str], list[str]]:
    """MJCF geoms of the URDF collision geometry (base, then per joint), mesh assets, notes.

    Meshes come from the geometry Pinocchio loaded (:meth:`RobotModel.load_geometry`, whose
    mesh lookup rules apply); MuJoCo reads STL and OBJ, other formats are left out.
    """
    import coal  # Pinocchio's collision library (hpp-fcl's successor), a pin dependency

    geom_model = robot.load_geometry("collision")
    per_joint = [""] * (robot.nv + 1)
    notes: list[str] = []
    assets: list[str] = []
    for obj in geom_model.geometryObjects:
        j = int(obj.parentJoint)
        shape = obj.geometry
        pos = _fmt(obj.placement.translation)
        quat = pin.Quaternion(obj.placement.rotation)
        where = f'pos="{pos}" quat="{_fmt([quat.w, quat.x, quat.y, quat.z])}"'
        if isinstance(shape, coal.Box):
            geom = f'<geom type="box" size="{_fmt(shape.halfSide)}" {where}/>'
        elif isinstance(shape, coal.Sphere):
            geom = f'<geom type="sphere" size="{shape.radius!r}" {where}/>'
        elif isinstance(shape, coal.Cylinder):
            geom = f'<geom type="cylinder" size="{shape.radius!r} {shape.halfLength!r}" {where}/>'
        elif isinstance(shape, coal.Capsule):
            geom = f'<geom type="capsule" size="{shape.radius!r} {shape.halfLength!r}" {where}/>'
        elif Path(obj.meshPath).suffix.lower() in (".stl", ".obj"):
            mesh = f"mesh{len(assets)}"
            assets.append(
                f'<mesh name="{mesh}" file={quoteattr(str(Path(obj.meshPath).resolve()))} '
                f'scale="{_fmt(obj.meshScale)}"/>'
            )
            geom = f'<geom type="mesh" mesh="{mesh}" {where}/>'
        else:
            notes.append(f"collision shape {obj.name} ({type(shape).__name__}) left out")
            continue
        # Mass comes from the <inertial> elements only.
        per_joint[j] += geom.replace("<geom ", '<geom mass="0" ') + "\n"
    return per_joint, assets, notes


def _zero(value: Any) -> Any:
    """``value`` (a number or MuJoCo 4's polynomial coefficients) set to zero."""
    return [0.0] * len(value) if np.ndim(value) else 0.0


def _mujoco_only_physics(spec: Any, keep: bool, notes: list[str]) -> None:
    """Remove (or, when ``keep``, list) what an MJCF file has and the Pinocchio model lacks.

    Joint stiffness / spring reference / spring-damper, body gravity compensation, fluid
    forces (density, viscosity, wind), equality constraints and tendons: pinocchio's MJCF
    parser reads none of them, so the controller's model and pinftc's plant have none.
    """
    found: list[str] = []
    for joint in spec.joints:
        if np.any(np.asarray(joint.stiffness) != 0):
            found.append(f"joint {joint.name}: stiffness {_fmt(joint.stiffness)} N m/rad")
            if not keep:
                joint.stiffness = _zero(joint.stiffness)
        if np.any(np.asarray(joint.springdamper) != 0):
            found.append(f"joint {joint.name}: springdamper {_fmt(joint.springdamper)}")
            if not keep:
                joint.springdamper = [0.0, 0.0]
        if float(joint.springref) != 0.0 and not keep:
            joint.springref = 0.0  # no force without stiffness; reset for a clean copy
    for body in spec.bodies:
        if float(body.gravcomp) != 0.0:
            found.append(f"body {body.name}: gravcomp {float(body.gravcomp)!r}")
            if not keep:
                body.gravcomp = 0.0
    option = spec.option
    for name, unit in (("density", "kg/m³"), ("viscosity", "Pa s")):
        if float(getattr(option, name)) != 0.0:
            found.append(f"fluid {name} {float(getattr(option, name))!r} {unit}")
            if not keep:
                setattr(option, name, 0.0)
    if np.any(np.asarray(option.wind) != 0):
        found.append(f"wind {_fmt(option.wind)} m/s")
        if not keep:
            option.wind = np.zeros(3)
    for kind, elements in (("equality constraint", spec.equalities), ("tendon", spec.tendons)):
        for element in list(elements):
            label = element.name or "(unnamed)"
            found.append(f"{kind} {label}")
            if not keep:
                spec.delete(element)
    for item in found:
        if keep:
            notes.append(f"MuJoCo-only physics kept: {item} (not in pinftc's model or plant)")
        else:
            notes.append(
                f"MuJoCo-only physics removed: {item} (not in pinftc's model or plant; "
                "keep_mujoco_physics=True keeps it)"
            )


def _qpos_layout(mj: Any, spec: Any) -> list[tuple[str, int, int]]:
    """(name, qpos size, dof count) of the spec's joints, in MuJoCo's qpos order."""
    sizes = {mj.mjtJoint.mjJNT_FREE: (7, 6), mj.mjtJoint.mjJNT_BALL: (4, 3)}
    return [(j.name, *sizes.get(j.type, (1, 1))) for j in spec.joints]


def _trim_keyframes(
    spec: Any, layout: list[tuple[str, int, int]], removed: set[str], notes: list[str]
) -> None:
    """Fit the file's ``<keyframe>``s to the plant's model (MuJoCo refuses them otherwise).

    ``qpos``/``qvel`` keep the values of the joints that stay (the locked joints' are
    dropped; a short key stays short, MuJoCo fills it from ``qpos0``); ``ctrl`` and ``act``
    are emptied (the file's actuators are replaced). A key longer than the file's joints
    (which MuJoCo refuses) is removed. pinftc never reads the keys (the scenario sets the
    state); they stay for whoever opens the written model.
    """
    nq = sum(size for _, size, _ in layout)
    nv = sum(dofs for _, _, dofs in layout)
    for key in list(spec.keys):
        label = key.name or "(unnamed)"
        qpos, qvel = list(key.qpos), list(key.qvel)
        if len(qpos) > nq or len(qvel) > nv:
            spec.delete(key)
            notes.append(
                f"keyframe {label} removed (its qpos/qvel sizes {len(qpos)}/{len(qvel)} exceed "
                f"the file's {nq}/{nv})"
            )
            continue
        changes = []
        if removed and (qpos or qvel):
            kept_q: list[float] = []
            kept_v: list[float] = []
            iq = iv = 0
            for name, size, dofs in layout:
                if name not in removed:
                    kept_q += qpos[iq : iq + size]
                    kept_v += qvel[iv : iv + dofs]
                iq, iv = iq + size, iv + dofs
            key.qpos, key.qvel = kept_q, kept_v
            changes.append("the locked joints' qpos/qvel dropped")
        if list(key.ctrl) or list(key.act):
            key.ctrl, key.act = [], []
            changes.append("ctrl/act dropped (the file's actuators are replaced)")
        if changes:
            notes.append(f"keyframe {label}: {', '.join(changes)}")


def _drop_dangling(
    mj: Any, spec: Any, joints: set[str], actuators: set[str], notes: list[str]
) -> None:
    """Remove what names a removed joint or actuator (MuJoCo refuses to compile it).

    Tendons through a locked joint, then equality constraints on such joints or tendons,
    then sensors of any of them (or of a replaced actuator); each with a note.
    """
    tendons: set[str] = set()
    for tendon in list(spec.tendons):
        gone = [w for w in tendon.path if w.type == mj.mjtWrap.mjWRAP_JOINT and w.target is None]
        if gone:
            tendons.add(tendon.name)
            notes.append(
                f"tendon {tendon.name or '(unnamed)'} removed (it passes through a locked joint)"
            )
            spec.delete(tendon)
    named = {mj.mjtEq.mjEQ_JOINT: joints, mj.mjtEq.mjEQ_TENDON: tendons}
    for equality in list(spec.equalities):
        names = named.get(equality.type)
        if names and (equality.name1 in names or equality.name2 in names):
            what = ", ".join(n for n in (equality.name1, equality.name2) if n)
            notes.append(
                f"equality constraint {equality.name or '(unnamed)'} removed (on {what}, removed)"
            )
            spec.delete(equality)
    kinds = {
        mj.mjtObj.mjOBJ_JOINT: joints,
        mj.mjtObj.mjOBJ_TENDON: tendons,
        mj.mjtObj.mjOBJ_ACTUATOR: actuators,
    }
    for sensor in list(spec.sensors):
        on = [
            name
            for kind, name in ((sensor.objtype, sensor.objname), (sensor.reftype, sensor.refname))
            if name and name in kinds.get(kind, set())
        ]
        if on:
            notes.append(
                f"sensor {sensor.name or '(unnamed)'} removed (it reads {', '.join(on)}, removed)"
            )
            spec.delete(sensor)


class MuJoCoPlant(Plant):
    """The scenario's arm simulated by MuJoCo (sampled mode; see the module docstring).

    Args:
        options: What the MuJoCo model adds (default: nothing, the same rigid bodies as the
            Pinocchio plant); keyword arguments of :class:`MuJoCoOptions` may be given
            instead.

    Raises:
        ModelError: the ``mujoco`` package is missing (install hint), or MuJoCo rejects the
            model (its message).
        ParameterError: bad options; at :meth:`start`, an integrator MuJoCo does not have.
    """

    name: ClassVar[str] = "mujoco"

    def __init__(self, options: MuJoCoOptions | None = None, **kwargs: Any) -> None:
        if options is not None and kwargs:
            raise ParameterError("options", kwargs, "either a MuJoCoOptions or keywords")
        if options is not None and not isinstance(options, MuJoCoOptions):
            raise ParameterError("options", options, "None or a MuJoCoOptions")
        fields = [f.name for f in dataclasses.fields(MuJoCoOptions)]
        unknown = sorted(k for k in kwargs if k not in fields)
        if unknown:
            raise ParameterError("MuJoCoPlant option", unknown[0], f"one of {', '.join(fields)}")
        self.options = options if options is not None else MuJoCoOptions(**kwargs)
        self._mujoco = _import_mujoco()
        self.model: Any = None
        self.data: Any = None
        self.model_file: Path | None = None
        self.notes: list[str] = []
        self._info: dict[str, Any] = {}
        self._folder: tempfile.TemporaryDirectory[str] | None = None

    # -- building ----------------------------------------------------------------------
    def build(self, scenario: Scenario) -> Any:
        """Compile the MuJoCo model for ``scenario`` (called by :meth:`start`).

        Returns:
            The ``mujoco.MjModel``.
        """
        mj = self._mujoco
        robot = scenario.robot
        if scenario.integrator not in INTEGRATORS:
            raise ParameterError(
                "integrator",
                scenario.integrator,
                f"one of {', '.join(repr(i) for i in INTEGRATORS)} for the MuJoCo plant "
                "(MuJoCo has no "
                f"{scenario.integrator}): dataclasses.replace(scenario, integrator='rk4')",
            )
        opts = self.options
        damping = opts.resolve("damping", robot, robot.damping, "[N m s/rad]")
        armature = opts.resolve(
            "armature", robot, np.array(robot.model.armature, dtype=float), "[kg m²]"
        )
        frictionloss = opts.resolve("frictionloss", robot, robot.coulomb_friction, "[N m]")
        notes: list[str] = []
        source_format = getattr(robot, "source_format", "urdf")
        if source_format == "mjcf":
            spec = self._mjcf_spec(robot, damping, armature, frictionloss, notes)
        else:
            collision: list[str] = []
            assets: list[str] = []
            if opts.contacts:
                collision, assets, skipped = _collision_geoms(robot)
                notes += skipped
            xml, raised = mujoco_xml(
                robot,
                damping=damping,
                armature=armature,
                frictionloss=frictionloss,
                joint_limits=opts.joint_limits,
                collision=collision,
                assets=assets,
            )
            notes += raised
            spec = mj.MjSpec.from_string(xml)
        spec.option.timestep = float(scenario.step)
        spec.option.integrator = (
            mj.mjtIntegrator.mjINT_RK4
            if scenario.integrator == "rk4"
            else mj.mjtIntegrator.mjINT_EULER
        )
        spec.option.gravity = np.array(robot.model.gravity.linear, dtype=float)
        flags = int(spec.option.disableflags)
        if not opts.contacts:
            flags |= int(mj.mjtDisableBit.mjDSBL_CONTACT)
        if not opts.joint_limits:
            flags |= int(mj.mjtDisableBit.mjDSBL_LIMIT)
        spec.option.disableflags = flags
        # pinftc clips the command τ itself (saturation, S2's sat); the motors must deliver
        # τ_a = sat(τ) + ψ unclipped, so neither MuJoCo control nor force limits are set.
        for actuator in spec.actuators:
            actuator.ctrllimited = mj.mjtLimited.mjLIMITED_FALSE
            actuator.forcelimited = mj.mjtLimited.mjLIMITED_FALSE
        limits = scenario.torque_limits()
        try:
            model = spec.compile()
        except ValueError as exc:
            raise ModelError(f"MuJoCo rejects the model of {robot.name}: {exc}") from None
        self.model_file = self._model_folder() / f"{robot.name}_mujoco.xml"
        atomic_write_text(self.model_file, spec.to_xml())
        self.notes = notes + self._mapping_notes(
            scenario, damping, armature, frictionloss, limits, source_format
        )
        self._info = {
            "mujoco_version": mj.__version__,
            # A temporary copy is removed when the run ends: not worth a reference.
            "model_file": None if self._folder is not None else str(self.model_file),
            "source": source_format,
            "integrator": scenario.integrator,
            "timestep": float(scenario.step),
            "damping": damping.tolist(),
            "armature": armature.tolist(),
            "frictionloss": frictionloss.tolist(),
            "contacts": opts.contacts,
            "joint_limits": opts.joint_limits,
        }
        for note in self.notes:
            _LOG.info("MuJoCo plant: %s", note)
        self.model = model
        return model

    def _mjcf_spec(
        self,
        robot: RobotModel,
        damping: Array,
        armature: Array,
        frictionloss: Array,
        notes: list[str],
    ) -> Any:
        """The MJCF file's own spec with pinftc's motors, joint parameters and locks."""
        mj = self._mujoco
        check_files(robot.urdf_path)  # what MuJoCo reads is what load_robot allowed
        spec = mj.MjSpec.from_file(str(robot.urdf_path))
        original_actuators = {a.name for a in spec.actuators}
        for actuator in list(spec.actuators):
            notes.append(f"MJCF actuator {actuator.name or '(unnamed)'} replaced by a motor")
            spec.delete(actuator)
        layout = _qpos_layout(mj, spec)
        joints = {j.name: j for j in spec.joints}
        removed: set[str] = set()
        for name in robot.locked_joints:
            if name in joints:
                spec.delete(joints.pop(name))
                removed.add(name)
                notes.append(f"locked joint {name} removed (its body welded at qpos0)")
        _trim_keyframes(spec, layout, removed, notes)
        _drop_dangling(mj, spec, removed, original_actuators - set(robot.joint_names), notes)
        _mujoco_only_physics(spec, self.options.keep_mujoco_physics, notes)
        for i, name in enumerate(robot.joint_names):
            joint = joints[name]
            if np.any(np.asarray(joint.actfrcrange) != 0) or int(joint.actfrclimited) != int(
                mj.mjtLimited.mjLIMITED_FALSE
            ):
                joint.actfrclimited = mj.mjtLimited.mjLIMITED_FALSE
                if np.any(np.asarray(joint.actfrcrange) != 0):
                    notes.append(
                        f"joint {name}: actuatorfrcrange {_fmt(joint.actfrcrange)} N m not "
                        "applied by MuJoCo (it is in the model's effort limits, which pinftc "
                        "applies to the command when the scenario saturates)"
                    )
            if np.ndim(joint.damping):  # MuJoCo 4: a damping polynomial, linear term first
                joint.damping = [float(damping[i])] + [0.0] * (len(joint.damping) - 1)
            else:
                joint.damping = float(damping[i])
            joint.armature = float(armature[i])
            joint.frictionloss = float(frictionloss[i])
            motor = spec.add_actuator()
            motor.name = name
            motor.target = name
            motor.trntype = mj.mjtTrn.mjTRN_JOINT
            motor.set_to_motor()
        return spec

    def _mapping_notes(
        self,
        scenario: Scenario,
        damping: Array,
        armature: Array,
        frictionloss: Array,
        limits: Array | None,
        source_format: str,
    ) -> list[str]:
        robot, opts = scenario.robot, self.options
        out = []
        source = (
            "the model file's effort limits"
            if isinstance(scenario.saturation, str)
            else "the scenario's limits"
        )
        if scenario.saturation is None:
            out.append("saturation: none (the scenario does not saturate); motors unlimited")
        elif limits is None or not np.isfinite(limits).any():
            out.append(
                "saturation: none (saturation='urdf' but the model file gives no finite effort "
                "limits); the motors are unlimited"
            )
        else:
            out.append(
                f"saturation: pinftc clips the command at {_fmt(limits)} N m ({source}); the "
                "motors are unlimited, so the faulty torque τ_a = sat(τ) + ψ is not clipped "
                "again"
            )
        file_damping = robot.damping
        if opts.damping is None:
            out.append(
                f"joint damping: off (the {source_format.upper()} damping {_fmt(file_damping)} "
                "N m s/rad is not applied, as in pinftc's plant)"
            )
        else:
            out.append(f"joint damping: {_fmt(damping)} N m s/rad (not in pinftc's plant)")
        model_armature = np.array(robot.model.armature, dtype=float)
        if np.array_equal(armature, model_armature):
            out.append(f"armature: {_fmt(armature)} kg m² (as in the Pinocchio model)")
        else:
            out.append(
                f"armature: {_fmt(armature)} kg m² (the Pinocchio model has {_fmt(model_armature)})"
            )
        if np.any(frictionloss > 0):
            out.append(f"friction loss: {_fmt(frictionloss)} N m (not in pinftc's plant)")
        else:
            out.append("friction loss: off")
        out.append(f"joint position limits: {'on' if opts.joint_limits else 'off'}")
        out.append(f"contacts: {'on' if opts.contacts else 'off'}")
        if scenario.integrator == "euler":
            out.append(
                "integrator: MuJoCo's Euler is semi-implicit (q̇ first, then q with the new q̇; "
                "damping implicit), pinftc's euler is explicit"
            )
        else:
            out.append("integrator: rk4 (classical tableau, as pinftc's)")
        return out

    def _model_folder(self) -> Path:
        """The ``directory`` option, or a temporary folder removed when the run ends."""
        if self.options.directory is not None:
            directory = Path(self.options.directory)
            try:
                directory.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ParameterError(
                    "directory", str(directory), f"a folder that can be created ({exc})"
                ) from None
            if not directory.is_dir():
                raise ParameterError("directory", str(directory), "a folder, not a file")
            return directory
        self._remove_folder()
        self._folder = tempfile.TemporaryDirectory(prefix="pinftc_mujoco_")
        return Path(self._folder.name)

    def _remove_folder(self) -> None:
        folder, self._folder = self._folder, None
        if folder is not None:
            folder.cleanup()

    # -- running -----------------------------------------------------------------------
    def start(
        self, scenario: Scenario, q: Array, v: Array, *, inputs: PlantInputs | None = None
    ) -> None:
        """Build the model, set the state and install the control callback."""
        mj = self._mujoco
        robot = scenario.robot
        _acquire_callback()  # before building: a nested run fails fast, with nothing made
        try:
            self.model = self.build(scenario)
            self.data = mj.MjData(self.model)
            self._robot = robot
            self._inputs = PlantInputs(scenario) if inputs is None else inputs
            self._rk4 = scenario.integrator == "rk4"
            m = self.model
            joint_ids = [
                mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, name) for name in robot.joint_names
            ]
            self._qadr = np.array([m.jnt_qposadr[j] for j in joint_ids])
            self._dofs = np.array([m.jnt_dofadr[j] for j in joint_ids])
            self._acts = np.array(
                [mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, name) for name in robot.joint_names]
            )
            self._tau = np.zeros(robot.nv)
            self._error: BaseException | None = None
            self._set_state(q, v)
        except BaseException:
            _release_callback()
            self._remove_folder()
            raise
        self._previous_callback = mj.get_mjcb_control()
        mj.set_mjcb_control(self._control)
        self._installed = True

    def finish(self) -> None:
        """Restore the previous control callback; remove the temporary model folder."""
        try:
            if getattr(self, "_installed", False):
                self._mujoco.set_mjcb_control(self._previous_callback)
                self._installed = False
                _release_callback()
        finally:
            self._remove_folder()

    def _set_state(self, q: Array, v: Array) -> None:
        self.data.qpos[self._qadr] = self._robot.angles(q)
        self.data.qvel[self._dofs] = v

    def _pinocchio_q(self, qpos: Array) -> Array:
        angles = qpos[self._qadr]
        return angles if self._robot.is_euclidean else self._robot.configuration(angles)

    def _control(self, m: Any, d: Any) -> None:
        """MuJoCo's control callback: plant inputs at the stage's (t, q, q̇)."""
        try:
            q = self._pinocchio_q(d.qpos)
            v = d.qvel[self._dofs]
            t = float(d.time)
            tau_a, total = self._inputs.torques(t, q, v, self._tau)
            d.ctrl[self._acts] = tau_a
            d.qfrc_applied[self._dofs] = total - tau_a  # τ_d − F(q̇)
        except Exception as exc:  # MuJoCo would only print it; re-raised after the call
            self._error = exc
            d.ctrl[:] = 0.0

    def _raise_callback_error(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    @property
    def q(self) -> Array:
        """Configuration (length nq, Pinocchio's convention)."""
        return self._pinocchio_q(self.data.qpos)

    @property
    def v(self) -> Array:
        """Joint velocities [rad/s]."""
        return np.array(self.data.qvel[self._dofs])

    def accelerate(self, t: float, tau: Array) -> tuple[Array, Array]:
        """``mj_forward`` at t under τ: (q̈, the actuator torque MuJoCo applied)."""
        self._tau = np.array(tau, dtype=float)
        self.data.time = t
        self._mujoco.mj_forward(self.model, self.data)
        self._raise_callback_error()
        return (
            np.array(self.data.qacc[self._dofs]),
            np.array(self.data.actuator_force[self._acts]),
        )

    def advance(self, t: float, tau: Array) -> None:
        """MuJoCo's integrator over one step (after :meth:`accelerate` at t, as ``mj_step``)."""
        if self._rk4:
            self._mujoco.mj_RungeKutta(self.model, self.data, 4)
        else:
            self._mujoco.mj_Euler(self.model, self.data)
        self._raise_callback_error()

    def describe(self) -> dict[str, Any]:
        """Name, MuJoCo version, model file, options and every mapping note."""
        return {"name": self.name, **self._info, "notes": list(self.notes)}
