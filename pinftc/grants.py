"""Which folders stored with a run may serve meshes: the one rule for rebuilt robots.

Paths stored in a saved result, a campaign store or a ``Scenario.to_dict()`` dict are the
sender's data, not a grant (docs/scenario-format.md, "Trust model"). A stored package dir
is searched, for ``package://`` URIs only, when it is absolute and lies inside the folder
the data was loaded from (``result_dir``) or inside a folder the caller grants
(``package_dirs``); any other is withheld. The stored URDF's own folder supplies meshes
only when the URDF lies inside one of those folders or in an installed robot folder.
Only mesh lookup for playback depends on this: the dynamics come from the URDF alone.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pinftc.robot import RobotModel, _urdf_folder_is_granted

__all__ = ["StoredGrants", "apply_stored_grants", "stored_grants"]


@dataclass(frozen=True)
class StoredGrants:
    """The split of a run's stored package dirs (see :func:`stored_grants`).

    Attributes:
        granted: The caller's folders (absolute), searched first, full grants.
        usable: Stored folders inside a trusted folder: ``package://`` lookup only.
        withheld: Stored folders not searched (a mesh only they hold is skipped).
        trusted: ``granted`` plus ``result_dir``: where a stored URDF may supply meshes.
    """

    granted: tuple[str, ...]
    usable: tuple[str, ...]
    withheld: tuple[str, ...]
    trusted: tuple[Path, ...]

    @property
    def search(self) -> tuple[str, ...]:
        """The package dirs to load the robot with: ``granted`` then ``usable``."""
        return (*self.granted, *self.usable)


def _inside(path: Path, folder: Path) -> bool:
    """True when ``path`` lies inside ``folder`` once both have their symlinks resolved."""
    try:
        return path.resolve().is_relative_to(folder.resolve())
    except (OSError, RuntimeError):  # a symlink loop: not inside anything
        return False


def stored_grants(
    stored: Sequence[str],
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    result_dir: str | os.PathLike[str] | None = None,
) -> StoredGrants:
    """Split stored package dirs into searched and withheld ones.

    Args:
        stored: The package dirs recorded with the run (strings, as stored).
        package_dirs: The caller's grants (``--package-dir``, ``package_dirs=``).
        result_dir: The folder the run was loaded from, or None when unknown.
    """
    granted = tuple(os.path.abspath(os.path.expanduser(os.fspath(d))) for d in package_dirs)
    trusted = tuple(Path(d) for d in granted) + (
        (Path(os.path.abspath(os.fspath(result_dir))),) if result_dir is not None else ()
    )
    usable: list[str] = []
    withheld: list[str] = []
    for folder in stored:
        # A stored path is data: no ``~`` expansion, and relative paths mean nothing.
        path = Path(folder)
        if path.is_absolute() and any(_inside(path, t) for t in trusted):
            usable.append(os.path.abspath(folder))
        else:
            withheld.append(folder)
    return StoredGrants(granted, tuple(usable), tuple(withheld), trusted)


def apply_stored_grants(robot: RobotModel, grants: StoredGrants) -> RobotModel:
    """``robot`` (loaded with ``package_dirs=grants.search``) marked with the grants.

    Stored folders that are searched but not granted become lookup-only, the withheld ones
    are recorded (so ``to_dict()`` still writes them), and the URDF's folder is granted only
    when the URDF lies in a trusted or installed folder.
    """
    lookup_only = tuple(d for d in grants.usable if d not in set(grants.granted))
    return dataclasses.replace(
        robot,
        lookup_only_dirs=lookup_only,
        withheld_package_dirs=grants.withheld,
        urdf_dir_granted=_urdf_folder_is_granted(robot.urdf_path, grants.trusted),
        package_xml_within=grants.trusted,
    )
