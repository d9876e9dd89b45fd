"""Robot models: any URDF through Pinocchio, plus the plant-vs-nominal split (S1).

A :class:`RobotModel` wraps a ``pinocchio.Model`` of a fixed-base serial arm together with
where it came from (URDF path, package dirs, locked joints), so the same arm can be rebuilt
with other inertias (the controller's *nominal* model) or with its visual geometry (the
viewer). :func:`load_robot` accepts a URDF path, a shipped URDF name (``"two_link"``) or an
example-robot-data arm name (``"panda"``, ``"ur5"``, ...).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import os
import re
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import TypeVar

import numpy as np
import pinocchio as pin

from pinftc import mjcf
from pinftc._urdf_checks import check_mimic_joints, check_urdf_xml, warn_zero_efforts
from pinftc._validation import is_real
from pinftc.errors import (
    InvalidInertiaError,
    MeshNotFoundError,
    ModelError,
    ModelStructureError,
    ParameterError,
    PinftcWarning,
    UnknownJointError,
    UnknownRobotError,
    URDFParseError,
)

__all__ = [
    "EXAMPLE_ROBOTS",
    "SHIPPED_ROBOTS",
    "RobotModel",
    "RobotSpec",
    "example_robot_data_share",
    "load_robot",
    "off_chain_joints",
    "package_dirs_for",
    "resolve_mesh",
    "robot_names",
]

STANDARD_GRAVITY = 9.81
"""Gravity used for robots that declare none [m/s²]."""


@dataclass(frozen=True)
class RobotSpec:
    """Where a named robot's URDF lives and how to make it an arm.

    Attributes:
        urdf: Path relative to its root (example-robot-data's ``robots`` folder, or the
            shipped ``urdf`` folder).
        locked_joints: Joints to lock (gripper fingers), at their neutral position.
        gravity: Gravity magnitude [m/s²] this robot is meant to be simulated with.
        shipped: True for URDFs shipped with pinftc, False for example-robot-data.
    """

    urdf: str
    locked_joints: tuple[str, ...] = ()
    gravity: float = STANDARD_GRAVITY
    shipped: bool = False


SHIPPED_ROBOTS: dict[str, RobotSpec] = {
    # Paper Table 1: g = 9.8 m/s².
    "two_link": RobotSpec("two_link.urdf", gravity=9.8, shipped=True),
    # pinftc's own MJCF arm (MuJoCo XML, through pinocchio.buildModelFromMJCF).
    "three_link_mjcf": RobotSpec("three_link_mjcf.xml", shipped=True),
}
"""URDFs shipped with pinftc, by name (loadable with :func:`load_robot`)."""

EXAMPLE_ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        "panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")
    ),
    "ur3": RobotSpec("ur_description/urdf/ur3_robot.urdf"),
    "ur5": RobotSpec("ur_description/urdf/ur5_robot.urdf"),
    "ur10": RobotSpec("ur_description/urdf/ur10_robot.urdf"),
    "kinova": RobotSpec("kinova_description/robots/kinova.urdf"),
    "z1": RobotSpec("z1_description/urdf/z1.urdf", ("jointGripper",)),
    "so100": RobotSpec("so_arm_description/urdf/so100.urdf", ("gripper",)),
    "so101": RobotSpec("so_arm_description/urdf/so101.urdf", ("gripper",)),
    "xarm7": RobotSpec("xarm_description/urdf/xarm7.urdf"),
    "double_pendulum": RobotSpec("double_pendulum_description/urdf/double_pendulum.urdf"),
}
"""Arms from example-robot-data that pinftc lists, by name, with the joints it locks."""

# Joint types whose configuration space is R (integrate is q + v dt).
_EUCLIDEAN_JOINTS = frozenset(
    {
        "JointModelRX",
        "JointModelRY",
        "JointModelRZ",
        "JointModelRevoluteUnaligned",
        "JointModelPX",
        "JointModelPY",
        "JointModelPZ",
        "JointModelPrismaticUnaligned",
    }
)
_SUPPORTED_JOINTS = _EUCLIDEAN_JOINTS | {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}


_MIN_SCALE, _MAX_SCALE = 1e-6, 1e6  # allowed inertia scale factors (RobotModel.scaled)


def robot_names() -> list[str]:
    """All robot names :func:`load_robot` accepts, sorted."""
    return sorted({*SHIPPED_ROBOTS, *EXAMPLE_ROBOTS})


def example_robot_data_share() -> Path | None:
    """The ``share`` folder of the example-robot-data wheel, or None if it is not installed.

    example-robot-data 6.x ships data only (no Python module); its files live under
    ``cmeel.prefix/share``. That folder is a valid Pinocchio ``package_dirs`` entry.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if share.is_dir() else None


def _shipped_urdf_dir() -> Path:
    """The folder holding pinftc's own URDFs: package data, or the repository's ``urdf/``."""
    packaged = Path(str(resources.files("pinftc"))) / "_urdf"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "urdf"


def package_dirs_for(urdf_path: Path, extra: Sequence[str | os.PathLike[str]] = ()) -> list[str]:
    """Package dirs to resolve ``package://`` URIs, in search order.

    User-given dirs first, then ``ROS_PACKAGE_PATH``, then example-robot-data's share
    folder and its ``robots`` folder, then the URDF's own grandparent folder. That last,
    automatic entry only serves ``package://<pkg>/...`` where ``<grandparent>/<pkg>``
    contains the URDF (a URDF directly in its package folder, ``<pkg>/robot.urdf``): it
    never reaches the URDF folder's siblings (docs/scenario-format.md, "Trust model").
    """
    # Absolute, so that a stored scenario replays from any folder.
    dirs: list[str] = [os.path.abspath(os.path.expanduser(os.fspath(d))) for d in extra]
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    share = example_robot_data_share()
    if share is not None:
        dirs += [str(share), str(share / "example-robot-data" / "robots")]
    dirs.append(str(urdf_path.resolve().parent.parent))
    return list(dict.fromkeys(dirs))  # de-duplicate, keep order


