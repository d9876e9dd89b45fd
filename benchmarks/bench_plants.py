"""The plants side by side: the paper run in sampled mode on pinftc's plant and on MuJoCo.

    python benchmarks/bench_plants.py          # ~1 min: best of 3 interleaved runs
    python benchmarks/bench_plants.py --quick  # best of 1

The paper scenario (two-link arm, 30 % fault from 5 s, disturbance), 10 s, AFTSMC at
1 kHz (zero-order hold), RK4 with h = 5e-4 s; the same on the panda (default scenario,
fault from 5 s, saturation at the URDF limits). Rows: ``simulate`` with the default
Pinocchio plant, the same plant through the Plant interface (``PinocchioPlant``), the
MuJoCo plant (model building included), and the max |Δq| of MuJoCo against the default.
Then the DigitalController's first-call latency in a fresh interpreter, without and with
``warmup()``.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import time

import numpy as np

import pinftc
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.plants import PinocchioPlant

FIRST_CALL = """
import sys, time
import numpy as np
import pinftc
robot = pinftc.load_robot("two_link")
ref = pinftc.references.SinusoidalReference(amplitude=[0.5, 0.5], frequency=[2.0, 3.0])
loop = pinftc.DigitalController(pinftc.AFTSMC(robot, pinftc.AFTSMCGains.tuned()), ref, 1e-3)
warm = loop.warmup() if sys.argv[1] == "warm" else 0.0
start = time.perf_counter()
loop.step(0.0, np.zeros(2), np.zeros(2))
first = time.perf_counter() - start
later = []
for k in range(1, 2001):
    start = time.perf_counter()
    loop.step(k * 1e-3, np.zeros(2), np.zeros(2))
    later.append(time.perf_counter() - start)
print(warm, first, float(np.median(later)))
"""


def scenarios() -> dict[str, tuple[pinftc.Scenario, pinftc.Controller]]:
    sampled = {"mode": pinftc.SampledMode(period=1e-3), "integrator": "rk4", "step": 5e-4}
    paper = dataclasses.replace(pinftc.paper_scenario(), **sampled)
    panda = dataclasses.replace(default_scenario("panda", duration=10.0), **sampled)
    panda_gains = heuristic_gains(panda.nominal, panda.reference)
    return {
        "two-link": (paper, pinftc.AFTSMC(paper.nominal, pinftc.AFTSMCGains.paper())),
        "panda": (panda, pinftc.AFTSMC(panda.nominal, panda_gains)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="best of 1 instead of 3")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    rows: dict[str, dict[str, float]] = {}
    for name, (scenario, controller) in scenarios().items():
        best = {"pinocchio": np.inf, "interface": np.inf, "mujoco": np.inf}
        results = {}
        for _ in range(repeats):
            for key, plant in (
                ("pinocchio", "pinocchio"),
                ("interface", PinocchioPlant()),
                ("mujoco", "mujoco"),
            ):
                start = time.perf_counter()
                results[key] = pinftc.simulate(scenario, controller, plant=plant)
                best[key] = min(best[key], time.perf_counter() - start)
        dq = float(np.abs(results["mujoco"].q - results["pinocchio"].q).max())
        rows[name] = {**best, "dq": dq}
    print("| sampled mode, 1 kHz, RK4 h = 5e-4 s, 10 s | two-link | panda |")
    print("|---|---|---|")
    labels = {
        "pinocchio": "simulate, Pinocchio plant (default) [s]",
        "interface": "simulate, PinocchioPlant through the Plant interface [s]",
        "mujoco": 'simulate, plant="mujoco" [s]',
    }
    for key, label in labels.items():
        print(f"| {label} | {rows['two-link'][key]:.2f} | {rows['panda'][key]:.2f} |")
    print(f"| max abs(dq), MuJoCo vs Pinocchio [rad] | {rows['two-link']['dq']:.1e} | "
          f"{rows['panda']['dq']:.1e} |")  # fmt: skip
    for mode in ("cold", "warm"):
        out = subprocess.run(
            [sys.executable, "-c", FIRST_CALL, mode], capture_output=True, text=True, check=True
        ).stdout.split()
        warm, first, later = (float(x) for x in out)
        print(
            f"DigitalController ({mode}): warmup() {warm:.3f} s, first step {first * 1e3:.2f} ms,"
            f" later steps median {later * 1e6:.1f} us"
        )


if __name__ == "__main__":
    main()
