"""A 7-dof Franka Panda losing 30 % of one actuator's effectiveness, AFTSMC vs computed torque.

Gains come from the arm itself (pinftc.defaults.heuristic_gains: per-joint bandwidth from
the effort left after holding gravity, switching gain from the acceleration the fault can
take away), the reference is per-joint sinusoids about the ready posture, torques are
clipped at the URDF effort limits.

    python examples/panda_fault_tolerance.py
    python examples/panda_fault_tolerance.py --joint panda_joint2 --duration 4
"""

from __future__ import annotations

import argparse

import numpy as np

import pinftc
from pinftc.defaults import default_scenario, heuristic_gains


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=6.0, help="simulated time [s]")
    parser.add_argument("--joint", default="panda_joint4", help="the faulty joint")
    parser.add_argument("--plot", metavar="DIR", help="write the comparison figures (PNG) to DIR")
    args = parser.parse_args()

    onset = args.duration / 2
    scenario = default_scenario(
        "panda", duration=args.duration, fault_joints=[args.joint], fault_onset=onset
    )
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    print(
        f"panda: {scenario.robot.nv} dof, 30 % loss of effectiveness on {args.joint} "
        f"from t = {onset:g} s, torque limits {scenario.torque_limits().tolist()} N m"
    )
    print(f"heuristic bandwidth c1 [rad/s]: {np.round(gains.c1, 1).tolist()}")
    print(f"switching floor epsilon [rad/s^3]: {np.round(gains.epsilon, 1).tolist()}")

    controllers = {
        "aftsmc": pinftc.AFTSMC(scenario.nominal, gains),
        "ctc": pinftc.controllers.ComputedTorque(
            scenario.nominal, pinftc.controllers.ComputedTorqueGains(kp=400, kd=40)
        ),
    }
    print(
        f"\n{'controller':10s} {'max|e1| before fault':>22s} {'max|e1| after fault':>21s} "
        f"{'saturated':>10s}"
    )
    results = {}
    for name, controller in controllers.items():
        result = results[name] = pinftc.simulate(scenario, controller)
        err = np.max(np.abs(result.e1), axis=1)
        before = err[(result.t > 0.5 * onset) & (result.t < onset)].max()
        after = err[result.t >= onset].max()
        duty = result.metrics()["saturation_duty"]
        print(f"{name:10s} {before:22.3e} {after:21.3e} {duty:10.1%}")

    if args.plot:  # AFTSMC against computed torque, one row per joint (pinftc.plotting)
        from pinftc.plotting import comparison_figures

        for path in comparison_figures(results, args.plot, prefix="panda-fault"):
            print(f"wrote {path.name}")


if __name__ == "__main__":
    main()