def _urdf_folder_is_granted(urdf_path: Path, folders: Sequence[Path]) -> bool:
    """Whether a URDF that a file named (a result, a scenario file) may supply its meshes.

    True when it lies inside one of ``folders`` (the naming file's folder, the folders the
    user granted) or in an installed robot folder: pinftc's shipped URDFs,
    ``ROS_PACKAGE_PATH``, example-robot-data (the user's environment, not the file's).
    """
    automatic = urdf_path.resolve().parent.parent
    installed = [_shipped_urdf_dir()] + [
        Path(d) for d in package_dirs_for(urdf_path) if Path(d).resolve() != automatic
    ]
    return any(_is_within(urdf_path, folder) for folder in [*folders, *installed])


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture C-level stderr (file descriptor 2), where urdfdom prints its reasons."""
    out: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            fd = 2
            saved = os.dup(fd)
        except OSError:  # no usable fd 2 (embedded interpreters): nothing to capture
            yield out
            return
        try:
            os.dup2(tmp.fileno(), fd)
            yield out
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", errors="replace"))


def _parse_reason(stderr_text: str) -> str:
    lines = [ln.strip() for ln in stderr_text.splitlines() if ln.strip()]
    reasons = [ln.removeprefix("Error:").strip() for ln in lines if not ln.startswith("at line")]
    return "; ".join(reasons)


_T = TypeVar("_T")


def _call_urdfdom(build: Callable[[], _T]) -> tuple[_T | None, str]:
    """Run a Pinocchio URDF builder with C stderr captured.

    Returns:
        ``(value, "")`` on success, ``(None, reason)`` when it raises ValueError or
        RuntimeError: the reason urdfdom printed on stderr, else the exception's text.
    """
    with _captured_stderr() as err:
        try:
            value = build()
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    if failure is None:
        return value, ""
    return None, _parse_reason(err[0] if err else "") or str(failure)


def _automatic_dir(urdf_dir: Path) -> Path:
    """The package dir :func:`package_dirs_for` adds by itself: the URDF's grandparent."""
    return urdf_dir.resolve().parent


def _locate_mesh(
    uri: str,
    package_dirs: Sequence[str],
    urdf_dir: Path,
    urdf_dir_granted: bool = True,
    package_xml_within: Sequence[Path] | None = None,
) -> tuple[Path, Path | None, str | None] | None:
    """Where a URDF mesh filename points, the package folder it must stay inside, and why not.

    ``package://pkg/rel`` is looked up as ``<dir>/pkg/rel`` in each package dir (the same
    rule Pinocchio applies) and must stay inside ``<dir>/pkg``. Through the automatic entry
    (the URDF's grandparent) only a package that contains the URDF counts: otherwise the
    third item says why the file is refused. Before that entry, the URDF's own ROS package
    (:func:`_own_package`, inside one of ``package_xml_within`` unless None) serves
    ``package://<its name>/``. ``file://`` and absolute paths are taken as
    they are, anything else relative to the URDF's folder (second item None). None when no
    such file exists.
    """
    if uri.startswith("package://"):
        rel = uri[len("package://") :]
        package, _, inside = rel.partition("/")
        automatic = _automatic_dir(urdf_dir)
        own = _own_package(urdf_dir, package, package_xml_within)
        for d in [*package_dirs, None]:
            if (d is None or Path(d).resolve() == automatic) and own is not None:
                # The URDF's own ROS package (package.xml), before the grandparent guess.
                found = own / inside
                if found.is_file():
                    return found, own, None if urdf_dir_granted else _UNGRANTED_URDF_DIR
                own = None
            if d is None:
                break
            candidate = Path(d) / rel
            if not candidate.is_file():
                continue
            folder = Path(d) / package
            if Path(d).resolve() == automatic and not _is_within(urdf_dir, folder):
                why = (
                    f"found only through the URDF's grandparent folder {automatic}, whose "
                    f"package {package!r} does not contain the URDF"
                )
                return candidate, folder, why
            if Path(d).resolve() == automatic and not urdf_dir_granted:
                return candidate, folder, _UNGRANTED_URDF_DIR
            return candidate, folder, None
        return None
    path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
    if not path.is_absolute():
        path = urdf_dir / path
    return (path, None, None) if path.is_file() else None


_PACKAGE_XML_LIMIT = 1 << 20  # [bytes] a package.xml is a few kB; larger is not one


def _package_xml_name(folder: Path) -> str | None:
    """The ``<name>`` in ``folder/package.xml``, or None (no file, unreadable, not one).

    Parsed with :mod:`xml.etree.ElementTree` (expat: no external entities or DTDs fetched,
    entity-expansion bombs refused), at most 1 MiB read.
    """
    try:
        with open(folder / "package.xml", "rb") as handle:
            data = handle.read(_PACKAGE_XML_LIMIT + 1)
        if len(data) > _PACKAGE_XML_LIMIT:
            return None
        root = ET.fromstring(data)
    except (OSError, ET.ParseError):
        return None
    name = root.find("name") if root.tag == "package" else None
    return name.text.strip() if name is not None and name.text else None


def _own_package(urdf_dir: Path, package: str, within: Sequence[Path] | None = None) -> Path | None:
    """The nearest folder holding ``urdf_dir`` whose ``package.xml`` names ``package``.

    A ROS checkout keeps the URDF inside its package (``src/<pkg>/urdf/arm.urdf`` next to
    ``src/<pkg>/package.xml``), so ``package://<pkg>/`` means that folder whatever its
    name. Only folders containing the URDF count (never a sibling package), and, unless
    ``within`` is None (a URDF you named), only those inside one of ``within`` (a URDF a
    scenario file or a result named: the folders trusted for it).
    """
    if not package:
        return None
    folder = urdf_dir.resolve()
    for candidate in (folder, *folder.parents):
        if within is not None and not any(_is_within(candidate, w) for w in within):
            return None  # above every trusted folder: the ones higher up are too
        if _package_xml_name(candidate) == package:
            return candidate
    return None


_UNGRANTED_URDF_DIR = (
    "in the folder of a URDF named by a result or scenario file, which is neither inside "
    "that file's folder nor in a folder you granted"
)


