"""MuJoCo as the simulated arm: the same controller on physics it was not derived from.

pinftc's own plant integrates the model the controller was designed on (``pinocchio.aba``).
``simulate(..., plant="mujoco")`` hands the arm to MuJoCo instead: MuJoCo's model of the
same links and joints, MuJoCo's RK4, the controller running at 1 kHz with its torque held
(sampled mode). The fault (here 30 % loss of effectiveness on the elbow, equation (S2) of
docs/method.md) and any disturbance act at each MuJoCo integrator stage, as in pinftc's
plant.

Three runs of the shipped MJCF arm ``three_link_mjcf``:

* ``pinocchio``: pinftc's plant;
* ``mujoco``: MuJoCo with its defaults, which switch on nothing the Pinocchio plant lacks
  (no damping, friction, joint limits or contacts): the same ODE by another engine, so the
  two runs agree to round-off;
* ``mujoco + damping``: MuJoCo with the file's joint damping (``damping="model"``:
  0.4, 0.3 and 0.2 N m s/rad), an unmodelled effect the controller has to reject.

The printed table gives each run's largest tracking error before and after the fault and
its largest joint-angle difference from the Pinocchio run; every choice the MuJoCo plant
made in mapping the model is in ``result.scenario["plant"]["notes"]``.

    python examples/mujoco_plant.py
    python examples/mujoco_plant.py --duration 2 --plot figures
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import pinftc
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.plants.mujoco import MuJoCoPlant


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--plot", metavar="DIR", help="write the comparison figures (PNG) to DIR")
    args = parser.parse_args()

    onset = args.duration / 2
    scenario = default_scenario(
        "three_link_mjcf", duration=args.duration, fault_joints=["elbow"], fault_onset=onset
    )
    # MuJoCo integrates with Euler or RK4; the controller runs every 1 ms, the plant every 0.5 ms.
    scenario = dataclasses.replace(
        scenario, mode=pinftc.SampledMode(period=1e-3), integrator="rk4", step=5e-4
    )
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    print(
        f"three_link_mjcf: 30 % loss of effectiveness on the elbow from t = {onset:g} s, "
        f"torque limits {scenario.torque_limits().tolist()} N m, controller at 1 kHz"
    )

    plants = {
        "pinocchio": "pinocchio",
        "mujoco": MuJoCoPlant(),
        "mujoco + damping": MuJoCoPlant(damping="model"),
    }
    results = {
        name: pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains), plant=plant)
        for name, plant in plants.items()
    }

    print(
        f"\n{'plant':18s} {'max|e1| before fault':>21s} {'max|e1| after fault':>20s} "
        f"{'max|q - q_pinocchio|':>21s}"
    )
    reference = results["pinocchio"]
    for name, result in results.items():
        err = np.max(np.abs(result.e1), axis=1)
        before = err[(result.t > 0.25 * onset) & (result.t < onset)].max()
        after = err[result.t >= onset].max()
        difference = np.abs(result.q - reference.q).max()
        print(f"{name:18s} {before:21.3e} {after:20.3e} {difference:21.3e} rad")

    print("\nwhat the damped MuJoCo plant changed (result.scenario['plant']['notes']):")
    for note in results["mujoco + damping"].scenario["plant"]["notes"]:
        print(f"  {note}")

    if args.plot:  # the three runs side by side, one row per joint (pinftc.plotting)
        from pinftc.plotting import comparison_figures

        for path in comparison_figures(results, args.plot, prefix="mujoco-plant"):
            print(f"wrote {path.name}")


if __name__ == "__main__":
    main()
