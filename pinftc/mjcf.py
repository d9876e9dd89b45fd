"""MuJoCo MJCF arms through Pinocchio's MJCF parser (``pinocchio.buildModelFromMJCF``).

:func:`pinftc.load_robot` sends ``.xml`` / ``.mjcf`` files here; the model then gets the
same validation and defaults as a URDF arm. Before Pinocchio or MuJoCo reads an MJCF
file, every file it names (``<include>``, ``<mesh>``, ``<hfield>``, ``<texture>``, ``<skin>``)
must lie inside the model file's folder tree (MJCF has no ``package://`` URIs): a file from a
stranger cannot make pinftc read (and embed in a playback page) an arbitrary local file.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pinocchio as pin

from pinftc.errors import MeshNotFoundError, ModelError, URDFParseError

__all__ = [
    "MJCF_SUFFIXES",
    "actuator_limits",
    "build_geometry",
    "build_model",
    "check_files",
    "is_mjcf",
    "referenced_files",
]

MJCF_SUFFIXES = (".xml", ".mjcf")
"""File suffixes read as MJCF."""

_ACTUATOR_TAGS = frozenset(
    ("general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle")
)
"""MJCF actuator elements driving a joint (``joint=`` transmission)."""

_FILE_ELEMENTS = {"mesh": "meshdir", "hfield": "assetdir", "texture": "texturedir", "skin": ""}


def is_mjcf(path: Path) -> bool:
    """True when ``path`` is read as an MJCF file (by its suffix)."""
    return path.suffix.lower() in MJCF_SUFFIXES


def _parse(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise URDFParseError(str(path), f"MJCF: {exc}") from None


def referenced_files(path: Path) -> list[tuple[str, str, Path]]:
    """(element, name as written, resolved path) of every file the MJCF names."""
    root = _parse(path)
    if root.tag != "mujoco":
        raise URDFParseError(str(path), f"MJCF: the root element is <{root.tag}>, not <mujoco>")
    folder = path.parent
    compiler = root.find("compiler")
    dirs = {
        key: folder / compiler.get(key, compiler.get("assetdir", "")) if compiler is not None
        else folder
        for key in ("meshdir", "texturedir", "assetdir")
    }  # fmt: skip
    out = []
    for element in root.iter():
        name = element.get("file")
        if not name:
            continue
        if element.tag == "include":
            base = folder
        else:
            base = dirs.get(_FILE_ELEMENTS.get(element.tag, ""), folder)
        out.append((element.tag, name, (base / name)))
    return out


def check_files(path: Path) -> None:
    """Refuse an MJCF that names a file outside its folder tree.

    Raises:
        ModelError: a named file lies outside (says which, and how to allow it).
        MeshNotFoundError: a named mesh does not exist.
    """
    root = path.resolve().parent
    for tag, name, resolved in referenced_files(path):
        target = resolved.resolve()
        if not target.is_relative_to(root):
            raise ModelError(
                f"{path}: <{tag} file={name!r}> resolves to {target}, outside the model's "
                "folder; not read (MJCF files may only name files in their own folder tree)"
            )
        if tag == "mesh" and not target.is_file():
            raise MeshNotFoundError(path.stem, name, [str(root)])


def build_model(path: Path) -> pin.Model:
    """The Pinocchio model of an MJCF file (its files checked first, see :func:`check_files`).

    Pinocchio's parser reads a joint's ``actuatorfrcrange`` into ``effortLimit`` but not the
    actuators; their limits are added here (:func:`actuator_limits`), so ``saturation="urdf"``
    and ``pinftc robots`` see the torque the file's motors can give.

    Raises:
        URDFParseError: missing file, malformed XML, or Pinocchio's parser fails.
    """
    if not path.is_file():
        raise URDFParseError(str(path), "file does not exist")
    check_files(path)
    try:
        model = pin.buildModelFromMJCF(str(path))
    except (ValueError, RuntimeError) as exc:
        raise URDFParseError(str(path), f"MJCF: {exc}") from None
    for joint, limit in actuator_limits(path).items():
        if model.existJointName(joint):
            j = model.getJointId(joint)
            if model.joints[j].nv == 1:
                i = model.idx_vs[j]
                model.effortLimit[i] = min(float(model.effortLimit[i]), limit)
    return model


def _limited(value: str | None, autolimits: bool) -> bool:
    """An MJCF ``*limited`` attribute of a given range: "true"/"false", or "auto" (default)."""
    if value is None or value == "auto":
        return autolimits
    return value == "true"


def _numbers(text: str | None, default: list[float]) -> list[float]:
    if text is None:
        return default
    try:
        return [float(x) for x in text.split()]
    except ValueError:
        return default


def _with_includes(path: Path, root: ET.Element, depth: int = 0) -> list[ET.Element]:
    """``root`` and the roots of the files it includes (already checked by check_files)."""
    out = [root]
    if depth > 10:
        return out
    for include in root.iter("include"):
        name = include.get("file")
        if name:
            child = path.parent / name
            out += _with_includes(child, _parse(child), depth + 1)
    return out


def actuator_limits(path: Path) -> dict[str, float]:
    """The joint torque [N m] each joint's actuators can give (the MJCF ``<actuator>`` list).

    A ``<motor>`` on a joint gives the gear's magnitude times its ``ctrlrange`` bound, any
    actuator with a ``forcerange`` gives the gear's magnitude times that bound; where both
    are set the smaller wins (MuJoCo clips at each); several actuators on one joint add
    up. An asymmetric range counts with its larger magnitude (pinftc's saturation is
    symmetric). Default classes (``<default class=...>``, nested) and the files of
    ``<include>`` elements are followed. A joint's own ``actuatorfrcrange`` (read by
    Pinocchio) is combined by :func:`build_model`, again the
    smaller wins. Joints driven by an actuator without limits are left out (no limit).
    """
    roots = _with_includes(path, _parse(path))
    autolimits = True
    defaults: dict[str | None, dict[str, str]] = {}

    def walk(element: ET.Element, inherited: dict[str, str]) -> None:
        own = dict(inherited)
        for child in element:
            if child.tag in _ACTUATOR_TAGS:
                own.update(child.attrib)
        defaults[element.get("class", "main")] = own
        for child in element:
            if child.tag == "default":
                walk(child, own)

    for root in roots:
        compiler = root.find("compiler")
        if compiler is not None and compiler.get("autolimits") == "false":
            autolimits = False
        for top in root.findall("default"):
            walk(top, defaults.get("main", {}))
    totals: dict[str, float] = {}
    for root in roots:
        for section in root.findall("actuator"):
            for actuator in section:
                if actuator.tag not in _ACTUATOR_TAGS or actuator.get("joint") is None:
                    continue
                attrs = {**defaults.get(actuator.get("class", "main"), {}), **actuator.attrib}
                gear = abs(_numbers(attrs.get("gear"), [1.0])[0])
                bounds = []
                ctrl = _numbers(attrs.get("ctrlrange"), [])
                if (
                    actuator.tag == "motor"
                    and len(ctrl) == 2
                    and _limited(attrs.get("ctrllimited"), autolimits)
                ):
                    bounds.append(gear * max(abs(ctrl[0]), abs(ctrl[1])))
                force = _numbers(attrs.get("forcerange"), [])
                if len(force) == 2 and _limited(attrs.get("forcelimited"), autolimits):
                    bounds.append(gear * max(abs(force[0]), abs(force[1])))
                joint = actuator.get("joint", "")
                limit = min(bounds) if bounds else math.inf
                totals[joint] = totals.get(joint, 0.0) + limit
    return {joint: limit for joint, limit in totals.items() if math.isfinite(limit) and limit > 0}


def build_geometry(model: pin.Model, path: Path, kind: str) -> pin.GeometryModel:
    """Visual or collision geometry of an MJCF file (``pinocchio.buildGeomFromMJCF``).

    Raises:
        ModelError: Pinocchio cannot build it, or a file lies outside the allowed folders.
    """
    check_files(path)
    geom_type = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION}
    try:
        return pin.buildGeomFromMJCF(model, str(path), geom_type[kind])
    except (ValueError, RuntimeError) as exc:
        raise ModelError(f"cannot load {kind} geometry of {path.name}: {exc}") from None