def _is_within(path: Path, root: Path) -> bool:
    """True when ``path`` (symlinks resolved) lies inside ``root`` (resolved)."""
    try:
        return path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError):  # a symlink loop: not inside anything
        return False


def _refusal(located: tuple[Path, Path | None, str | None], roots: Sequence[Path]) -> str | None:
    """Why a located mesh may not be read, or None when it may.

    A package mesh must stay in its package; any other in one of ``roots``.
    """
    found, package, why = located
    if why is not None:
        return why
    if package is not None:
        return None if _is_within(found, package) else f"outside its package folder {package}"
    if any(_is_within(found, root) for root in roots):
        return None
    return "outside the URDF's folder and the package dirs you gave"


def _mesh_roots(
    urdf_dir: Path, package_dirs: Sequence[str], lookup_only: Sequence[str]
) -> list[Path]:
    """Folders any mesh path may point into: the URDF's folder and the granted package dirs.

    Not the automatic grandparent entry, nor package dirs that serve ``package://`` lookup
    only (those stored with a result).
    """
    automatic = _automatic_dir(urdf_dir)
    skip = set(lookup_only)
    return [urdf_dir] + [
        Path(d) for d in package_dirs if d not in skip and Path(d).resolve() != automatic
    ]


def resolve_mesh(uri: str, package_dirs: Sequence[str], urdf_dir: Path) -> Path | None:
    """The file a URDF mesh filename refers to, or None if it does not exist or is off limits.

    ``package://pkg/rel`` is looked up as ``<dir>/pkg/rel`` in each package dir (the same
    rule Pinocchio applies), ``file://`` and absolute paths as they are, anything else
    relative to the URDF's folder. Only files inside the package folder (for
    ``package://``), the URDF's folder or one of ``package_dirs`` count (after resolving
    symlinks and ``..``); the URDF's grandparent (the automatic entry of
    :func:`package_dirs_for`) serves only ``package://`` URIs whose package contains the
    URDF: a URDF cannot point at an arbitrary local file (docs/scenario-format.md, "Trust
    model").
    """
    located = _locate_mesh(uri, package_dirs, urdf_dir)
    if located is None:
        return None
    refused = _refusal(located, _mesh_roots(urdf_dir, package_dirs, ()))
    return located[0] if refused is None else None


def _geometry_elements(root: ET.Element, kind: str) -> list[tuple[ET.Element, ET.Element, str]]:
    """(parent link, the visual/collision element, link name) for every element of ``kind``."""
    out = []
    for link in root.iter("link"):
        for element in link.findall(kind):
            out.append((link, element, str(link.get("name", "?"))))
    return out


