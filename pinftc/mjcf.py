"""MuJoCo MJCF arms through Pinocchio's MJCF parser (``pinocchio.buildModelFromMJCF``).

:func:`pinftc.load_robot` sends ``.xml`` / ``.mjcf`` files here; the model then gets the
same validation and defaults as a URDF arm. Before Pinocchio or MuJoCo reads an MJCF
file, every file it names (``<include>``, ``<mesh>``, ``<hfield>``, ``<texture>``, ``<skin>``),
and every file named by the files it includes, recursively, must lie inside the model file's
folder tree under every reading of the name (MJCF has no ``package://`` URIs): a file from a
stranger cannot make pinftc read (and embed in a playback page) an arbitrary local file.

Each file is parsed once (a small cache keyed by its content) and its nesting depth is
bounded (:data:`MAX_XML_DEPTH`) before anything recursive reads it. Pinocchio's parser
reads neither ``<include>`` nor more than the first body under ``<worldbody>``: a model with
includes, or whose arm is not the first body, reaches it as a merged copy (temporary file,
every asset named by its absolute path) with the arm first.
"""

from __future__ import annotations

import copy
import hashlib
import math
import stat
import tempfile
import threading
import warnings
import xml.etree.ElementTree as ET
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import pinocchio as pin

from pinftc.errors import (
    InvalidInertiaError,
    MeshNotFoundError,
    ModelError,
    ModelStructureError,
    PinftcWarning,
    URDFParseError,
)

