"""Helpers shared by the viewer tests: synthetic runs with known motion, HTML decoding."""

from __future__ import annotations

import base64
import gzip
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import umsgpack

from pinftc.result import Result


def two_link_angles(t: np.ndarray) -> np.ndarray:
    """A known joint motion [rad]: q1 = 0.5 + 1.2 sin 2t, q2 = 0.8 cos 3t."""
    return np.stack([0.5 + 1.2 * np.sin(2 * t), 0.8 * np.cos(3 * t)], axis=1)


def synthetic_result(
    robot: str = "two_link",
    *,
    nv: int = 2,
    duration: float = 2.0,
    step: float = 1e-3,
    faults: list[dict[str, Any]] | None = None,
    ref_offset: float = 0.3,
) -> Result:
    """A Result whose q(t) is :func:`two_link_angles` (padded to nv) and q_ref = q + offset."""
    t = np.arange(0.0, duration + 0.5 * step, step)
    base = two_link_angles(t)
    q = np.concatenate([base, np.tile(base[:, 1:], (1, nv - 2))], axis=1)[:, :nv]
    q_ref = q + ref_offset
    z = np.zeros_like(q)
    if faults is None:
        faults = [{"kind": "loss_of_effectiveness", "joints": None, "onset": 1.0, "rate": 1.0}]
    onset = min((f["onset"] for f in faults), default=math.inf)
    return Result(
        t=t,
        q=q,
        v=z,
        a=z,
        q_ref=q_ref,
        v_ref=z,
        a_ref=z,
        tau=z,
        tau_applied=z,
        saturated=np.zeros(q.shape, dtype=bool),
        e1=q - q_ref,
        e2=z,
        controller_state=np.zeros((t.size, 0)),
        controller={"name": "aftsmc", "label": "AFTSMC"},
        scenario={"robot": {"name": robot, "locked_joints": None}, "faults": faults},
        fault_onset=onset,
    )


def html_commands(path: Path) -> list[dict[str, Any]]:
    """The meshcat commands embedded in a recording, decoded (msgpack)."""
    text = path.read_text(encoding="utf-8")
    match = re.search(r"var pinftc_commands = (\[.*?\]);\n", text, flags=re.S)
    assert match is not None, "no command list in the recording"
    out = []
    for entry in json.loads(match.group(1)):
        if isinstance(entry, dict):  # gzip-compressed
            out.append(umsgpack.unpackb(gzip.decompress(base64.b64decode(entry["z"]))))
        else:
            out.append(umsgpack.unpackb(base64.b64decode(entry)))
    return out


def animation_clips(commands: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Path -> clip of the (single) set_animation command."""
    anims = [c for c in commands if c["type"] == "set_animation"]
    assert len(anims) == 1
    return {a["path"]: a["clip"] for a in anims[0]["animations"]}


def track(clip: dict[str, Any], name: str) -> tuple[np.ndarray, list[Any]]:
    """(times [s], values) of a clip's track: keyframe times are frames / clip fps."""
    (tr,) = [t for t in clip["tracks"] if t["name"] == name]
    times = np.array([k["time"] for k in tr["keys"]], dtype=float) / clip["fps"]
    return times, [k["value"] for k in tr["keys"]]