def _parse_urdf_xml(urdf_path: Path) -> ET.Element:
    try:
        return ET.parse(urdf_path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise URDFParseError(str(urdf_path), str(exc)) from None


def _build_model(urdf_path: Path) -> pin.Model:
    if urdf_path.is_dir():
        raise URDFParseError(str(urdf_path), "is a folder, not a URDF/MJCF file")
    if mjcf.is_mjcf(urdf_path):
        return mjcf.build_model(urdf_path)
    if not urdf_path.is_file():
        raise URDFParseError(str(urdf_path), "file does not exist")
    with _captured_stderr() as err:
        try:
            model: pin.Model | None = pin.buildModelFromUrdf(str(urdf_path))
            failure = ""
        except (ValueError, RuntimeError) as exc:
            model, failure = None, str(exc)
    stderr_text = err[0] if err else ""
    if model is None:
        raise URDFParseError(str(urdf_path), _parse_reason(stderr_text) or failure)
    _raise_inertial_failures(stderr_text)
    return model


_INERTIAL_FAILURE = re.compile(r"Could not parse inertial element for Link \[(.*?)\]")


def _raise_inertial_failures(stderr_text: str) -> None:
    """Raise on an ``<inertial>`` urdfdom could not parse (it goes on with zero inertia)."""
    match = _INERTIAL_FAILURE.search(stderr_text)
    if match is None:
        return
    lines = [ln.strip().removeprefix("Error:").strip() for ln in stderr_text.splitlines()]
    reasons = [ln for ln in lines if ln.startswith("Inertial:")]
    reason = reasons[0] if reasons else "a number does not parse"
    raise InvalidInertiaError(
        match.group(1), f"urdfdom could not parse its <inertial> element ({reason})"
    )


def _resolve_source(source: str | os.PathLike[str]) -> tuple[Path, RobotSpec | None, str]:
    """The URDF of a robot name or path, its registry entry (None for a path) and its name.

    A registry name (a ``str``) always means the registry's URDF, never a file of that name
    in the current folder; anything else (and every ``os.PathLike``) is a path.
    """
    if not isinstance(source, (str, os.PathLike)):
        raise ParameterError(
            "robot", source, f"a URDF/MJCF path or one of the names {', '.join(robot_names())}"
        )
    text = os.fspath(source)
    if isinstance(source, str) and text in SHIPPED_ROBOTS:
        spec = SHIPPED_ROBOTS[text]
        return _shipped_urdf_dir() / spec.urdf, spec, text
    if isinstance(source, str) and text in EXAMPLE_ROBOTS:
        spec = EXAMPLE_ROBOTS[text]
        share = example_robot_data_share()
        if share is None:
            raise ModelError(
                f"robot {text!r} comes from example-robot-data, which is not installed "
                "(pip install example-robot-data)"
            )
        return share / "example-robot-data" / "robots" / spec.urdf, spec, text
    path = Path(text).expanduser()
    looks_like_path = (
        not isinstance(source, str)
        or path.suffix.lower() in (".urdf", *mjcf.MJCF_SUFFIXES)
        or os.sep in text
        or "/" in text
    )
    if path.is_file():
        return path, None, path.stem
    if not looks_like_path and not path.exists():
        raise UnknownRobotError(text, robot_names())
    what = "is a folder, not a URDF/MJCF file" if path.is_dir() else "does not exist"
    raise URDFParseError(str(path), f"not a robot name, so taken as a path, and the file {what}")


def _rename_clashing_joints(model: pin.Model, joint_ids: Sequence[int]) -> None:
    """Rename, in place, each joint to be locked whose name is also another frame's name.

    ``buildReducedModel`` looks a locked joint's frame up by name and fails when a link has
    the same name (example-robot-data so100: joint and link both called ``gripper``). The
    locked joint disappears from the reduced model, so its new name only labels a frame.
    """
    for jid in joint_ids:
        name = str(model.names[jid])
        if sum(1 for f in model.frames if f.name == name) < 2:
            continue
        new_name = f"{name}_locked_joint"
        model.names[jid] = new_name
        for fid, frame in enumerate(model.frames):
            if frame.name == name and frame.type == pin.FrameType.JOINT:
                frame.name = new_name
                model.frames[fid] = frame


def off_chain_joints(model: pin.Model, locked: Sequence[str] = ()) -> list[str]:
    """The joints off the arm's main chain, in the model's order (``--lock-branches``).

    The main chain starts at the base and, wherever the joint tree forks, follows the child
    subtree holding the longest chain of joints. Where two subtrees tie (a gripper's two
    fingers), the chain ends: every joint below the fork is off it. Joints in ``locked``
    count as fixed (their subtrees hang from their parent).

    Args:
        model: A Pinocchio model (before or after locking joints).
        locked: Joints to treat as locked already.

    Returns:
        The names of the joints to lock so that what remains is a serial arm (empty for one).
    """
    skip = set(locked)
    names = [str(n) for n in model.names]
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        if names[j] in skip:
            continue
        parent = int(model.parents[j])
        while parent != 0 and names[parent] in skip:
            parent = int(model.parents[parent])
        children[parent].append(j)
    depth = [0] * model.njoints  # joints on the longest chain from j down, j included
    for j in range(model.njoints - 1, 0, -1):  # children come after their parent
        depth[j] = 1 + max((depth[c] for c in children[j]), default=0)
    chain, node = set(), 0
    while children[node]:
        ranked = sorted(children[node], key=lambda c: depth[c], reverse=True)
        if len(ranked) > 1 and depth[ranked[0]] == depth[ranked[1]]:
            break  # a tie: no branch is the arm
        node = ranked[0]
        chain.add(node)
    return [names[j] for j in range(1, model.njoints) if names[j] not in skip and j not in chain]


def _validate_structure(model: pin.Model, name: str) -> None:
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname()
        if kind == "JointModelFreeFlyer":
            raise ModelStructureError(
                f"{name}: joint {model.names[j]!r} is a floating base; pinftc needs a "
                "fixed-base serial arm"
            )
        if kind not in _SUPPORTED_JOINTS:
            raise ModelStructureError(
                f"{name}: joint {model.names[j]!r} has unsupported type {kind}; "
                "pinftc supports 1-dof revolute, continuous and prismatic joints"
            )
        if model.parents[j] != j - 1:
            children = [
                model.names[c]
                for c in range(1, model.njoints)
                if model.parents[c] == model.parents[j] and c != j
            ]
            off = off_chain_joints(model)
            raise ModelStructureError(
                f"{name}: the model is branched: joint {model.names[j]!r} hangs from "
                f"{model.names[model.parents[j]]!r}, not from the previous joint "
                f"{model.names[j - 1]!r} (siblings: {children}); pinftc needs a serial arm: "
                f"lock the joint{'s' if len(off) > 1 else ''} off its main chain "
                f"({', '.join(off)}) "
                f"(command line: --lock-branches, or --lock {' '.join(off)}; Python: "
                "load_robot(..., lock_branches=True) or locked_joints=[...]; scenario file: "
                "robot.locked_joints)"
            )
    if model.nv == 0:
        raise ModelStructureError(f"{name}: the model has no actuated joint")


def _validate_limits(model: pin.Model, name: str) -> None:
    """Refuse position limits with lower > upper (1-dof joints; continuous joints have none)."""
    for j in range(1, model.njoints):
        if model.nqs[j] != 1:
            continue
        iq = model.idx_qs[j]
        lower, upper = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
        if lower > upper:
            raise ModelStructureError(
                f"{name}: joint {model.names[j]!r} has position limits lower = {lower:g} > "
                f"upper = {upper:g}; swap them in the URDF's <limit>"
            )


def _validate_inertias(model: pin.Model, name: str) -> None:
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        link = _body_name(model, j)
        mass = float(inertia.mass)
        if not np.isfinite(mass) or mass <= 0.0:
            raise InvalidInertiaError(link, f"mass must be > 0 kg, got {mass!r} (robot {name})")
        rot = np.asarray(inertia.inertia)
        if not np.all(np.isfinite(rot)):
            raise InvalidInertiaError(link, f"rotational inertia is not finite (robot {name})")
        eig = np.linalg.eigvalsh(0.5 * (rot + rot.T))
        tol = 1e-12 * max(1.0, float(np.max(np.abs(eig))))
        if eig[0] < -tol:
            raise InvalidInertiaError(
                link,
                f"rotational inertia is not positive semi-definite (eigenvalues "
                f"{np.array2string(eig, precision=4)} kg m²) (robot {name})",
            )
        # Physical consistency (triangle inequality of principal moments).
        if eig[0] + eig[1] < eig[2] - tol or eig.sum() < 0:
            raise InvalidInertiaError(
                link,
                f"principal moments {np.array2string(eig, precision=4)} kg m² violate the "
                f"triangle inequality I1 + I2 >= I3 (robot {name}): no rigid body has them. "
                "To simulate the model anyway, skip the physical checks: "
                "load_robot(..., validate=False), pinftc run --no-validate, or "
                "validate = false in the scenario file's [robot] table",
            )


def _body_name(model: pin.Model, joint_id: int) -> str:
    """The URDF link moved by a joint (first body frame attached to it)."""
    for frame in model.frames:
        if frame.parentJoint == joint_id and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return str(model.names[joint_id])


def _validate_dynamics(model: pin.Model, name: str) -> None:
    data = model.createData()
    q = pin.neutral(model)
    v = np.zeros(model.nv)
    try:
        a = pin.aba(model, data, q, v, np.zeros(model.nv))
        mass_matrix = pin.crba(model, data, q)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(
            f"{name}: forward dynamics failed at the neutral configuration: {exc}"
        ) from None
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        joint = _joint_of_velocity_index(model, int(bad[0]))
        raise InvalidInertiaError(
            _body_name(model, joint),
            f"forward dynamics are not finite at the neutral configuration (joint "
            f"{model.names[joint]!r}; robot {name})",
        )
    mass_matrix = np.triu(mass_matrix) + np.triu(mass_matrix, 1).T
    if np.linalg.eigvalsh(mass_matrix)[0] <= 0.0:
        raise ModelError(f"{name}: the joint-space mass matrix is not positive definite")


def _joint_of_velocity_index(model: pin.Model, index: int) -> int:
    for j in range(1, model.njoints):
        if model.idx_vs[j] <= index < model.idx_vs[j] + model.nvs[j]:
            return j
    return model.njoints - 1


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A fixed-base serial arm: a Pinocchio model plus where it came from.

    Build one with :func:`load_robot`. Instances are immutable; :meth:`scaled` and
    :meth:`with_inertias_from` return new models for the controller's nominal dynamics.

    Attributes:
        model: The Pinocchio model (gravity already set).
        name: Short name (registry name or URDF stem).
        urdf_path: The URDF or MJCF file the model was built from.
        package_dirs: Where ``package://`` URIs are resolved, in search order.
        locked_joints: Joints removed with ``buildReducedModel``.
        inertia_scale: Factor applied to every link's mass and rotational inertia.
        catalog_name: The :func:`robot_names` entry it was loaded from (``"panda"``), or
            None for a URDF given by path. Per-arm defaults (home posture, the paper arm's
            gains) key on this, never on the file name.
        validated: Whether :func:`load_robot` ran the physical checks (``validate``).
        lookup_only_dirs: Those of ``package_dirs`` that serve ``package://`` lookup only
            and never let an absolute or relative mesh path in (folders stored with a
            result, see :func:`pinftc.viewer.scene.robot_for`).
        withheld_package_dirs: Folders deliberately not searched (stored with a result but
            not granted): a ``package://`` mesh found nowhere else is skipped with a
            warning instead of raising :class:`~pinftc.errors.MeshNotFoundError`.
        urdf_dir_granted: Whether meshes may come from the URDF's own folder tree (always,
            except for a URDF named by a result or a scenario file that lies outside that
            file's folder and every folder you granted, see
            :func:`pinftc.viewer.scene.robot_for` and docs/scenario-format.md).
        package_xml_within: Where the URDF's own ROS package (the nearest ``package.xml``
            above it naming a ``package://`` package) may lie: None for a URDF you named
            (anywhere above it), else these folders (a URDF named by a scenario file or a
            result: that file's folder and the folders you granted).
    """

    model: pin.Model
    name: str
    urdf_path: Path
    package_dirs: tuple[str, ...] = ()
    locked_joints: tuple[str, ...] = ()
    inertia_scale: float = 1.0
    lookup_only_dirs: tuple[str, ...] = ()
    withheld_package_dirs: tuple[str, ...] = ()
    urdf_dir_granted: bool = True
    _reference_q: np.ndarray | None = field(default=None, repr=False)
    package_xml_within: tuple[Path, ...] | None = None
    catalog_name: str | None = None
    validated: bool = True

    def __repr__(self) -> str:
        # The dataclass repr would print Pinocchio's whole model dump.
        scale = "" if self.inertia_scale == 1.0 else f", inertia_scale={self.inertia_scale:g}"
        return (
            f"RobotModel(name={self.name!r}, nv={self.nv}, joints={list(self.joint_names)}, "
            f"urdf={str(self.urdf_path)!r}{scale})"
        )

    @property
    def user_package_dirs(self) -> tuple[str, ...]:
        """The package dirs given by the user.

        Not those that :func:`~pinftc.robot.package_dirs_for` adds.

        Stored with every result (``scenario["robot"]["package_dirs"]``) so that playback
        finds the same meshes without being told again. Withheld stored folders are
        included (they are the run's data, passed on as data: never a grant).
        """
        automatic = set(package_dirs_for(self.urdf_path))
        given = [d for d in self.package_dirs if d not in automatic]
        return tuple(dict.fromkeys([*given, *self.withheld_package_dirs]))

    @property
    def nq(self) -> int:
        """Configuration dimension."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Velocity (and torque) dimension: the number of actuated joints."""
        return int(self.model.nv)

    @property
    def gravity(self) -> float:
        """Gravity magnitude [m/s²]."""
        return float(np.linalg.norm(self.model.gravity.linear))

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joint names, in velocity order."""
        return tuple(str(self.model.names[j]) for j in range(1, self.model.njoints))

    @cached_property
    def link_names(self) -> tuple[str, ...]:
        """The link each joint moves, in velocity order."""
        return tuple(_body_name(self.model, j) for j in range(1, self.model.njoints))

    @cached_property
    def is_euclidean(self) -> bool:
        """True when every joint's configuration space is R (so q ⊕ v = q + v)."""
        return all(
            self.model.joints[j].shortname() in _EUCLIDEAN_JOINTS
            for j in range(1, self.model.njoints)
        )

    @property
    def source_format(self) -> str:
        """``"urdf"`` or ``"mjcf"`` (MuJoCo XML), from the model file's suffix."""
        return "mjcf" if mjcf.is_mjcf(self.urdf_path) else "urdf"

    @property
    def effort_limit(self) -> np.ndarray:
        """URDF effort limits [N m or N], one per joint (0 or inf means none)."""
        return np.array(self.model.effortLimit, dtype=float)

    @property
    def velocity_limit(self) -> np.ndarray:
        """URDF velocity limits [rad/s or m/s]."""
        return np.array(self.model.velocityLimit, dtype=float)

    @property
    def lower_position_limit(self) -> np.ndarray:
        """Lower configuration limits (length nq)."""
        return np.array(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper_position_limit(self) -> np.ndarray:
        """Upper configuration limits (length nq)."""
        return np.array(self.model.upperPositionLimit, dtype=float)

    @property
    def damping(self) -> np.ndarray:
        """URDF ``<dynamics damping>`` viscous coefficients [N m s/rad]."""
        return np.array(self.model.damping, dtype=float)

    @property
    def coulomb_friction(self) -> np.ndarray:
        """URDF ``<dynamics friction>`` Coulomb coefficients [N m]."""
        return np.array(self.model.friction, dtype=float)

    def neutral(self) -> np.ndarray:
        """The neutral configuration (length nq)."""
        return np.array(pin.neutral(self.model))

    def joint_index(self, joint: str | int) -> int:
        """Velocity index of a joint given by name or index.

        Raises:
            UnknownJointError: the name is not an actuated joint; lists the joints.
        """
        if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
            if not 0 <= int(joint) < self.nv:
                raise UnknownJointError(joint, self.joint_names)
            return int(joint)
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise UnknownJointError(joint, self.joint_names) from None

    def configuration(self, angles: np.ndarray | Sequence[float]) -> np.ndarray:
        """Configuration q (length nq) whose joint angles/positions are ``angles`` (length nv).

        For continuous joints (nq = 2 per joint) the angle θ becomes (cos θ, sin θ); this is
        ``integrate(neutral, angles)`` since every supported joint is 1-dof.
        """
        angles = np.asarray(angles, dtype=float)
        if angles.shape != (self.nv,):
            raise ParameterError("angles", angles, f"an array of shape ({self.nv},)")
        if self.is_euclidean:
            return angles.copy()
        return np.array(pin.integrate(self.model, pin.neutral(self.model), angles))

    def angles(self, q: np.ndarray) -> np.ndarray:
        """Joint angles/positions (length nv) of configuration ``q``: ``difference(neutral, q)``."""
        if self.is_euclidean:
            return np.array(q, dtype=float)
        return np.array(pin.difference(self.model, pin.neutral(self.model), q))

    def inverse_dynamics(self, angles: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """RNEA τ = M(q) q̈ + C(q, q̇) q̇ + G(q) at many samples (S1), (T, nv) [N m].

        One ``pinocchio.rneaInParallel`` call (one thread) over the samples, the same
        algorithm as ``pinocchio.rnea`` sample by sample.

        Args:
            angles: Joint angles/positions, (T, nv) [rad] (see :meth:`configuration`).
            v: q̇, (T, nv) [rad/s].
            a: q̈, (T, nv) [rad/s²].
        """
        q = self._configurations(angles)
        v, a = (
            np.asfortranarray(np.asarray(x, dtype=float).reshape(-1, self.nv).T) for x in (v, a)
        )
        out = np.zeros((self.nv, q.shape[1]), order="F")
        if q.shape[1]:
            pin.rneaInParallel(1, pin.ModelPool(self.model, 1), q, v, a, out)
        return np.ascontiguousarray(out.T)

    def mass_matrix_inverse(self, angles: np.ndarray) -> np.ndarray:
        """M(q)⁻¹ at many samples (S1), (T, nv, nv): CRBA per sample, then one stacked inverse.

        Args:
            angles: Joint angles/positions, (T, nv) [rad].
        """
        q = self._configurations(angles)
        data = self.model.createData()
        mass = np.empty((q.shape[1], self.nv, self.nv))
        for k in range(q.shape[1]):
            mass[k] = pin.crba(self.model, data, q[:, k])  # upper triangle filled
        mass = np.triu(mass) + np.swapaxes(np.triu(mass, 1), 1, 2)
        return np.linalg.inv(mass)

    def configurations(self, angles: np.ndarray) -> np.ndarray:
        """:meth:`configuration` of every row of (T, nv) angles, (T, nq)."""
        grid = np.asarray(angles, dtype=float)
        if grid.ndim != 2 or grid.shape[1] != self.nv:
            raise ParameterError("angles", grid.shape, f"an array of shape (samples, {self.nv})")
        if self.is_euclidean:
            return grid
        return np.array([self.configuration(row) for row in grid]).reshape(-1, self.nq)

    def _configurations(self, angles: np.ndarray) -> np.ndarray:
        """:meth:`configurations` as the (nq, T) column-major batch Pinocchio takes."""
        return np.asfortranarray(self.configurations(angles).T)

    def scaled(self, factor: float) -> RobotModel:
        """The same arm with every link's mass and rotational inertia times ``factor``.

        This is the paper's nominal model (S1, "Model uncertainty": 0.98).

        Raises:
            ParameterError: ``factor`` is not a number in [1e-6, 1e6]. The bound is a
                choice: a nominal model a million times lighter or heavier than the plant
                is not a model of it, and far larger factors overflow the dynamics (1e300
                gives infinite inertia matrices and NaN gains downstream).
        """
        if not (is_real(factor) and _MIN_SCALE <= factor <= _MAX_SCALE):
            raise ParameterError("inertia scale", factor, "a number in [1e-06, 1e+06]")
        model = self.model.copy()
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            model.inertias[j] = pin.Inertia(
                float(inertia.mass) * factor,
                np.array(inertia.lever),
                np.array(inertia.inertia) * factor,
            )
        return dataclasses.replace(self, model=model, inertia_scale=self.inertia_scale * factor)

    def with_inertias_from(self, other: RobotModel) -> RobotModel:
        """This arm's kinematics with ``other``'s link inertias (a second URDF as nominal).

        Raises:
            ModelStructureError: ``other`` has different joints.
        """
        if other.joint_names != self.joint_names or other.nq != self.nq:
            raise ModelStructureError(
                f"nominal model {other.name!r} has joints {list(other.joint_names)}, "
                f"expected the plant's {list(self.joint_names)}"
            )
        model = self.model.copy()
        for j in range(1, model.njoints):
            model.inertias[j] = other.model.inertias[j].copy()
        return dataclasses.replace(
            self,
            model=model,
            name=other.name,
            urdf_path=other.urdf_path,
            inertia_scale=other.inertia_scale,
        )

    def mesh_references(self, kind: str = "visual") -> list[tuple[str, str]]:
        """(link, mesh filename as written) for every mesh of the visual or collision geometry.

        Parsed with yourdfpy (XML only: no meshes are loaded).
        """
        import yourdfpy  # lazy: only needed for geometry diagnostics

        urdf = yourdfpy.URDF.load(
            str(self.urdf_path),
            build_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
        refs = []
        for link in urdf.robot.links:
            shapes = link.visuals if kind == "visual" else link.collisions
            for shape in shapes:
                mesh = shape.geometry.mesh if shape.geometry is not None else None
                if mesh is not None:
                    refs.append((str(link.name), str(mesh.filename)))
        return refs

    def geometry_count(self, kind: str = "visual") -> int:
        """The number of ``<visual>`` or ``<collision>`` elements in the URDF (MJCF: ``<geom>``).

        Counted from the XML, without loading any geometry (milliseconds even for thousands
        of elements), so callers can decide before :meth:`load_geometry`, whose cost grows
        faster than linearly with the count.
        """
        if kind not in ("visual", "collision"):
            raise ParameterError("geometry kind", kind, "'visual' or 'collision'")
        if self.source_format == "mjcf":  # every <geom> (included files too): an upper bound
            return mjcf.geom_count(self.urdf_path)
        return len(_geometry_elements(_parse_urdf_xml(self.urdf_path), kind))

    def load_geometry(self, kind: str = "visual") -> pin.GeometryModel:
        """Load the visual or collision geometry (meshes resolved through package dirs).

        Mesh files are looked up with :func:`resolve_mesh`'s rule (relative paths against
        the URDF's folder). A mesh that resolves (symlinks and ``..`` followed) outside its
        package folder, the URDF's folder and the user's package dirs (not counting
        ``lookup_only_dirs`` and the automatic grandparent entry), or that is found only
        through the grandparent entry in a package not containing the URDF, is skipped with
        a :class:`~pinftc.errors.PinftcWarning`: it is never read, so it cannot end up in a
        shared playback page (docs/scenario-format.md, "Trust model"). Pass its folder in
        ``package_dirs`` to allow it. A ``package://`` mesh missing while
        ``withheld_package_dirs`` is not empty is skipped with a warning too, and so is any
        mesh file that does not exist while others of ``kind`` do (a vendor checkout
        missing one file). ``package://<pkg>/`` also resolves to the nearest folder holding
        the URDF whose ``package.xml`` names ``<pkg>`` (a ROS checkout, no package dir needed).

        Args:
            kind: ``"visual"`` or ``"collision"``.

        Raises:
            MeshNotFoundError: none of the ``kind`` meshes exists (a package dir not given).
            ModelError: Pinocchio cannot build the geometry.
        """
        geom_type = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION}
        if kind not in geom_type:
            raise ParameterError("geometry kind", kind, "'visual' or 'collision'")
        if self.source_format == "mjcf":
            full = _build_model(self.urdf_path)
            return self._reduced_geometry(full, mjcf.build_geometry(full, self.urdf_path, kind))
        root = _parse_urdf_xml(self.urdf_path)
        urdf_dir = self.urdf_path.parent
        roots = _mesh_roots(urdf_dir, self.package_dirs, self.lookup_only_dirs)
        if not self.urdf_dir_granted:
            roots = roots[1:]
        missing: list[tuple[ET.Element, ET.Element, str, str]] = []
        meshes = 0
        for link, element, link_name in _geometry_elements(root, kind):
            mesh = element.find("geometry/mesh")
            if mesh is None:
                continue
            meshes += 1
            uri = str(mesh.get("filename", ""))
            located = _locate_mesh(
                uri, self.package_dirs, urdf_dir, self.urdf_dir_granted, self.package_xml_within
            )
            if located is None and uri.startswith("package://") and self.withheld_package_dirs:
                withheld = ", ".join(self.withheld_package_dirs)
                warnings.warn(
                    f"link {link_name!r}: mesh {uri!r} not found in the allowed package dirs "
                    f"(the run's stored folders {withheld} were not searched: they are "
                    "neither inside the result's folder nor in a folder you passed); skipped; "
                    "pass the folder again "
                    "(pinftc view --package-dir, record_html(..., package_dirs=...)) to use it",
                    PinftcWarning,
                    stacklevel=2,
                )
                link.remove(element)
                continue
            if located is None:
                missing.append((link, element, link_name, uri))
                continue
            refused = _refusal(located, roots)
            in_urdf_dir = located[1] is None and _is_within(located[0], urdf_dir)
            if refused is not None and not self.urdf_dir_granted and in_urdf_dir:
                refused = _UNGRANTED_URDF_DIR
            if refused is not None:
                warnings.warn(
                    f"link {link_name!r}: mesh {uri!r} resolves to {located[0].resolve()}, "
                    f"{refused}; skipped (not read, not embedded in playback pages); pass its "
                    "folder as a package dir (--package-dir, package_dirs=) to use it",
                    PinftcWarning,
                    stacklevel=2,
                )
                link.remove(element)
                continue
            mesh.set("filename", str(located[0].resolve()))
        if missing and len(missing) == meshes:  # none found: a package dir is not given
            _, _, link_name, uri = missing[0]
            raise MeshNotFoundError(link_name, uri, self.package_dirs)
        for link, element, link_name, uri in missing:
            # One file missing from a vendor's checkout must not cost the whole playback.
            warnings.warn(
                f"link {link_name!r}: mesh {uri!r} not found (searched package dirs: "
                f"{', '.join(self.package_dirs) or '(none)'}); skipped: the arm is shown "
                f"without it ({len(missing)} of its {meshes} {kind} meshes missing)",
                PinftcWarning,
                stacklevel=2,
            )
            link.remove(element)
        xml = ET.tostring(root, encoding="unicode")
        full = _build_model(self.urdf_path)
        geom, reason = _call_urdfdom(
            lambda: pin.buildGeomFromUrdfString(
                full, xml, geom_type[kind], package_dirs=list(self.package_dirs)
            )
        )
        if geom is None:
            raise ModelError(f"cannot load {kind} geometry of {self.name}: {reason}")
        return self._reduced_geometry(full, geom)

    def _reduced_geometry(self, full: pin.Model, geom: pin.GeometryModel) -> pin.GeometryModel:
        """``geom`` of the unreduced model, moved onto this model (locked joints removed)."""
        if self.locked_joints:
            ids = [full.getJointId(n) for n in self.locked_joints]
            q_ref = self._reference_q if self._reference_q is not None else pin.neutral(full)
            _rename_clashing_joints(full, ids)
            _, geom = pin.buildReducedModel(full, geom, ids, q_ref)
        return geom


def load_robot(
    source: str | os.PathLike[str],
    *,
    package_dirs: Sequence[str | os.PathLike[str]] | None = (),
    locked_joints: Sequence[str] | None = None,
    gravity: float | None = None,
    validate: bool = True,
    lock_branches: bool = False,
) -> RobotModel:
    """Load a fixed-base serial arm.

    Args:
        source: A URDF path, an MJCF path (``.xml`` / ``.mjcf``, MuJoCo's format, through
            ``pinocchio.buildModelFromMJCF``), a shipped arm's name (``"two_link"``,
            ``"three_link_mjcf"``) or an example-robot-data arm (see :func:`robot_names`).
        package_dirs: Extra folders for ``package://`` URIs (searched first); None for
            none, like the default.
        locked_joints: Joints to lock at their neutral position. For named robots the
            default locks the gripper (e.g. panda's fingers, giving 7 dof).
        gravity: Gravity magnitude [m/s²], acting along −z. Default: the robot's own
            (9.8 for ``two_link``, paper Table 1), else 9.81.
        validate: Check the physics: masses > 0, rotational inertias positive
            semi-definite and meeting the triangle inequality, a serial fixed-base
            structure, finite forward dynamics. ``False`` skips these (for third-party
            URDFs with slightly inconsistent inertias). What would make a silently wrong
            model is checked either way: numbers in ``<inertial>`` that do not parse, a zero
            joint axis, a link with two parents, an unlocked ``<mimic>`` joint, position
            limits with lower > upper.
        lock_branches: Also lock every joint off the main chain (:func:`off_chain_joints`:
            a gripper's fingers, a camera mount), at its neutral position; the
            resulting list is ``RobotModel.locked_joints``.

    Returns:
        The robot model.

    Warns:
        PinftcWarning: a URDF given by path has ``effort="0"`` in the ``<limit>`` of a joint
            left unlocked (read as no torque limit).

    Raises:
        UnknownRobotError: ``source`` is neither a path nor a known name.
        URDFParseError: the URDF is missing or malformed (with the parser's reason).
        UnknownJointError: a joint to lock does not exist (lists the joints).
        InvalidInertiaError: a link has a non-positive mass or invalid inertia.
        ModelStructureError: floating base, branches, unsupported joints, a zero axis,
            an unlocked mimic joint, or lower > upper position limits.
        ParameterError: ``package_dirs``, ``locked_joints`` or ``gravity`` is malformed.
    """
    if package_dirs is None:  # like locked_joints=None: the default (no extra folders)
        package_dirs = ()
    if isinstance(package_dirs, (str, os.PathLike)) or not (
        isinstance(package_dirs, Sequence)
        and all(isinstance(d, (str, os.PathLike)) for d in package_dirs)
    ):
        raise ParameterError(
            "package_dirs", package_dirs, "a list of folders (str or Path), e.g. ['meshes/']"
        )
    if not isinstance(validate, bool):
        raise ParameterError("validate", validate, "True or False")
    if not isinstance(lock_branches, bool):
        raise ParameterError("lock_branches", lock_branches, "True or False")
    urdf_path, spec, name = _resolve_source(source)
    if locked_joints is None:
        locked_joints = spec.locked_joints if spec is not None else ()
    elif isinstance(locked_joints, str) or not (
        isinstance(locked_joints, Sequence) and all(isinstance(j, str) for j in locked_joints)
    ):
        raise ParameterError(
            "locked_joints", locked_joints, "a list of joint names (not a single string)"
        )
    locked = tuple(locked_joints)
    full = _build_model(urdf_path)
    mimics: dict[str, str] = {} if mjcf.is_mjcf(urdf_path) else check_urdf_xml(urdf_path)
    all_joints = [str(full.names[j]) for j in range(1, full.njoints)]
    for joint in locked:
        if joint not in all_joints:
            raise UnknownJointError(joint, all_joints)
    if lock_branches:
        locked = (*locked, *off_chain_joints(full, locked))
        if len(locked) == len(all_joints):
            raise ModelStructureError(
                f"{name}: no main chain to keep: the joint tree forks at the base into "
                "branches of equal length; lock joints by name (locked_joints=[...], --lock)"
            )
    q_ref = pin.neutral(full)
    locked_ids = [full.getJointId(j) for j in locked]
    _rename_clashing_joints(full, locked_ids)
    model = pin.buildReducedModel(full, locked_ids, q_ref) if locked else full
    g = gravity if gravity is not None else (spec.gravity if spec else STANDARD_GRAVITY)
    if not (is_real(g) and np.isfinite(g) and g >= 0):
        raise ParameterError("gravity", g, "a finite number >= 0 [m/s²]")
    model.gravity.linear = np.array([0.0, 0.0, -float(g)])
    _validate_limits(model, name)
    if validate:
        _validate_structure(model, name)
        _validate_inertias(model, name)
        _validate_dynamics(model, name)
    check_mimic_joints(name, mimics, locked)
    if mjcf.is_mjcf(urdf_path):
        mjcf.warn_unmodelled(urdf_path, locked)
    if spec is None and not mjcf.is_mjcf(urdf_path):  # catalog arms are known (double_pendulum)
        warn_zero_efforts(urdf_path, locked)
    return RobotModel(
        model=model,
        name=name,
        urdf_path=urdf_path.resolve(),
        package_dirs=tuple(package_dirs_for(urdf_path, package_dirs)),
        locked_joints=locked,
        _reference_q=np.array(q_ref),
        catalog_name=name if spec is not None else None,
        validated=validate,
    )
