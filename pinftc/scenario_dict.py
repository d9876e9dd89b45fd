"""Rebuild a :class:`~pinftc.scenario.Scenario` from its ``to_dict()`` form.

``Scenario.from_dict(s.to_dict())`` gives a scenario with the same ``to_dict()`` that
simulates to bit-identical results: floats survive JSON exactly (``repr``), vectors are
rebuilt as the same float arrays, and the robot is reloaded from the same file.

Trust: a dict may come from a stranger's result file. Loading one reads only the URDF it
names (and, for playback, its meshes) and never runs code: user callables (``callable``
references and disturbances, ``custom`` faults, function-valued biases) are refused with
the part named, since a dict carries only their label. The package dirs and URDF folder it
records are data, not grants: they serve meshes only as :func:`pinftc.grants.stored_grants`
allows (inside ``result_dir`` or a folder you pass as ``package_dirs``), the rule
:func:`pinftc.viewer.scene.robot_for` applies to saved results (docs/scenario-format.md,
"Trust model"). Only mesh lookup depends on it: the simulation is the same.

A result's ``plant`` entry (runs on another plant, e.g. MuJoCo) is not part of the scenario
and is ignored: pass ``plant=`` to :func:`~pinftc.simulate` again.

Each part is rebuilt from the ``kind`` its class writes: faults through
:func:`pinftc.faults.fault_from_dict` (every kind of :data:`pinftc.faults.FAULT_KINDS`,
actuator and sensor faults alike), the detector through
:meth:`pinftc.fdi.MomentumObserver.from_dict`, references (``sinusoid``, ``min_jerk``,
``hold``) and disturbances (``none``, ``sinusoid``) by their kind. The parts are decoded
below :mod:`pinftc.scenario` (in a private module), so that ``Scenario.from_dict`` and
this module build the same scenario the same way.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from pinftc._scenario_decode import build_scenario, robot_from_dict
from pinftc.robot import RobotModel, load_robot
from pinftc.scenario import Scenario

__all__ = ["RobotLoader", "robot_from_dict", "scenario_from_dict"]

RobotLoader = Callable[..., RobotModel]
"""``load_robot``-compatible: ``(source, *, package_dirs, locked_joints, gravity)``."""


def scenario_from_dict(
    data: Any,
    *,
    load: RobotLoader = load_robot,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    result_dir: str | os.PathLike[str] | None = None,
) -> Scenario:
    """See :meth:`pinftc.scenario.Scenario.from_dict`.

    Args:
        data: A ``Scenario.to_dict()`` dict.
        load: Robot loader (campaign workers pass a caching one).
        package_dirs: Your package dirs (grants) for the robot's meshes, searched first.
        result_dir: The folder the dict was loaded from; recorded package dirs inside it
            serve ``package://`` lookup (see :func:`robot_from_dict`). None: none serve.

    Raises:
        ScenarioError: every problem found, each with its path.
    """
    return build_scenario(
        Scenario, data, load=load, package_dirs=package_dirs, result_dir=result_dir
    )
