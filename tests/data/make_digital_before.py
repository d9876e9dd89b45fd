"""Store DigitalController.step's outputs on a fixed input sequence (issue 19 point 4).

Run once on the code *before* step ran on the compiled law (commit 1b00028), so
tests/test_digital_step.py compares the new path against results it did not produce:

    python tests/data/make_digital_before.py tests/data/digital_controller_before.npz

The inputs (t, q, q̇) come from a closed loop (true arm, pin.aba, explicit Euler) and are
stored with the outputs: the test replays them, so it does not depend on the plant.
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin

import pinftc
from pinftc.defaults import default_reference
from pinftc.loop import DigitalController

CONTROLLERS = ("aftsmc", "ctc", "smc", "ref25", "ref27")
ROBOTS = ("two_link", "panda")
PERIOD = 1e-3
STEPS = 400
FILTER = 4e-3  # acceleration filter τ_f [s]
LIMIT_SCALE = {"two_link": 0.02, "panda": 0.3}  # of the effort limits: some steps clip


def build(robot_name: str, law: str) -> tuple[pinftc.RobotModel, DigitalController]:
    """The arm and its DigitalController (nominal model scaled by 0.98, a torque limit)."""
    robot = pinftc.load_robot(robot_name)
    reference = default_reference(robot)
    nominal = robot.scaled(0.98)
    controller = pinftc.make_controller(law, nominal, reference=reference)
    limit = LIMIT_SCALE[robot_name] * robot.model.effortLimit
    ctrl = DigitalController(
        controller, reference, PERIOD, acceleration_filter=FILTER, torque_limit=limit
    )
    return robot, ctrl


def start(robot: pinftc.RobotModel, ctrl: DigitalController) -> tuple[np.ndarray, np.ndarray]:
    """(q0, q̇0): off the reference, so the loop has a transient."""
    qd, vd, _ = ctrl.reference(0.0)
    return np.asarray(qd, dtype=float) + 0.05, np.asarray(vd, dtype=float) - 0.1


def run(robot_name: str, law: str) -> dict[str, np.ndarray]:
    """Inputs and outputs of STEPS closed-loop steps (diagnostics on)."""
    robot, ctrl = build(robot_name, law)
    data = robot.model.createData()
    q, v = start(robot, ctrl)
    record: dict[str, list[np.ndarray]] = {"t": [], "q": [], "v": [], "tau": [], "z": []}
    for k in range(STEPS):
        t = k * PERIOD
        record["t"].append(np.array(t))
        record["q"].append(q.copy())
        record["v"].append(v.copy())
        tau, info = ctrl.step(t, q, v, diagnostics=True)
        record["tau"].append(tau.copy())
        record["z"].append(ctrl.z.copy())
        for name, value in info.items():
            record.setdefault(f"info_{name}", []).append(np.array(value, dtype=float))
        a = pin.aba(robot.model, data, q, v, tau)
        q, v = q + PERIOD * v, v + PERIOD * a
    return {name: np.array(values) for name, values in record.items()}


def main(path: str) -> None:
    arrays = {}
    for robot_name in ROBOTS:
        for law in CONTROLLERS:
            for name, value in run(robot_name, law).items():
                arrays[f"{robot_name}-{law}-{name}"] = value
    np.savez_compressed(path, **arrays)
    print(f"wrote {len(arrays)} arrays to {path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/data/digital_controller_before.npz")
