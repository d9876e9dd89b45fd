"""Your own arm: a URDF with package:// meshes, loaded with package dirs, controlled by AFTSMC.

examples/my_arm_description/urdf/my_arm.urdf is a 3-joint arm (a continuous base joint,
so nq = 4 and nv = 3) whose meshes are referenced as package://my_arm_description/...;
Pinocchio finds them through the package dirs given here (the folder that *contains*
my_arm_description).

    python examples/custom_urdf.py
    python examples/custom_urdf.py --duration 2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import pinftc
from pinftc.defaults import default_reference, heuristic_gains

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=6.0, help="simulated time [s]")
    parser.add_argument("--plot", metavar="DIR", help="write the comparison figures (PNG) to DIR")
    args = parser.parse_args()

    robot = pinftc.load_robot(
        HERE / "my_arm_description" / "urdf" / "my_arm.urdf", package_dirs=[HERE]
    )
    visual = robot.load_geometry("visual")  # meshes resolved through the package dirs
    print(f"{robot.name}: joints {list(robot.joint_names)}, nq = {robot.nq}, nv = {robot.nv}")
    print(f"visual meshes: {sorted({Path(o.meshPath).name for o in visual.geometryObjects})}")

    # Sinusoids about a posture of our choosing (arm bent forward, under gravity load).
    home = np.array([0.0, 0.6, 0.9])
    reference = default_reference(robot, home=home, amplitude=0.3)
    qd0, vd0, _ = reference(0.0)
    onset = args.duration / 2
    scenario = pinftc.Scenario(
        robot=robot,
        nominal=robot.scaled(0.9),  # the controller believes the links are 10 % lighter
        reference=reference,
        q0=qd0 + 0.05,  # start 0.05 rad off the reference
        v0=vd0,
        duration=args.duration,
        step=1e-3,
        faults=(pinftc.faults.LossOfEffectiveness(joints=["elbow"], onset=onset, kappa=0.3),),
        disturbance=pinftc.disturbances.SinusoidalDisturbance(
            amplitude=[0.5, 1.0, 0.5], frequency=2.0
        ),
        saturation="urdf",
        name="my-arm",
    )
    gains = heuristic_gains(scenario.nominal, reference)
    result = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
    m = result.metrics()
    print(f"status {result.status}; convergence time e1 {m['convergence_time_e1']:.3g} s")
    last = m["post_fault_steady_state_error_e1"]
    print(f"max |e1| over the last {m.config.window:g} s: {last:.3e} rad")
    print(f"peak |tau| per joint [N m]: {np.round(np.abs(result.tau).max(axis=0), 2).tolist()}")

    if args.plot:  # tracking, errors and torques of the run (pinftc.plotting)
        from pinftc.plotting import comparison_figures

        for path in comparison_figures({"aftsmc": result}, args.plot, prefix="my-arm"):
            print(f"wrote {path.name}")


if __name__ == "__main__":
    main()
