"""Speed of simulate_batch against a loop of simulate and Pinocchio's batch calls (issue 11).

Prints two tables, everything measured side by side in this run.

1. Panda (7 dof), B = 1, 8, 64, 256 scenarios (10 s, BS3, h = 5e-4 s, AFTSMC, a loss of
   effectiveness or a bias on one joint per scenario, onsets and severities varied), per
   scenario: wall time of ``simulate_batch`` (1 and 2 threads) and of a loop of ``simulate``
   over (a sample of) the same scenarios; the floor measured on the same batch:
   ``rneaInParallel`` + ``abaInParallel`` alone, no controller, 1 and 2 threads; all also
   per scenario and integrator stage [µs].
2. Cost per scenario-stage against n: the two-link arm (2), the panda (7) and a generated
   20-joint serial chain, at one batch size, AFTSMC without fault (under the faults of
   table 1 some runs of the generated chain diverge, which would shorten them).

Targets (issue 11): at B >= 64 with 1 thread, simulate_batch within 1.3x of the 1-thread
floor; with 2 threads, >= 3.5x the throughput of one simulate process. The last two columns
run the same batch under computed torque (1 thread), whose law has no transcendental
functions, to show how much of the gap is the AFTSMC law's own arithmetic.

Every number is the best of ``--repeats`` rounds in which each measurement of a row runs
once (interleaved, so that a ratio's two sides see the same load on a shared machine).
Freed memory is kept in the process and each B's memory touched once before its rounds
(:func:`keep_freed_memory`): the rounds measure a long-running worker's steady state, not
this VM's first touches of fresh pages.
``simulate`` calls are timed on at most ``--loop`` scenarios of each batch (their cost does
not depend on B). Results are dropped as soon as timed, but a batch's results all exist at
once: ~16 MB per 10 s panda run, ~4 GB at B = 256 (``--quick`` runs 1 s: ~0.4 GB). Usage::

    python benchmarks/bench_batch.py [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import gc
import math
import os
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import pinftc
from pinftc.defaults import home_posture

STEP = 5e-4
STAGES = 3  # BS3
BATCHES = (1, 8, 64, 256)
FLOOR_RATIO_TARGET = 1.3
THREADS_SPEEDUP_TARGET = 3.5


def chain_urdf(path: Path, n: int = 20) -> Path:
    """A serial chain of ``n`` revolute joints (axes alternating z, y), 0.1 m links."""
    links, joints = [], []
    for i in range(n + 1):
        mass = 2.0 * 0.93**i
        links.append(
            f'<link name="link{i}"><inertial><origin xyz="0 0 0.05"/><mass value="{mass:.4f}"/>'
            f'<inertia ixx="{0.01 * mass:.5f}" iyy="{0.01 * mass:.5f}" izz="{0.004 * mass:.5f}" '
            'ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
    for i in range(n):
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        joints.append(
            f'<joint name="joint{i + 1}" type="revolute"><parent link="link{i}"/>'
            f'<child link="link{i + 1}"/><origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
            '<limit lower="-3" upper="3" effort="500" velocity="10"/></joint>'
        )
    path.write_text(f'<robot name="chain{n}">{"".join(links)}{"".join(joints)}</robot>')
    return path


def scenario_for(robot: pinftc.RobotModel, index: int, duration: float) -> pinftc.Scenario:
    """Scenario ``index`` of a campaign on ``robot``: one faulty joint, varied fault."""
    n = robot.nv
    centre = home_posture(robot)
    joint = robot.joint_names[index % n]
    onset = duration * (0.3 + 0.1 * (index % 5))
    if index % 2 == 0:
        fault: pinftc.Fault = pinftc.faults.LossOfEffectiveness(
            kappa=0.2 + 0.05 * (index % 7), onset=onset, rate=1.0 + index % 3, joints=[joint]
        )
    else:
        fault = pinftc.faults.Bias(bias=1.0 + index % 4, onset=onset, rate=math.inf, joints=[joint])
    return pinftc.Scenario(
        robot=robot,
        nominal=robot.scaled(0.98),
        reference=pinftc.references.SinusoidalReference(
            amplitude=np.full(n, 0.3),
            frequency=np.linspace(1.0, 2.0, n),
            phase=np.zeros(n),
            offset=centre,
        ),
        q0=centre + 0.1,
        v0=np.zeros(n),
        duration=duration,
        step=STEP,
        integrator="bs3",
        faults=(fault,),
        disturbance=pinftc.disturbances.SinusoidalDisturbance(
            amplitude=np.full(n, 1.0), frequency=math.pi
        ),
        name=f"{robot.name}-{index}",
    )


def floor_us(model: pin.Model, batch: int, threads: int, reps: int, repeats: int) -> float:
    """rneaInParallel + abaInParallel on a (n, batch) batch, per scenario and stage [µs].

    Best of ``repeats`` blocks of ``reps`` call pairs (as the runs are best of ``repeats``).
    """
    rng = np.random.default_rng(0)
    n = model.nv
    q, v, a, out = (np.asfortranarray(rng.uniform(-1, 1, (n, batch))) for _ in range(4))
    pool = pin.ModelPool(model, threads)
    pin.rneaInParallel(threads, pool, q, v, a, out)
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(reps):
            pin.rneaInParallel(threads, pool, q, v, a, out)
            pin.abaInParallel(threads, pool, q, v, a, out)
        best = min(best, time.perf_counter() - start)
    return best / (reps * batch) * 1e6


def simulate_each(pairs: list[tuple[pinftc.Scenario, Any]]) -> list[pinftc.Result]:
    """A loop of simulate over (scenario, controller) pairs."""
    return [pinftc.simulate(scenario, controller) for scenario, controller in pairs]


def per_scenario_s(run: Callable[[], list[pinftc.Result]], count: int, repeats: int) -> float:
    """Wall time of ``run()`` per scenario [s], best of ``repeats``; every run must complete."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        results = run()
        best = min(best, time.perf_counter() - start)
        bad = [r.scenario["name"] for r in results if r.status != "completed"]
        if bad:
            raise RuntimeError(f"benchmark runs did not complete: {bad}")
        del results
        gc.collect()
    return best / count


