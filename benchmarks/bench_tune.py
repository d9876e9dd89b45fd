"""Trials per second of ``pinftc.tune`` on the paper scenario, with 1 and 2 worker processes.

Each configuration runs a fresh search (in-memory storage, no figure) of ``--trials``
trials of one controller on ``paper_scenario()`` (10 s, h = 5e-4 s, BS3: one simulation of
20,000 steps per trial), measured side by side in this run; the two configurations
alternate ``--repeats`` times and the best time of each is kept (neighbours on a shared
machine slow both alike). Trials run through ``pinftc.campaign.executors``: in this
process for 1 worker, a ``ProcessExecutor`` (started inside the timed search) for 2. The
sampled trials are the same for both worker counts (the
sequence depends on the seed and the batch size only), so they do the same work.

Also checks that both searches found the same best trial. Usage::

    python benchmarks/bench_tune.py [--controller aftsmc] [--trials 10] [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import pinftc
from pinftc.tuning import tune


def timed(controller: str, trials: int, workers: int) -> tuple[float, pinftc.TuneResult]:
    """Wall time [s] of one search and its result."""
    scenario = pinftc.paper_scenario()
    start = time.perf_counter()
    result = tune(scenario, controller, trials=trials, workers=workers, figure=False)
    return time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="aftsmc")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    pinftc.simulate(pinftc.paper_scenario(), args.controller)  # compile the kernels first
    best: dict[int, float] = {}
    found: dict[int, tuple[int, dict[str, float]]] = {}
    for _ in range(args.repeats):
        for workers in (1, 2):
            seconds, result = timed(args.controller, args.trials, workers)
            best[workers] = min(best.get(workers, float("inf")), seconds)
            found[workers] = (result.trial, result.gains.to_dict())
    rows = {w: args.trials / t for w, t in best.items()}
    print(
        f"pinftc.tune, {args.controller} on the paper scenario, {args.trials} trials, "
        f"best of {args.repeats}, os.cpu_count() = {os.cpu_count()}"
    )
    print("| workers | wall time [s] | trials/s |")
    print("|---|---|---|")
    for w in (1, 2):
        print(f"| {w} | {best[w]:.2f} | {rows[w]:.2f} |")
    print(f"speed-up with 2 workers: {rows[2] / rows[1]:.2f}x")
    print("same best trial for 1 and 2 workers:", found[1] == found[2])
    print(json.dumps({"trials_per_second": rows, "same_best": found[1] == found[2]}))


if __name__ == "__main__":
    main()
