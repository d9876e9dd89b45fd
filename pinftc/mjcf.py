"""MuJoCo MJCF arms through Pinocchio's MJCF parser (``pinocchio.buildModelFromMJCF``).

:func:`pinftc.load_robot` sends ``.xml`` / ``.mjcf`` files here; the model then gets the
same validation and defaults as a URDF arm. Before Pinocchio or MuJoCo reads an MJCF
file, every file it names (``<include>``, ``<mesh>``, ``<hfield>``, ``<texture>``, ``<skin>``)
must lie inside the model file's folder tree (MJCF has no ``package://`` URIs): a file from a
stranger cannot make pinftc read (and embed in a playback page) an arbitrary local file.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pinocchio as pin

from pinftc.errors import MeshNotFoundError, ModelError, URDFParseError

__all__ = [
    "MJCF_SUFFIXES",
    "build_geometry",
    "build_model",
    "check_files",
    "is_mjcf",
    "referenced_files",
]

MJCF_SUFFIXES = (".xml", ".mjcf")
"""File suffixes read as MJCF."""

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

    Raises:
        URDFParseError: missing file, malformed XML, or Pinocchio's parser fails.
    """
    if not path.is_file():
        raise URDFParseError(str(path), "file does not exist")
    check_files(path)
    try:
        return pin.buildModelFromMJCF(str(path))
    except (ValueError, RuntimeError) as exc:
        raise URDFParseError(str(path), f"MJCF: {exc}") from None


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
