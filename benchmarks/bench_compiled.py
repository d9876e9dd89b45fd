"""Every built-in part on the compiled engine (issue 19): ratios measured side by side.

Prints one table, each row the best of ``--repeat`` interleaved rounds in this run:

* a 10-s panda run (BS3, h = 5e-4, the default scenario: a 30 % loss of effectiveness of
  every joint from 5 s) under each of the five controllers, against the AFTSMC run
  (target: Ref. [25], Ref. [27] and the boundary-layer SMC each <= 1.5x);
* the same AFTSMC run with lock-in-place, hard-over, an intermittent loss of effectiveness
  and sensor noise instead, against the loss of effectiveness (target <= 1.2x);
* the shipped ``paper-faults`` campaign's runs (two-link, every joint set x kappa x onset x
  AFTSMC, Ref. [25], Ref. [27]; 10 s each), through ``simulate`` on the compiled engine and
  forced onto the generic path (``compiled=False``), run for run (target >= 8x faster);
  ``--every K`` takes every K-th run of the campaign for both (the same runs).

Usage::

    python benchmarks/bench_compiled.py [--repeat R] [--duration S] [--every K]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import warnings

import pinftc
from pinftc.campaign import Campaign
from pinftc.faults import HardOver, Intermittent, LockInPlace, LossOfEffectiveness, SensorNoise

CONTROLLERS = ("aftsmc", "ctc", "smc", "ref25", "ref27")


def panda_scenario(duration: float) -> pinftc.Scenario:
    return pinftc.default_scenario("panda", duration=duration, step=5e-4)


def fault_variants(base: pinftc.Scenario) -> dict[str, pinftc.Scenario]:
    onset = base.duration / 2
    faults = {
        "loss of effectiveness": (LossOfEffectiveness(kappa=0.3, onset=onset, joints=[3]),),
        "lock-in-place": (LockInPlace(onset=onset, joints=[3]),),
        "hard-over": (HardOver(onset=onset, joints=[6]),),
        "intermittent": (
            Intermittent(
                fault=LossOfEffectiveness(kappa=0.5, onset=onset, joints=[3]),
                period=0.5,
                duty=0.5,
            ),
        ),
        "sensor noise": (SensorNoise(std=1e-4, velocity_std=1e-3, seed=1, onset=onset),),
    }
    return {name: dataclasses.replace(base, faults=f) for name, f in faults.items()}


def timed(scenario: pinftc.Scenario, controller: str, *, compiled: bool = True) -> float:
    start = time.perf_counter()
    result = pinftc.simulate(scenario, controller, compiled=compiled, raise_on_divergence=False)
    elapsed = time.perf_counter() - start
    if result.status != "completed":
        raise RuntimeError(f"{scenario.name} under {controller}: {result.status}")
    return elapsed


def best_of(jobs: dict[str, tuple[pinftc.Scenario, str]], repeat: int) -> dict[str, float]:
    """Best wall time of each job over ``repeat`` interleaved rounds (one warm-up first)."""
    for scenario, controller in jobs.values():
        timed(dataclasses.replace(scenario, duration=0.01), controller)  # compile / load
    best = dict.fromkeys(jobs, float("inf"))
    for _ in range(repeat):
        for name, (scenario, controller) in jobs.items():
            best[name] = min(best[name], timed(scenario, controller))
    return best


def campaign_runs(every: int) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runs = Campaign.from_file("paper-faults").runs()
    return runs[::every]


def campaign_side_by_side(runs: list) -> tuple[float, float]:
    """(compiled, generic) wall time [s] of the runs, each built once, run for run."""
    built = [run.build() for run in runs]
    compiled = generic = 0.0
    for scenario, controller in built:
        start = time.perf_counter()
        pinftc.simulate(scenario, controller, raise_on_divergence=False)
        compiled += time.perf_counter() - start
        start = time.perf_counter()
        pinftc.simulate(scenario, controller, raise_on_divergence=False, compiled=False)
        generic += time.perf_counter() - start
    return compiled, generic


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--every", type=int, default=1)
    args = parser.parse_args()
    base = panda_scenario(args.duration)
    laws = best_of({c: (base, c) for c in CONTROLLERS}, args.repeat)
    print(f"panda, {args.duration:g} s, BS3, h = 5e-4 (best of {args.repeat})")
    print("| controller | wall [s] | / AFTSMC | target |")
    print("|---|---|---|---|")
    for c in CONTROLLERS:
        target = "<= 1.5" if c in ("smc", "ref25", "ref27") else ""
        print(f"| {c} | {laws[c]:.3f} | {laws[c] / laws['aftsmc']:.2f} | {target} |")
    kinds = best_of({k: (s, "aftsmc") for k, s in fault_variants(base).items()}, args.repeat)
    loe = kinds["loss of effectiveness"]
    print("\n| AFTSMC with | wall [s] | / loss of effectiveness | target |")
    print("|---|---|---|---|")
    for k, wall in kinds.items():
        print(f"| {k} | {wall:.3f} | {wall / loe:.2f} | {'<= 1.2' if wall is not loe else ''} |")
    runs = campaign_runs(args.every)
    compiled, generic = campaign_side_by_side(runs)
    print(f"\npaper-faults: {len(runs)} runs of 10 s (every {args.every}th of the campaign)")
    print("| path | wall [s] | per run [s] |")
    print("|---|---|---|")
    print(f"| compiled engine | {compiled:.1f} | {compiled / len(runs):.3f} |")
    print(f"| generic path (compiled=False) | {generic:.1f} | {generic / len(runs):.3f} |")
    print(f"generic / compiled: {generic / compiled:.1f}x (target >= 8x)")


if __name__ == "__main__":
    main()