__all__ = [
    "MAX_INCLUDED_FILES",
    "MAX_MERGED_BYTES",
    "MAX_XML_DEPTH",
    "MJCF_SUFFIXES",
    "actuator_limits",
    "build_geometry",
    "build_model",
    "check_files",
    "geom_count",
    "is_mjcf",
    "referenced_files",
    "unmodelled_elements",
    "warn_unmodelled",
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

MAX_XML_DEPTH = 256
"""Most levels of nested XML elements in a model (a real arm needs a few dozen): Pinocchio's
MJCF parser recurses per level (10,000 nested bodies crash the process)."""

MAX_MERGED_BYTES = 200_000_000
"""Most bytes of included files inlined into one model (a file included many times counts
each time: a guard against include bombs of big files)."""

_CACHE_BYTES = 16_000_000
"""Most source bytes whose parsed trees are kept (least recently used dropped first; the
newest is always kept, so a big model is parsed once per load)."""

_PARSED: OrderedDict[tuple[Path, bytes], tuple[int, ET.Element]] = OrderedDict()
_PARSED_LOCK = threading.Lock()


def is_mjcf(path: Path) -> bool:
    """True when ``path`` is read as an MJCF file (by its suffix)."""
    return path.suffix.lower() in MJCF_SUFFIXES


def _regular_file(path: Path) -> bool:
    """True when ``path`` is a regular file (a FIFO or device would block or never end)."""
    try:
        return stat.S_ISREG(path.stat().st_mode)
    except (OSError, ValueError):
        return False


def _depth(root: ET.Element) -> int:
    """The nesting depth of ``root``'s tree (iterative: the tree may be hostile)."""
    deepest = 0
    stack = [(root, 1)]
    while stack:
        element, depth = stack.pop()
        deepest = max(deepest, depth)
        if depth > MAX_XML_DEPTH:
            break
        stack.extend((child, depth + 1) for child in element)
    return deepest


def _check_depth(path: Path, root: ET.Element, what: str = "") -> None:
    depth = _depth(root)
    if depth > MAX_XML_DEPTH:
        raise ModelStructureError(
            f"{path}: XML elements{what} nested more than {MAX_XML_DEPTH} levels deep (bodies "
            f"inside bodies...); pinftc reads at most {MAX_XML_DEPTH} levels (a real arm needs "
            "a few dozen)"
        )


def _parse(path: Path) -> ET.Element:
    """The XML root of one MJCF file, parsed once per content (do not modify it).

    The file is read whole and fed to the parser at once (fed in chunks, expat rescans a
    long comment or attribute per chunk: minutes for 50 MB).
    """
    if not _regular_file(path):
        raise URDFParseError(str(path), "MJCF: not a regular file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise URDFParseError(str(path), f"MJCF: {exc}") from None
    key = (path.resolve(), hashlib.sha256(data).digest())
    with _PARSED_LOCK:
        if key in _PARSED:
            _PARSED.move_to_end(key)
            return _PARSED[key][1]
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise URDFParseError(str(path), f"MJCF: {exc}") from None
    if root.tag != "mujoco":
        raise URDFParseError(str(path), f"MJCF: the root element is <{root.tag}>, not <mujoco>")
    _check_depth(path, root)
    with _PARSED_LOCK:
        _PARSED[key] = (len(data), root)
        while len(_PARSED) > 1 and sum(size for size, _ in _PARSED.values()) > _CACHE_BYTES:
            _PARSED.popitem(last=False)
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
                if not real.is_relative_to(top) or not real.exists():
                    continue  # outside: never opened (check_files says so); missing: skip
                if not _regular_file(real):
                    raise ModelError(
                        f"{path}: <include file={name!r}> in {file.name} is {real}, not a "
                        "regular file (a FIFO or device would block); not read"
                    )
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
        if target.exists() and not _regular_file(target):
            raise ModelError(
                f"{path}: <{tag} file={name!r}> may resolve to {target}, not a regular file "
                "(a FIFO or device would block); not read"
            )
        if tag == "mesh":
            meshes[name] = meshes.get(name, False) or target.is_file()
    for name, found in meshes.items():
        if not found:
            raise MeshNotFoundError(path.stem, name, [str(root)])


def _include_target(path: Path, file: Path, name: str) -> Path:
    """The file an ``<include file=name>`` of ``file`` reads (the model's folder first)."""
    top = path.resolve().parent
    for candidate in _candidates(name, [path.parent, file.parent]):
        real = candidate.resolve()
        if real.is_relative_to(top) and _regular_file(real):
            return real
    raise URDFParseError(
        str(path), f"MJCF: <include file={name!r}> in {file.name} names no file in {top}"
    )


def _inlined(path: Path) -> ET.Element:
    """A copy of the model, each ``<include>`` replaced by the included file's children.

    As MuJoCo does; iterative, the files already checked by :func:`check_files`.
    """
    root = copy.deepcopy(_parse(path))
    origin: dict[int, Path] = {id(e): path for e in root.iter("include")}
    followed = inlined = 0
    stack = [root]
    while stack:
        element = stack.pop()
        pending = list(element)
        if not any(child.tag == "include" for child in pending):
            stack.extend(pending)
            continue
        children: list[ET.Element] = []
        while pending:
            child = pending.pop(0)
            if child.tag != "include":
                children.append(child)
                continue
            name = child.get("file")
            if not name:
                continue
            followed += 1
            if followed > MAX_INCLUDED_FILES:
                raise ModelError(f"{path}: more than {MAX_INCLUDED_FILES} <include>s followed")
            target = _include_target(path, origin.get(id(child), path), name)
            inlined += target.stat().st_size
            if inlined > MAX_MERGED_BYTES:
                raise ModelError(
                    f"{path}: its <include>s add up to more than {MAX_MERGED_BYTES:,} bytes "
                    "(a file included many times counts each time)"
                )
            included = copy.deepcopy(_parse(target))
            origin.update((id(e), target) for e in included.iter("include"))
            pending[0:0] = list(included)
        element[:] = children
        stack.extend(children)
    return root


def _moves(body: ET.Element) -> bool:
    """True when a body or one of its descendants has a joint."""
    return any(e.tag in ("joint", "freejoint") for e in body.iter())


def _merged_view(path: Path) -> tuple[ET.Element, bool]:
    """(the model's XML with its includes inlined, whether it has includes).

    Read-only when there are none: it is then the cached tree itself.
    """
    has_includes = any(any(True for _ in root.iter("include")) for _, root in _model_files(path))
    if not has_includes:
        return _parse(path), False
    root = _inlined(path)
    _check_depth(path, root, " (with the included files)")
    return root, True


def _arm_bodies(path: Path, root: ET.Element) -> tuple[list[ET.Element], list[ET.Element]]:
    """(the bodies directly under ``<worldbody>``, those with joints); refuses two arms."""
    bodies = [b for world in root.findall("worldbody") for b in world.findall("body")]
    moving = [b for b in bodies if _moves(b)]
    if len(moving) > 1:
        names = ", ".join(repr(b.get("name", "(unnamed)")) for b in moving)
        raise ModelStructureError(
            f"{path}: {len(moving)} bodies under <worldbody> have joints ({names}): two arms, "
            "or an arm and a moving object; pinftc simulates one serial arm: keep one of them "
            "in the file (bodies without joints, such as a table, may stay)"
        )
    return bodies, moving


def _absolute_assets(path: Path, root: ET.Element) -> None:
    """Name every asset file of the merged ``root`` by its absolute path in the model's folder.

    The copy lives elsewhere; :func:`check_files` has checked every reading of each name.
    """
    sub_dirs = [""] + [
        value
        for compiler in root.iter("compiler")
        for key in _COMPILER_DIRS
        if (value := compiler.get(key))
    ]
    for compiler in root.iter("compiler"):
        for key in (*_COMPILER_DIRS, "strippath"):
            compiler.attrib.pop(key, None)
    for element in root.iter():
        for attribute, name in list(element.attrib.items()):
            if not attribute.startswith("file") or not name:
                continue
            readings = _candidates(name, [path.parent / sub for sub in sub_dirs])
            found = [c for c in readings if _regular_file(c)]
            element.set(attribute, str((found or readings)[0].resolve()))


def _prepared(path: Path) -> ET.Element | None:
    """The XML Pinocchio should read instead of ``path``, or None when ``path`` will do.

    Pinocchio's parser ignores ``<include>``, reads only the first section of each kind
    (``<worldbody>``, ``<asset>``...) and only the first body of ``<worldbody>``: a model
    with includes, several ``<worldbody>`` sections or a body without joints (a table, a
    welded base) before the arm gets a merged copy, one section of each kind, the arm
    first (bodies without joints do not move, so leaving them to MuJoCo changes nothing).

    Raises:
        ModelStructureError: several bodies under ``<worldbody>`` have joints, or the
            merged model nests too deep.
    """
    root, has_includes = _merged_view(path)
    bodies, moving = _arm_bodies(path, root)
    worlds = root.findall("worldbody")
    if not (has_includes or len(worlds) > 1 or (moving and bodies[0] is not moving[0])):
        return None
    if not has_includes:
        root = copy.deepcopy(root)  # the cached tree is shared: never modify it
    # Pinocchio reads the first section of each kind only (the scene's <asset> after the
    # arm's: "Cannot find material"): one section each, in MuJoCo's order.
    first: dict[str, ET.Element] = {}
    for section in list(root):
        if section.tag not in first:
            first[section.tag] = section
            continue
        first[section.tag].attrib.update(section.attrib)
        first[section.tag].extend(list(section))
        root.remove(section)
    worlds = root.findall("worldbody")
    if worlds:
        world = worlds[0]
        arm = next((b for b in world.findall("body") if _moves(b)), None)
        before = world.find("body")
        if arm is not None and before is not None and arm is not before:
            world.remove(arm)
            world.insert(list(world).index(before), arm)
    _absolute_assets(path, root)
    return root


@contextmanager
def _pinocchio_file(path: Path) -> Iterator[str]:
    """The file to give Pinocchio's parser: ``path``, or a temporary merged copy."""
    root = _prepared(path)
    if root is None:
        yield str(path)
        return
    with tempfile.TemporaryDirectory(prefix="pinftc_mjcf_") as folder:
        copy_path = Path(folder) / path.name
        ET.ElementTree(root).write(copy_path, encoding="utf-8", xml_declaration=True)
        yield str(copy_path)


def _finite_numbers(text: str, count: tuple[int, ...]) -> list[float] | None:
    """The numbers of an attribute, or None unless ``count`` of them, none NaN."""
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        return None
    if len(values) not in count or any(math.isnan(v) for v in values):
        return None
    return values


def _check_values(path: Path) -> None:
    """Refuse numbers Pinocchio's parser or :func:`actuator_limits` would silently change.

    Pinocchio reads ``mass="-1"`` as 0 kg and a negative ``diaginertia`` entry as 0 kg m²;
    a ``ctrlrange="nan nan"`` would become no torque limit at all.

    Raises:
        InvalidInertiaError: an ``<inertial>`` mass or inertia that is not a finite number
            >= 0 (``fullinertia``: finite).
        URDFParseError: an actuator's ``ctrlrange``/``forcerange`` (two numbers) or
            ``gear`` (one to six numbers, finite) does not parse or holds NaN.
    """
    for file, root in _model_files(path):
        for body in root.iter("body"):
            inertial = body.find("inertial")
            if inertial is None:
                continue
            label = body.get("name", "(unnamed body)")
            for attribute, count, low, expected in (
                ("mass", 1, 0.0, "a finite number >= 0 [kg]"),
                ("diaginertia", 3, 0.0, "3 finite numbers >= 0 [kg m²]"),
                ("fullinertia", 6, -math.inf, "6 finite numbers [kg m²]"),
            ):
                text = inertial.get(attribute)
                if text is None:
                    continue
                values = _finite_numbers(text, (count,))
                if values is None or not all(math.isfinite(v) and v >= low for v in values):
                    raise InvalidInertiaError(
                        label,
                        f"<inertial {attribute}={text!r}> in {file.name}: expected {expected}",
                    )
        for element in root.iter():
            if element.tag not in _ACTUATOR_TAGS:
                continue
            ranges: tuple[tuple[str, tuple[int, ...]], ...] = (
                ("ctrlrange", (2,)),
                ("forcerange", (2,)),
                ("gear", (1, 2, 3, 4, 5, 6)),
            )
            for attribute, counts in ranges:
                text = element.get(attribute)
                if text is None:
                    continue
                values = _finite_numbers(text, counts)
                if values is None or (attribute == "gear" and not all(map(math.isfinite, values))):
                    what = "1 to 6 finite numbers" if attribute == "gear" else "two numbers"
                    where = element.get("name") or element.get("joint") or element.get("class")
                    raise URDFParseError(
                        str(path),
                        f"MJCF: <{element.tag} {where or '(unnamed)'}> in {file.name}: "
                        f"{attribute}={text!r}, expected {what} (not NaN)",
                    )


def build_model(path: Path) -> pin.Model:
    """The Pinocchio model of an MJCF file (its files checked first, see :func:`check_files`).

    Pinocchio's parser reads a joint's ``actuatorfrcrange`` into ``effortLimit`` but not the
    actuators; their limits are added here (:func:`actuator_limits`), so ``saturation="urdf"``
    and ``pinftc robots`` see the torque the file's motors can give. Includes are followed
    and the arm need not be the first body (see :func:`_prepared`).

    Raises:
        URDFParseError: missing file, malformed XML, a malformed actuator number, or
            Pinocchio's parser fails.
        InvalidInertiaError: a negative, NaN or malformed ``<inertial>`` number.
        ModelStructureError: elements nested deeper than :data:`MAX_XML_DEPTH`, or several
            arms under ``<worldbody>``.
        ModelError: a named file lies outside the model's folder, or is not a regular file.
    """
    if not path.is_file():
        raise URDFParseError(str(path), "file does not exist")
    check_files(path)
    _check_values(path)
    try:
        with _pinocchio_file(path) as source:
            model = pin.buildModelFromMJCF(source)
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
    roots = [root for _, root in _model_files(path)]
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
        with _pinocchio_file(path) as source:
            return pin.buildGeomFromMJCF(model, source, geom_type[kind])
    except (ValueError, RuntimeError) as exc:
        raise ModelError(f"cannot load {kind} geometry of {path.name}: {exc}") from None


def unmodelled_elements(path: Path, locked_joints: Sequence[str] = ()) -> list[str]:
    """The equality constraints and tendons of an MJCF that act on the arm pinftc simulates.

    Pinocchio's MJCF parser reads neither, so the controller's model and pinftc's plant
    have none of their forces. An element counts when it involves a joint that is not
    locked (``<joint>`` equality, fixed tendon), or couples two bodies that do not move as
    one once the locked joints are rigid (``<connect>``/``<weld>``, spatial tendon through
    sites); constraints inside a locked hand change nothing and are left out.

    Returns:
        One line per element: its kind, name and what it couples.
    """
    root, _ = _merged_view(path)
    locked = set(locked_joints)
    mover: dict[str, str | None] = {}  # body -> the moving body it is rigidly part of
    site_body: dict[str, str] = {}
    stack: list[tuple[ET.Element, str | None]] = [
        (body, None) for world in root.findall("worldbody") for body in world.findall("body")
    ]
    while stack:
        body, parent_mover = stack.pop()
        name = body.get("name", "")
        free = [
            j
            for j in body
            if j.tag == "freejoint" or (j.tag == "joint" and j.get("name", "") not in locked)
        ]
        own = name if free else parent_mover
        mover[name] = own
        site_body.update((s.get("name", ""), name) for s in body.findall("site"))
        stack.extend((child, own) for child in body.findall("body"))

    def moving(body: str | None, site: str | None) -> str | None:
        if site:
            body = site_body.get(site)
        return mover.get(body or "world")

    out = []
    for section in root.findall("tendon"):
        for tendon in section:
            label = tendon.get("name") or "(unnamed)"
            joints = [j.get("joint", "") for j in tendon.iter("joint")]
            sites = [s.get("site", "") for s in tendon.iter("site")]
            kept = [j for j in joints if j not in locked]
            if kept or len({moving(None, s) for s in sites}) > 1:
                couples = ", ".join(kept) if kept else "sites " + ", ".join(sites)
                out.append(f"tendon {label} ({couples})")
    for section in root.findall("equality"):
        for element in section:
            label = element.get("name") or "(unnamed)"
            if element.tag == "joint":
                joints = [j for j in (element.get("joint1"), element.get("joint2")) if j]
                if any(j not in locked for j in joints):
                    out.append(f"equality constraint {label} (joints {', '.join(joints)})")
            elif element.tag in ("connect", "weld"):
                a = moving(element.get("body1"), element.get("site1"))
                b = moving(element.get("body2"), element.get("site2"))
                if a != b:
                    ends = [element.get(k) for k in ("body1", "site1", "body2", "site2")]
                    couples = " and ".join(e for e in ends if e) or "the world"
                    out.append(f"equality constraint {label} ({element.tag} {couples})")
            else:
                out.append(f"equality constraint {label} ({element.tag})")
    return out


def warn_unmodelled(path: Path, locked_joints: Sequence[str] = ()) -> None:
    """Warn (:class:`PinftcWarning`) about :func:`unmodelled_elements`, if any."""
    found = unmodelled_elements(path, locked_joints)
    if found:
        warnings.warn(
            f"{path.name}: {'; '.join(found)}: not modelled by pinftc (Pinocchio's MJCF parser "
            "ignores equality constraints and tendons, so the controller's model and pinftc's "
            "plant lack their forces; the MuJoCo plant removes them too unless "
            "keep_mujoco_physics=True)",
            PinftcWarning,
            stacklevel=3,
        )
