"""The 1 kHz loop: DigitalController.step on the generic path against the compiled law.

    python benchmarks/bench_digital.py               # 10^5 steps per path and case (~2 min)
    python benchmarks/bench_digital.py --steps 10000

Each case (panda with each of the five laws, the two-link arm with the AFTSMC; nominal
model 0.98 × the arm, the default reference, torque limits) runs ``compiled=False`` and the
compiled step side by side, alternating chunks of 1,000 steps so both see the same machine
load. Every call ``step(t, q, q̇, out=tau)`` is timed with ``time.perf_counter_ns`` around
it; the table gives the median and p99 [µs] per path and the peak traced memory
(tracemalloc) of 1,000 steps with ``out=``. Targets (issue 19): panda AFTSMC median ≤ 10
µs, p99 ≤ 30 µs; two-link median ≤ 5 µs.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

import pinftc
from pinftc.defaults import default_reference
from pinftc.loop import DigitalController

CASES = (
    ("panda", "aftsmc"),
    ("panda", "ctc"),
    ("panda", "smc"),
    ("panda", "ref25"),
    ("panda", "ref27"),
    ("two_link", "aftsmc"),
)
CHUNK = 1000


def controllers(robot_name: str, law: str) -> dict[str, DigitalController]:
    """The generic and the compiled DigitalController of one case, warmed up."""
    robot = pinftc.load_robot(robot_name)
    reference = default_reference(robot)
    controller = pinftc.make_controller(law, robot.scaled(0.98), reference=reference)
    out = {}
    for name, compiled in (("generic", False), ("compiled", True)):
        ctrl = DigitalController(
            controller, reference, 1e-3, torque_limit=robot.model.effortLimit, compiled=compiled
        )
        ctrl.warmup()
        out[name] = ctrl
    if out["compiled"].generic_reason is not None:
        raise SystemExit(f"{robot_name} {law}: not compiled ({out['compiled'].generic_reason})")
    return out


def measurement(ctrl: DigitalController) -> tuple[np.ndarray, np.ndarray]:
    """A fixed (q, q̇) near the reference's start."""
    qd, vd, _ = ctrl.reference(0.0)
    return np.asarray(qd, dtype=float) + 0.01, np.asarray(vd, dtype=float)


def time_chunk(ctrl: DigitalController, q: np.ndarray, v: np.ndarray, into: np.ndarray) -> None:
    """Run len(into) steps, writing each call's time [ns] into ``into``."""
    out = np.empty(v.shape[0])
    clock, period, first = time.perf_counter_ns, ctrl.period, ctrl.steps
    for k in range(into.shape[0]):
        t = (first + k) * period
        start = clock()
        ctrl.step(t, q, v, out=out)
        into[k] = clock() - start


def side_by_side(ctrls: dict[str, DigitalController], steps: int) -> dict[str, np.ndarray]:
    """Per-call times [ns] of each path, chunks alternating."""
    q, v = measurement(ctrls["compiled"])
    times = {name: np.empty(steps, dtype=np.int64) for name in ctrls}
    for begin in range(0, steps, CHUNK):
        for name, ctrl in ctrls.items():
            time_chunk(ctrl, q, v, times[name][begin : begin + CHUNK])
    return times


def peak_memory(ctrl: DigitalController, steps: int = 1000) -> int:
    """Peak traced memory [bytes] above the start of ``steps`` steps with out=."""
    q, v = measurement(ctrl)
    out = np.empty(v.shape[0])
    first = ctrl.steps
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        for k in range(steps):
            ctrl.step((first + k) * ctrl.period, q, v, out=out)
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="steps per path and case")
    args = parser.parse_args()
    steps = max(CHUNK, args.steps // CHUNK * CHUNK)
    print(f"{steps} steps per path and case; times per step() call [µs]")
    print("| arm | law | generic median | generic p99 | compiled median | compiled p99 |"
          " speed-up (median) | peak memory generic / compiled [B] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for robot_name, law in CASES:
        ctrls = controllers(robot_name, law)
        times = side_by_side(ctrls, steps)
        med = {name: float(np.median(t)) / 1e3 for name, t in times.items()}
        p99 = {name: float(np.percentile(t, 99)) / 1e3 for name, t in times.items()}
        peaks = {name: peak_memory(ctrl) for name, ctrl in ctrls.items()}
        print(
            f"| {robot_name} | {law} | {med['generic']:.1f} | {p99['generic']:.1f} | "
            f"{med['compiled']:.1f} | {p99['compiled']:.1f} | "
            f"{med['generic'] / med['compiled']:.1f}× | {peaks['generic']} / {peaks['compiled']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
