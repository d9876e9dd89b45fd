"""Checks on a URDF's XML that urdfdom does not make, or makes only on its stderr.

urdfdom, the parser behind ``pinocchio.buildModelFromUrdf``, keeps going when a number in
``<inertial>`` does not parse (it prints "Could not parse inertial element" and leaves the
link with zero mass and inertia), takes a zero joint axis, lets a link be the child of two
joints and turns ``<mimic>`` joints into independent actuated ones. Each of these gives a
model that is wrong without a word, so they are refused here, before Pinocchio builds
anything, with the offending link or joint named.

The file is read with :mod:`xml.etree.ElementTree` (expat): it does not fetch external
entities or DTDs, and expat >= 2.4.1 refuses entity-expansion bombs.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path

from pinftc.errors import InvalidInertiaError, ModelStructureError, PinftcWarning, URDFParseError

__all__ = ["check_mimic_joints", "check_urdf_xml", "warn_zero_efforts"]

_INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _finite(text: str | None) -> bool:
    # Python's float() also reads "1_0" and " 1 ", which urdfdom rejects; urdfdom's own
    # message (robot._urdfdom_inertial_failures) catches those.
    try:
        return text is not None and math.isfinite(float(text))
    except ValueError:
        return False


def _check_inertial(link: str, inertial: ET.Element) -> None:
    mass = inertial.find("mass")
    if mass is not None and not _finite(mass.get("value")):
        raise InvalidInertiaError(
            link, f"<inertial>: <mass value={mass.get('value')!r}> is not a finite number [kg]"
        )
    inertia = inertial.find("inertia")
    if inertia is not None:
        for name in _INERTIA_ATTRIBUTES:
            value = inertia.get(name)
            if value is not None and not _finite(value):
                raise InvalidInertiaError(
                    link, f"<inertial>: <inertia {name}={value!r}> is not a finite number [kg m²]"
                )
    origin = inertial.find("origin")
    if origin is not None:
        for name in ("xyz", "rpy"):
            value = origin.get(name)
            if value is not None and not all(_finite(x) for x in value.split()):
                raise InvalidInertiaError(
                    link, f"<inertial>: <origin {name}={value!r}> is not three finite numbers"
                )


def check_urdf_xml(path: Path) -> dict[str, str]:
    """Refuse what urdfdom would turn into a silently wrong model.

    Args:
        path: The URDF file.

    Returns:
        The ``<mimic>`` joints, ``{joint: the joint it mimics}``, for
        :func:`check_mimic_joints` once the locked joints are known.

    Raises:
        URDFParseError: the file is not well-formed XML.
        InvalidInertiaError: an ``<inertial>`` number is not a finite number (names the link).
        ModelStructureError: a zero joint axis, or a link that is the child of two joints
            (each names the joint).
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFParseError(str(path), f"not well-formed XML: {exc}") from None
    except OSError as exc:
        raise URDFParseError(str(path), exc.strerror or str(exc)) from None
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            _check_inertial(str(link.get("name")), inertial)
    mimics: dict[str, str] = {}
    parent_joint: dict[str, str] = {}
    for joint in root.iter("joint"):
        name = str(joint.get("name"))
        kind = joint.get("type", "")
        child = joint.find("child")
        child_link = None if child is None else child.get("link")
        if child_link is not None:
            if child_link in parent_joint:
                raise ModelStructureError(
                    f"{path.name}: link {child_link!r} is the child of two joints, "
                    f"{parent_joint[child_link]!r} and {name!r}; a URDF link has one parent "
                    "(the file describes a closed chain, not a tree)"
                )
            parent_joint[child_link] = name
        axis = joint.find("axis")
        if axis is not None and kind in ("revolute", "continuous", "prismatic"):
            xyz = axis.get("xyz", "1 0 0").split()
            if all(_finite(x) for x in xyz) and len(xyz) == 3:
                if all(float(x) == 0.0 for x in xyz):
                    raise ModelStructureError(
                        f"{path.name}: joint {name!r} has a zero axis (xyz = {axis.get('xyz')!r}); "
                        "give the direction it turns or slides about"
                    )
            else:
                raise ModelStructureError(
                    f"{path.name}: joint {name!r}: axis xyz = {axis.get('xyz')!r} is not three "
                    "finite numbers"
                )
        mimic = joint.find("mimic")
        if mimic is not None and kind != "fixed":
            mimics[name] = str(mimic.get("joint"))
    return mimics


def check_mimic_joints(name: str, mimics: dict[str, str], locked_joints: Iterable[str]) -> None:
    """Refuse a ``<mimic>`` joint that is not locked.

    A design choice: pinftc has no coupled-joint model, and Pinocchio's URDF parser makes a
    mimic joint an independent actuated one, which the arm does not have. Locking it (at
    its neutral position) is accepted; so are gripper fingers locked by the catalog.

    Raises:
        ModelStructureError: names the joint, what it mimics and how to lock it.
    """
    locked = set(locked_joints)
    for joint, leader in mimics.items():
        if joint not in locked:
            raise ModelStructureError(
                f"{name}: joint {joint!r} mimics {leader!r}; pinftc would simulate it as an "
                "independent actuated joint, which it is not. Lock it "
                f"(locked_joints=[{joint!r}], scenario file robot.locked_joints, command line "
                f"--lock {joint})"
            )


def warn_zero_efforts(path: Path, locked_joints: Iterable[str]) -> None:
    """Warn about each moving joint, not locked, whose ``<limit>`` says ``effort="0"``.

    urdfdom reads 0 as "no limit", and so does pinftc (``saturation="urdf"`` leaves the
    joint unclipped, the default gains assume room for 10 rad/s² above gravity): a vendor
    file that means "unknown" or forgot the number gives an arm with unlimited torque.

    Warns:
        PinftcWarning: one per such joint, naming it.
    """
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return  # check_urdf_xml has already reported it
    locked = set(locked_joints)
    for joint in root.iter("joint"):
        name = str(joint.get("name"))
        limit = joint.find("limit")
        if joint.get("type") not in ("revolute", "continuous", "prismatic") or name in locked:
            continue
        effort = None if limit is None else limit.get("effort")
        try:
            zero = effort is not None and float(effort) == 0.0
        except ValueError:
            zero = False
        if zero:
            warnings.warn(
                f'{path.name}: joint {name!r} has effort="0" in its <limit>, which pinftc '
                "(like urdfdom) reads as no torque limit: saturation='urdf' does not clip it "
                "and the default gains assume unlimited torque; write the motor's limit "
                "[N m or N] if it has one",
                PinftcWarning,
                stacklevel=3,
            )
