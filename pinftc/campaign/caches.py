"""What one campaign computes once: robots loaded once, heuristic gains once per arm.

Both are keyed by :func:`canonical_json` of their arguments, the JSON that also makes the
run keys (:func:`pinftc.campaign.runs.run_key`). Here, below the campaign file
(:mod:`~pinftc.campaign.spec`, which checks its axis levels with them) and the runs
(:mod:`~pinftc.campaign.runs`, whose workers keep one robot cache each).
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

from pinftc.robot import RobotModel, load_robot

__all__ = ["HeuristicCache", "RobotCache", "canonical_json"]


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no whitespace; floats by ``repr`` (exact); NaN refused."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


class RobotCache:
    """A :func:`~pinftc.robot.load_robot` that loads each distinct robot once.

    Robot models are immutable, so one loaded arm serves every run that names it (per
    process: workers keep one cache each).
    """

    def __init__(self) -> None:
        self._robots: dict[str, RobotModel] = {}

    def __call__(self, source: Any, **kwargs: Any) -> RobotModel:
        """``load_robot(source, **kwargs)``, cached by its arguments."""
        key = canonical_json(
            {
                "source": [type(source).__name__, os.fspath(source)],
                **{k: _plain(v) for k, v in kwargs.items()},
            }
        )
        robot = self._robots.get(key)
        if robot is None:
            robot = self._robots[key] = load_robot(source, **kwargs)
        return robot

    @property
    def size(self) -> int:
        """Number of distinct robots loaded."""
        return len(self._robots)


class HeuristicCache:
    """:func:`~pinftc.defaults.heuristic_gains`, computed once per distinct arm and reference.

    Only for one campaign's resolution, where arms come from one :class:`RobotCache`: the
    key is the nominal model's provenance (URDF, locked joints, gravity, inertia scale) plus
    the reference and heuristic parameters.
    """

    def __init__(self) -> None:
        self._gains: dict[str, Any] = {}

    def __call__(self, nominal: RobotModel, reference: Any = None, heuristic: Any = None) -> Any:
        """``heuristic_gains(nominal, reference, heuristic)``, cached."""
        from pinftc.defaults import heuristic_gains

        key = canonical_json(
            {
                "nominal": [
                    nominal.name,
                    str(nominal.urdf_path),
                    list(nominal.locked_joints),
                    nominal.gravity,
                    nominal.inertia_scale,
                ],
                "reference": None if reference is None else reference.to_dict(),
                "heuristic": None if heuristic is None else dataclasses.asdict(heuristic),
            }
        )
        if key not in self._gains:
            self._gains[key] = heuristic_gains(nominal, reference, heuristic)
        return self._gains[key]


def _plain(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return [_plain(v) for v in value]
