"""Campaign throughput against a plain loop of ``simulate`` calls (issue 9).

Prints one table, measured side by side in this run: N panda runs (default 200; 6 s each,
the default scenario with a single-joint loss of effectiveness from 3 s, joint and kappa
drawn by a seeded Sobol sequence), AFTSMC with heuristic gains,

* as a plain loop: ``default_scenario`` + ``heuristic_gains`` + ``simulate`` +
  ``metrics()`` + ``outcome()`` per run, in this process;
* as a campaign with 1 local worker process, with 2, and on a Dask ``LocalCluster`` with 2
  worker processes, every run alone (``group_size=1``): file resolution, executor start,
  store commits and table export included (cluster start-up reported apart);
* as a campaign with 1 worker process and the default grouping (runs of one arm in tasks
  of ``DEFAULT_GROUP_SIZE``, each one ``simulate_batch`` lockstep batch; issue 11), against
  the 1-worker ungrouped row, grouping done in the coordinator included. Its rows equal the
  ungrouped ones (checked, wall time aside).

The campaign resolves to exactly the plain loop's scenarios (checked). Targets: campaign
overhead <= 10 % per run over the plain loop (1 worker); 2 workers >= 1.7x the throughput
of 1. Usage::

    python benchmarks/bench_campaign.py [--runs N] [--duration S] [--no-dask]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings

import pinftc
from pinftc.campaign import Campaign, CampaignResult, DaskExecutor, ProcessExecutor
from pinftc.campaign.coordinator import DEFAULT_GROUP_SIZE

PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


def campaign_doc(runs: int, duration: float) -> dict:
    return {
        "name": "bench-panda-single-joint",
        "base": {
            "robot": "panda",
            "saturation": "urdf",
            "faults": [{"kind": "loss_of_effectiveness", "onset": duration / 2, "kappa": 0.3}],
        },
        "duration": duration,
        "controllers": ["aftsmc"],
        "axes": {
            "fault.joints": [[j] for j in PANDA_JOINTS],
            "fault.kappa": {"low": 0.1, "high": 0.9},
        },
        "sampling": {"method": "sobol", "n": runs, "seed": 1},
    }


def plain_loop(campaign: Campaign, duration: float) -> tuple[float, list[dict]]:
    robot = pinftc.load_robot("panda")
    out = []
    start = time.perf_counter()
    for run in campaign.runs():
        scenario = pinftc.default_scenario(
            robot,
            duration=duration,
            fault_onset=duration / 2,
            fault_joints=run.levels["fault.joints"],
            fault_kappa=run.levels["fault.kappa"],
        )
        gains = pinftc.heuristic_gains(scenario.nominal, scenario.reference)
        result = pinftc.simulate(scenario, "aftsmc", gains=gains, raise_on_divergence=False)
        out.append(dict(result.metrics().values))
        result.outcome()
    return time.perf_counter() - start, out


def check_same_runs(campaign: Campaign, duration: float) -> None:
    """The campaign's scenarios are the plain loop's (names and criteria aside)."""
    robot = pinftc.load_robot("panda")
    for run in campaign.runs()[:5]:
        scenario = pinftc.default_scenario(
            robot,
            duration=duration,
            fault_onset=duration / 2,
            fault_joints=run.levels["fault.joints"],
            fault_kappa=run.levels["fault.kappa"],
        ).to_dict()
        mine = dict(run.scenario)
        for key in ("name",):
            mine.pop(key)
            scenario.pop(key)
        # a scenario file writes a single kappa as a number, default_scenario too
        if mine != scenario:
            raise SystemExit(f"campaign run {run.key} differs from the plain loop's scenario")


def timed_campaign(doc: dict, executor, folder: str, group_size: int = 1) -> float:
    start = time.perf_counter()
    campaign = Campaign.from_dict(doc)
    campaign.run(folder, executor=executor, group_size=group_size)
    return time.perf_counter() - start


def same_rows(a: str, b: str) -> bool:
    rows = [CampaignResult.load(f).rows for f in (a, b)]
    strip = [
        {k: repr({f: v for f, v in r.items() if f != "wall_s"}) for k, r in x.items()} for x in rows
    ]
    return strip[0] == strip[1]


def _start(executor: ProcessExecutor) -> float:
    """Start the worker processes (imports pinftc in each); reported apart."""
    start = time.perf_counter()
    list(executor.map_unordered(abs, [0] * executor.workers))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=200, help="number of runs (default 200)")
    parser.add_argument("--duration", type=float, default=6.0, help="run duration [s]")
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster row")
    args = parser.parse_args()
    warnings.simplefilter("ignore", pinftc.PinftcWarning)
    doc = campaign_doc(args.runs, args.duration)
    campaign = Campaign.from_dict(doc)
    n = len(campaign.runs())
    check_same_runs(campaign, args.duration)
    # warm the compile cache in this process (workers load it from __pycache__)
    campaign.runs()[0].simulate()
    rows: list[tuple[str, float, str]] = []
    plain, _ = plain_loop(campaign, args.duration)
    rows.append(("plain loop of simulate (this process)", plain, ""))
    tmp = tempfile.mkdtemp(prefix="bench-campaign-")
    try:
        with ProcessExecutor(1) as ex:
            boot1 = _start(ex)
            one = timed_campaign(doc, ex, os.path.join(tmp, "w1"))
            grouped = timed_campaign(
                doc, ex, os.path.join(tmp, "w1g"), group_size=DEFAULT_GROUP_SIZE
            )
        overhead = f"overhead {100 * (one / plain - 1):+.1f} %; + {boot1:.1f} s worker start"
        rows.append(("campaign, 1 worker process", one, overhead))
        if not same_rows(os.path.join(tmp, "w1"), os.path.join(tmp, "w1g")):
            raise SystemExit("grouped campaign rows differ from the ungrouped ones")
        note = f"throughput {one / grouped:.2f}x of ungrouped 1 worker; same rows"
        rows.append((f"campaign, 1 worker, groups of {DEFAULT_GROUP_SIZE}", grouped, note))
        with ProcessExecutor(2) as ex:
            boot2 = _start(ex)
            two = timed_campaign(doc, ex, os.path.join(tmp, "w2"))
        note = f"throughput {one / two:.2f}x of 1; + {boot2:.1f} s worker start"
        rows.append(("campaign, 2 worker processes", two, note))
        if not args.no_dask:
            start = time.perf_counter()
            ex = DaskExecutor("local", workers=2)
            boot = time.perf_counter() - start
            try:
                dask = timed_campaign(doc, ex, os.path.join(tmp, "dask"))
            finally:
                ex.close()
            rows.append(
                ("campaign, Dask LocalCluster 2 workers", dask, f"+ {boot:.1f} s cluster start")
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{n} panda runs of {args.duration:g} s (AFTSMC, single-joint faults), os.cpu_count()"
          f" = {os.cpu_count()}, load {os.getloadavg()[0]:.1f}")  # fmt: skip
    print(f"{'':42s} {'wall [s]':>9s} {'per run [ms]':>13s}  note")
    for label, wall, note in rows:
        print(f"{label:42s} {wall:9.2f} {1000 * wall / n:13.1f}  {note}")


if __name__ == "__main__":
    main()
