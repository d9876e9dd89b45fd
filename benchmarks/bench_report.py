"""The campaign report's time and peak memory on a large synthetic store (issue 21).

Fills a real campaign store (``pinftc.campaign.store.Store.add``, the coordinator's own
call) with N synthetic panda rows (default 10,000): the default panda scenario's dict with a
single-joint loss of effectiveness whose ``kappa`` and ``onset`` are drawn uniformly (the
``{ low, high }`` ranges of a random/Sobol campaign, so every run has its own level on both
axes), two controllers, outcomes drawn from the error, some runs infeasible. Then, in a fresh
interpreter, loads it (``CampaignResult.load``) and writes the report (``write_report``,
no playback pages) and prints wall times and the process's peak RSS (``ru_maxrss``), with
the RSS after the imports alone for comparison; then, in a second fresh interpreter, the
tracemalloc peak of Python allocations over the same load and report (apart: tracing
inflates the RSS and the times).
Before the binning of issue 21 this store's heatmaps had one labelled cell per distinct
level: 5,000 × 5,000 per controller. Usage::

    python benchmarks/bench_report.py [--rows N] [--keep DIR]

The store is filled with ``PRAGMA synchronous=OFF`` (durability is not what is measured).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np


def fill(folder: Path, rows: int, seed: int = 0) -> None:
    """A campaign store of ``rows`` synthetic panda rows in ``folder``."""
    import pinftc
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import Store

    base = pinftc.default_scenario("panda").to_dict()
    joints = list(base["robot"]["joints"])
    metric_names = [
        "convergence_time_e1",
        "convergence_time_e2",
        "steady_state_error_e1",
        "steady_state_error_e2",
        "post_fault_steady_state_error_e1",
        "post_fault_steady_state_error_e2",
        "post_fault_peak_e1",
        *(f"peak_u{i}" for i in range(1, 8)),
        "iae_e1",
        "rms_e1",
        "control_energy",
        "chattering_index",
        "saturation_duty",
    ]
    rng = np.random.default_rng(seed)
    controllers = ("aftsmc", "ctc")
    keys = []
    with Store(folder) as store:
        store.db.execute("PRAGMA synchronous=OFF")
        for i in range(rows):
            kappa, onset = (float(x) for x in rng.uniform([0.05, 2.0], [0.95, 8.0]))
            joint = joints[int(rng.integers(len(joints)))]
            fault = {
                "kind": "loss_of_effectiveness",
                "joints": [joint],
                "onset": onset,
                "rate": "inf",
                "kappa": [kappa],
            }
            scenario = {**base, "faults": [fault], "duration": 10.0}
            controller = controllers[i % 2]
            levels = {"fault.kappa": kappa, "fault.onset": onset, "fault.joints": [joint]}
            spec = RunSpec.make(scenario, controller, {"k": 1.0}, levels)
            err = float(10 ** rng.uniform(-5, -1) * (1 + 4 * kappa))
            if rng.uniform() < 0.02:
                outcome = "not_converged"
            elif err <= 0.01:
                outcome = "recovered"
            else:
                outcome = "diverged" if err > 0.2 else "degraded"
            feasible = bool(kappa < 0.9)
            metrics = {m: float(rng.uniform()) for m in metric_names}
            record = RunRecord(
                spec.key,
                outcome,
                metrics,
                wall_s=1.0,
                final_error=err,
                feasible=feasible,
                feasibility_joint=joint,
                feasibility_margin=float(rng.uniform(-5, 50)),
                feasibility_margin_pct=float(rng.uniform(-5, 50)),
            )
            store.add(spec, record)
            keys.append(spec.key)
        store.set_meta(
            {
                "name": "bench-report",
                "campaign": 'name = "bench-report"',
                "source": None,
                "axes": ["fault.kappa", "fault.onset", "fault.joints", "controller"],
                "keys": keys,
                "versions": {"pinftc": pinftc.__version__},
            }
        )


def measure(folder: Path, trace: bool = False) -> dict[str, float]:
    """Load the store and write its report here: times and peak RSS, or the tracemalloc peak."""
    import matplotlib  # noqa: F401  (imports counted apart from the report)
    import pandas  # noqa: F401

    from pinftc.campaign.coordinator import CampaignResult
    from pinftc.campaign.report import write_report

    rss_imports = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if trace:
        tracemalloc.start()
    t0 = time.perf_counter()
    result = CampaignResult.load(folder)
    t1 = time.perf_counter()
    path = write_report(result, html=False)
    t2 = time.perf_counter()
    if trace:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return {"tracemalloc_peak_mb": peak / 2**20}
    figures = sorted((folder / "figures").glob("*.png"))
    return {
        "rows": float(len(result.rows)),
        "load_s": t1 - t0,
        "report_s": t2 - t1,
        "rss_after_imports_mb": rss_imports,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "report_kb": path.stat().st_size / 1024,
        "largest_png_kb": max((p.stat().st_size for p in figures), default=0) / 1024,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rows", type=int, default=10000)
    parser.add_argument("--keep", type=Path, default=None, help="fill this folder, keep it")
    parser.add_argument("--measure", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--trace", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure is not None:  # a child: one measurement, as JSON
        print(json.dumps(measure(args.measure, args.trace)))
        return
    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench-report-")) / "c"
    try:
        t0 = time.perf_counter()
        fill(folder, args.rows)
        fill_s = time.perf_counter() - t0
        out: dict[str, float] = {}
        for extra in ([], ["--trace"]):
            child = subprocess.run(
                [sys.executable, __file__, "--measure", str(folder), *extra],
                check=True,
                capture_output=True,
                text=True,
            )
            out.update(json.loads(child.stdout.strip().splitlines()[-1]))
    finally:
        if args.keep is None:
            shutil.rmtree(folder.parent, ignore_errors=True)
    print(f"store of {args.rows} synthetic rows filled in {fill_s:.1f} s")
    for name, value in out.items():
        print(f"  {name:24s} {value:10.1f}" if math.isfinite(value) else f"  {name}: {value}")


if __name__ == "__main__":
    main()