def batch_of(
    scenarios: list[pinftc.Scenario], threads: int, controller: str = "aftsmc"
) -> list[pinftc.Result]:
    """The whole list as one simulate_batch group."""
    return pinftc.simulate_batch(scenarios, controller, threads=threads, group_size=len(scenarios))


def interleaved(measures: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """The best of ``repeats`` rounds of every measurement, one of each per round.

    Interleaved so that the ratios between them see the same load on a shared machine.
    """
    best = dict.fromkeys(measures, math.inf)
    for _ in range(repeats):
        for name, measure in measures.items():
            best[name] = min(best[name], measure())
    return best


def keep_freed_memory() -> bool:
    """Make glibc keep freed memory for reuse (blocks up to 32 MiB from its heap, no trim).

    On this machine (a Firecracker VM) pages the process gets from the system cost up to
    ~30 µs each on first touch, and glibc returns large freed blocks to the system, so
    whether a round pays them is luck; a long-running worker reuses its memory. Returns
    False where there is no glibc (nothing changes then).
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(libc.mallopt(m_mmap_threshold, 32 * 2**20)) and bool(
        libc.mallopt(m_trim_threshold, -1)  # (size_t) -1: never trim
    )


def reserve(nbytes: int) -> None:
    """Touch ``nbytes`` of heap once, in 16 MiB blocks, and free them (kept for reuse)."""
    blocks = [np.ones(2**21) for _ in range(max(1, -(-nbytes // 2**24)))]
    del blocks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 s runs instead of 10 s")
    parser.add_argument("--loop", type=int, default=None, help="simulate calls timed per B")
    parser.add_argument(
        "--table", choices=("1", "2", "both"), default="both", help="which table to measure"
    )
    parser.add_argument(
        "--repeats", type=int, default=None, help="interleaved rounds (default 2, quick 1)"
    )
    args = parser.parse_args(argv)
    duration = 1.0 if args.quick else 10.0
    repeats = args.repeats or (1 if args.quick else 2)
    loop_cap = args.loop or (2 if args.quick else 4)
    stage_count = STAGES * round(duration / STEP)
    load_before = os.getloadavg()[0]
    kept = keep_freed_memory()

    panda = pinftc.load_robot("panda")
    warm = [scenario_for(panda, i, 0.01) for i in range(3)]
    pinftc.simulate_batch(warm)
    pinftc.simulate_batch(warm, "ctc")
    pinftc.simulate_batch(warm, threads=2)
    pinftc.simulate(warm[0])

    print(
        f"pinftc {pinftc.__version__}, pinocchio {pin.__version__}, {os.cpu_count()} cores; "
        f"panda, AFTSMC, BS3, h = {STEP:g} s, {duration:g} s per run "
        f"({'quick' if args.quick else 'full'}); simulate timed on <= {loop_cap} runs per B; "
        f"every time the best of {repeats} interleaved rounds; freed memory "
        f"{'kept for reuse (glibc)' if kept else 'as the allocator does'}"
    )
    header = (
        f"{'B':>5} {'batch 1t':>10} {'batch 2t':>10} {'simulate':>10} | "
        f"{'batch 1t':>9} {'batch 2t':>9} {'simulate':>9} {'floor 1t':>9} {'floor 2t':>9} | "
        f"{'1t/floor':>8} {'2t vs sim':>9} | {'CTC 1t':>7} {'/floor':>7}"
    )
    print(
        f"{'':>5} {'wall per scenario [s]':^32} | {'per scenario-stage [µs]':^49} |"
        f"{'':>19} | {'[µs]':>7}"
    )
    print(header)
    print("-" * len(header))
    for batch in BATCHES if args.table != "2" else ():
        scenarios = [scenario_for(panda, i, duration) for i in range(batch)]
        reserve(batch * 8 * 100 * (stage_count // STAGES + 1) + 2**26)  # logs + the rest
        sample = [(s, "aftsmc") for s in scenarios[: min(batch, loop_cap)]]
        reps = max(20, 20000 // batch)
        best = interleaved(
            {
                "one": partial(per_scenario_s, partial(batch_of, scenarios, 1), batch, 1),
                "two": partial(per_scenario_s, partial(batch_of, scenarios, 2), batch, 1),
                "ctc": partial(per_scenario_s, partial(batch_of, scenarios, 1, "ctc"), batch, 1),
                "single": partial(per_scenario_s, partial(simulate_each, sample), len(sample), 1),
                "floor1": partial(floor_us, panda.model, batch, 1, reps, 1),
                "floor2": partial(floor_us, panda.model, batch, 2, reps, 1),
            },
            repeats,
        )
        one, two, ctc, single = best["one"], best["two"], best["ctc"], best["single"]
        floor1, floor2 = best["floor1"], best["floor2"]
        us = [x / stage_count * 1e6 for x in (one, two, single, ctc)]
        print(
            f"{batch:>5} {one:>10.4f} {two:>10.4f} {single:>10.4f} | "
            f"{us[0]:>9.2f} {us[1]:>9.2f} {us[2]:>9.2f} {floor1:>9.2f} {floor2:>9.2f} | "
            f"{us[0] / floor1:>7.2f}x {single / two:>8.2f}x | {us[3]:>7.2f} {us[3] / floor1:>6.2f}x"
        )
        del scenarios, sample
    print(
        f"targets at B >= 64: 1t/floor <= {FLOOR_RATIO_TARGET:g}x; "
        f"2t vs sim >= {THREADS_SPEEDUP_TARGET:g}x"
    )

    batch = 64
    print(
        f"\ncost per scenario-stage [µs] against n (B = {batch}, 1 thread, {duration:g} s runs, "
        "AFTSMC, no fault)"
    )
    print(f"{'arm':>10} {'n':>3} {'batch':>8} {'floor':>8} {'simulate':>9} {'batch/floor':>11}")
    with tempfile.TemporaryDirectory() as tmp:
        arms = [
            pinftc.load_robot("two_link"),
            panda,
            pinftc.load_robot(str(chain_urdf(Path(tmp) / "chain20.urdf"))),
        ]
        if args.table == "1":
            arms = []
        for arm in arms:
            scenarios = [
                dataclasses.replace(scenario_for(arm, i, duration), faults=()) for i in range(batch)
            ]
            ctrls = ["aftsmc"] * batch
            pinftc.simulate(scenario_for(arm, 0, 0.01))
            pairs = list(zip(scenarios, ctrls, strict=True))[:loop_cap]
            best = interleaved(
                {
                    "per": partial(
                        per_scenario_s, partial(pinftc.simulate_batch, scenarios, ctrls), batch, 1
                    ),
                    "single": partial(per_scenario_s, partial(simulate_each, pairs), len(pairs), 1),
                    "floor": partial(floor_us, arm.model, batch, 1, 300, 1),
                },
                repeats,
            )
            per, single, floor = best["per"], best["single"], best["floor"]
            per_us, single_us = per / stage_count * 1e6, single / stage_count * 1e6
            print(
                f"{arm.name:>10} {arm.nv:>3} {per_us:>8.2f} {floor:>8.2f} {single_us:>9.2f} "
                f"{per_us / floor:>10.2f}x"
            )
    print(f"load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
