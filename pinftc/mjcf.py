"""MuJoCo MJCF arms through Pinocchio's MJCF parser (``pinocchio.buildModelFromMJCF``).

:func:`pinftc.load_robot` sends ``.xml`` / ``.mjcf`` files here; the model then gets the
same validation and defaults as a URDF arm. Before Pinocchio or MuJoCo reads an MJCF
file, every file it names (``<include>``, ``<mesh>``, ``<hfield>``, ``<texture>``, ``<skin>``),
and every file named by the files it includes, recursively, must lie inside the model file's
folder tree under every reading of the name (MJCF has no ``package://`` URIs): a file from a
stranger cannot make pinftc read (and embed in a playback page) an arbitrary local file.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import pinocchio as pin

from pinftc.errors import MeshNotFoundError, ModelError, URDFParseError

__all__ = [
    "MAX_INCLUDED_FILES",
    "MJCF_SUFFIXES",
    "actuator_limits",
    "build_geometry",
    "build_model",
    "check_files",
    "geom_count",
    "is_mjcf",
    "referenced_files",
]

MJCF_SUFFIXES = (".xml", ".mjcf")
"""File suffixes read as MJCF."""

_ACTUATOR_TAGS = frozenset(
    ("general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle")
)
"""MJCF actuator elements driving a joint (``joint=`` transmission)."""

_COMPILER_DIRS = ("meshdir", "texturedir", "assetdir")
"""``<compiler>`` attributes that move where asset files are looked up."""

MAX_INCLUDED_FILES = 1000
"""Most ``<include>`` files followed for one model (a guard against include bombs)."""


def is_mjcf(path: Path) -> bool:
    """True when ``path`` is read as an MJCF file (by its suffix)."""
    return path.suffix.lower() in MJCF_SUFFIXES


def _parse(path: Path) -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise URDFParseError(str(path), f"MJCF: {exc}") from None
    if root.tag != "mujoco":
        raise URDFParseError(str(path), f"MJCF: the root element is <{root.tag}>, not <mujoco>")
    return root


def _candidates(name: str, bases: Sequence[Path]) -> list[Path]:
    """Every path ``name`` may mean: itself if absolute, else under each of ``bases``."""
    path = Path(name)
    if path.is_absolute():
        return [path]
    return list(dict.fromkeys(base / path for base in bases))


def _model_files(path: Path) -> list[tuple[Path, ET.Element]]:
    """The model file and every file it ``<include>``s, recursively, each with its XML root.

    An include is followed wherever MuJoCo or Pinocchio may look for it (the model file's
    folder, the including file's folder); a file that lies outside the model file's folder
    tree is not opened (:func:`check_files` refuses it).

    Raises:
        ModelError: an include cycle, or more than :data:`MAX_INCLUDED_FILES` files.
        URDFParseError: a file is malformed or not ``<mujoco>``.
    """
    top = path.resolve().parent
    out: list[tuple[Path, ET.Element]] = []

    def visit(file: Path, chain: tuple[Path, ...]) -> None:
        if len(out) >= MAX_INCLUDED_FILES:
            raise ModelError(f"{path}: more than {MAX_INCLUDED_FILES} <include>d files")
        root = _parse(file)
        out.append((file, root))
        for element in root.iter("include"):
            name = element.get("file")
            if not name:
                continue
            for candidate in _candidates(name, [path.parent, file.parent]):
                real = candidate.resolve()
                if not (real.is_relative_to(top) and real.is_file()):
                    continue  # outside: never opened (check_files says so); missing: skip
                if real in chain:
                    cycle = " -> ".join(str(f) for f in (*chain, real))
                    raise ModelError(f"{path}: <include> cycle {cycle}")
                visit(real, (*chain, real))

    visit(path, (path.resolve(),))
    return out


def referenced_files(path: Path) -> list[tuple[str, str, Path]]:
    """(element, name as written, a path it may mean) of every file the MJCF names.

    Covers the model file and, recursively, every file it ``<include>``s, and every
    attribute naming a file (``file``, and a cube texture's ``fileright`` ... ``fileback``).
    A relative name is listed under every folder MuJoCo or Pinocchio may resolve it
    against: the model file's folder and the naming file's folder, each alone or joined
    with any ``<compiler>`` ``meshdir``/``texturedir``/``assetdir`` found in any of the
    files (so a name is allowed only if every reading of it stays inside).
    """
    files = _model_files(path)
    sub_dirs = [""] + [
        value
        for _, root in files
        for compiler in root.iter("compiler")
        for key in _COMPILER_DIRS
        if (value := compiler.get(key))
    ]
    out = []
    for file, root in files:
        folders = list(dict.fromkeys([path.parent, file.parent]))
        for element in root.iter():
            for attribute, name in element.attrib.items():
                if not attribute.startswith("file") or not name:
                    continue
                if element.tag == "include":
                    bases = folders
                else:
                    bases = [folder / sub for folder in folders for sub in sub_dirs]
                out += [(element.tag, name, c) for c in _candidates(name, bases)]
    return out


def geom_count(path: Path) -> int:
    """The number of ``<geom>`` elements in the model file and the files it includes."""
    return sum(sum(1 for _ in root.iter("geom")) for _, root in _model_files(path))


def check_files(path: Path) -> None:
    """Refuse an MJCF that names a file outside its folder tree, in any file it includes.

    Raises:
        ModelError: a named file may resolve outside (says which, and why), or an include
            cycle.
        MeshNotFoundError: a named mesh exists under none of its readings.
    """
    root = path.resolve().parent
    meshes: dict[str, bool] = {}
    for tag, name, candidate in referenced_files(path):
        target = candidate.resolve()
        if not target.is_relative_to(root):
            raise ModelError(
                f"{path}: <{tag} file={name!r}> may resolve to {target}, outside the model's "
                "folder; not read (MJCF files, and the files they include, may only name "
                "files in the model file's own folder tree)"
            )
        if tag == "mesh":
            meshes[name] = meshes.get(name, False) or target.is_file()
    for name, found in meshes.items():
        if not found:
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
